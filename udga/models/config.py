"""The ``model`` config section (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional


@dataclass
class BackboneConfig:
    """Image backbone and neck."""

    depth: Literal[18, 34, 50] = 50  # torchvision ResNet depth
    pretrained: Optional[str] = None  # local path to ImageNet weights (.pth); nothing is downloaded
    frozen_stages: int = -1  # freeze the stem and the first N stages (-1: none; 0: stem only)
    out_stride: int = 16  # stride the neck brings every level to (16, or 8 for small inputs)
    neck_channels: int = 128  # SECOND-FPN channels per level; the neck outputs num_stages x this
    num_stages: int = 4  # ResNet stages kept (4: the whole trunk; 2: stem + layer1-2, strides 4 and 8, for CPU-sized models)
    checkpointing: bool = False  # activation checkpointing of each ResNet stage (the released config's with_cp): the same values and gradients, less memory, slower steps (each stage runs twice; docs/benchmarks.md)


@dataclass
class DepthNetConfig:
    """Camera-aware DepthNet (BEVDepth): SE-gated context and depth branches."""

    mid_channels: int = 512  # width of the reduce conv, the MLPs, the SE gates and the depth trunk
    num_res_blocks: int = 3  # residual BasicBlocks in the depth branch before ASPP
    aspp_channels: int = 256  # channels of each ASPP branch
    aspp_dilations: tuple[int, int, int] = (6, 12, 18)  # dilations of the three 3x3 ASPP branches
    aspp_dropout: float = 0.5  # dropout after the ASPP projection
    camera_norm: Literal["batchnorm", "scaled"] = "batchnorm"  # camera vector: batchnorm (BEVDepth; its statistics pin the source rig) or scaled (unit-free input intrinsics, no statistics; docs/results.md)
    camera_frame: Literal["sensor", "augmented"] = "sensor"  # extrinsics in the camera vector: sensor (BEVDepth: cam2ego, the BEV augmentation as its own 5 values) or augmented (bev_aug @ cam2ego: the released code, whose yaw copies rotate the extrinsics the DepthNet sees)
    checkpointing: bool = False  # activation checkpointing of the depth branch's residual blocks (as model.backbone.checkpointing)
    geometry_maps: tuple[Literal["ground_depth", "inverse_focal", "plucker"], ...] = ()  # per-cell geometry concatenated to the DepthNet's input (udga/models/geometry_maps.py): ground_depth (the road's depth along the ray, bin units, + below-horizon), inverse_focal (W / fx', H / fy'), plucker (ray direction and moment, ego frame); empty: BEVDepth's


@dataclass
class BEVEncoderConfig:
    """BEV trunk (ResNet-style BasicBlock stages) and SECOND-FPN style neck."""

    channels: tuple[int, ...] = (160, 320, 640)  # output channels of each trunk stage
    blocks: tuple[int, ...] = (2, 2, 2)  # BasicBlocks per trunk stage
    strides: tuple[int, ...] = (1, 2, 2)  # stride of the first block of each stage
    neck_channels: int = 64  # channels each level (the input and every stage) is mapped to before concatenation
    stem: bool = True  # 7x7 stride-2 conv stem before the stages (BEVDepth); the first stage then runs at stride 2


HEAD_NAMES = ("reg", "height", "dim", "rot")  # the regression heads, in code order; every one is required


def check_head_names(heads: dict[str, tuple[int, int]]) -> None:
    """Raise a ValueError naming ``model.head.heads`` unless it has exactly the :data:`HEAD_NAMES`."""
    if "vel" in heads:
        raise ValueError("model.head.heads: 'vel' is not supported: the batch carries no velocity targets "
                         f"(no gt_velocities); remove it (allowed: {list(HEAD_NAMES)})")
    unknown, missing = sorted(set(heads) - set(HEAD_NAMES)), sorted(set(HEAD_NAMES) - set(heads))
    if unknown or missing:
        raise ValueError(f"model.head.heads: unknown {unknown}, missing {missing}; allowed {list(HEAD_NAMES)}")


@dataclass
class HeadConfig:
    """CenterPoint head: task groups, separate regression heads, targets, loss weights, decoding."""

    tasks: list[list[int]] = field(default_factory=lambda: [[0]])  # class groups sharing one head; entries index data.classes
    heads: dict[str, tuple[int, int]] = field(
        default_factory=lambda: {"reg": (2, 2), "height": (1, 2), "dim": (3, 2), "rot": (2, 2)}
    )  # name -> (channels, convs) of each regression head: exactly reg, height, dim, rot (no vel: the batch has no velocity targets)
    shared_channels: int = 64  # channels of the shared 3x3 conv over the BEV features
    head_channels: int = 64  # channels of the hidden convs of every separate head
    heatmap_bias: float = -2.19  # initial bias of the heatmap logits (prior ~0.1)
    gaussian_overlap: float = 0.1  # min IoU overlap that sets the gaussian radius
    min_radius: int = 2  # smallest gaussian radius, cells
    heatmap_weight: float = 1.0  # weight of the gaussian focal loss -> loss_heatmap
    bbox_weight: float = 0.25  # weight of the L1 regression loss -> loss_bbox
    code_weights: Optional[list[float]] = None  # per regression channel (reg, height, dim, rot order); None: all 1
    focal_alpha: float = 2.0  # gaussian focal loss exponent on (1 - p) at positives / p at negatives
    focal_gamma: float = 4.0  # gaussian focal loss exponent on (1 - target) at negatives
    top_k: int = 500  # decode: candidates per sample and task before thresholding
    score_threshold: float = 0.1  # decode: minimum sigmoid score
    post_center_range: tuple[float, float, float, float, float, float] = (
        -61.2, -61.2, -10.0, 61.2, 61.2, 10.0,
    )  # decode: keep centres inside (xmin, ymin, zmin, xmax, ymax, zmax), augmented ego frame, metres
    nms_radius: list[float] = field(default_factory=lambda: [2.0])  # circle NMS radius per task, metres of BEV centre distance (<= 0 disables); CenterPoint configs give squared distances (car 4 -> 2 m)
    max_per_sample: int = 500  # decode: most boxes kept per sample after NMS
    # rot regresses the yaw (ego, CenterPoint) or the observation angle yaw - bearing of the peak cell (view):
    # the angle appearance gives, the same for a rear view ahead of and behind the ego (centerpoint_utils)
    yaw_frame: Literal["ego", "view"] = "ego"

    def __post_init__(self) -> None:
        check_head_names(self.heads)




@dataclass
class BEVFormerConfig:
    """The BEVFormer-style detector (``model.detector: bevformer``): learned BEV queries, temporal self-attention,
    spatial cross-attention into the cameras, a DETR decoder with 3D reference points and Hungarian matching.

    It reuses ``model.backbone`` (ResNet depth, num_stages, frozen_stages, pretrained; a single-scale FPN on the
    last ``num_levels`` stages replaces the SECOND-FPN), ``model.bev_range`` / ``model.z_range`` (the BEV extent and
    the pillar heights), ``model.head.tasks`` (the classes it detects, flattened) and ``model.num_cameras``.
    """

    embed_dims: int = 256  # C of every query, key and value
    num_heads: int = 8  # attention heads (C divisible by it)
    ffn_channels: int = 512  # hidden width of every feed-forward network (FFN)
    dropout: float = 0.1  # dropout in the attention outputs and the FFNs
    num_levels: int = 1  # FPN levels: the last num_levels ResNet stages (1: single-scale, BEVFormer-tiny)
    bev_size: int = 50  # BEV queries per side: bev_size^2 queries over [-bev_range, bev_range]^2
    pillar_points: int = 4  # reference heights per BEV query, spread over model.z_range
    encoder_layers: int = 3  # encoder layers (TSA, SCA, FFN each)
    sca_points: int = 8  # sampling points per head and level of the spatial cross-attention (a multiple of pillar_points)
    tsa_points: int = 4  # sampling points per head of the temporal self-attention (per BEV of the queue)
    temporal: bool = False  # TSA attends the previous key frame's BEV (batch['prev'], aligned by ego motion; needs data.load_prev); off: the current queries twice
    decoder_layers: int = 6  # DETR decoder layers (self-attention, deformable cross-attention into the BEV, FFN)
    num_queries: int = 900  # object queries
    decoder_points: int = 4  # sampling points per head of the decoder's cross-attention
    branch_layers: int = 2  # hidden Linear layers of each classification / regression branch (one branch pair per decoder layer)
    cls_weight: float = 2.0  # weight of the focal classification loss -> loss_cls (and of the matching cost)
    bbox_weight: float = 0.25  # weight of the L1 box loss -> loss_bbox (and of the matching cost)
    focal_alpha: float = 0.25  # sigmoid focal loss alpha
    focal_gamma: float = 2.0  # sigmoid focal loss gamma
    aux_loss: bool = True  # also supervise every intermediate decoder layer (loss_cls_d<i>, loss_bbox_d<i>)
    max_per_sample: int = 300  # decode: top-k (query, class) pairs kept per sample
    score_threshold: float = 0.0  # decode: minimum sigmoid score

    def __post_init__(self) -> None:
        if self.embed_dims % self.num_heads:
            raise ValueError(f"model.bevformer.embed_dims {self.embed_dims} is not divisible by num_heads {self.num_heads}")
        if self.sca_points % self.pillar_points:
            raise ValueError(f"model.bevformer.sca_points {self.sca_points} must be a multiple of pillar_points {self.pillar_points}")


@dataclass
class ModelConfig:
    """The detector: BEVDepth-style (the default) or BEVFormer-style (``detector: bevformer``)."""

    detector: Literal["bevdepth", "bevformer"] = "bevdepth"  # detector family; bevformer has no depth head (no L_d, L_ov, L_p)
    backbone: BackboneConfig = field(default_factory=BackboneConfig)  # image encoder
    num_cameras: int = 6  # cameras per sample the model expects (0: any count, for rigs with different camera counts, e.g. Waymo's 5 -> nuScenes' 6)
    depth_bins: tuple[float, float, float] = (2.0, 58.0, 0.5)  # (min, max, step) in metres; D = (max - min) / step
    context_channels: int = 80  # C, channels lifted into BEV
    bev_range: float = 51.2  # half extent of the square BEV grid, metres (ego frame)
    bev_resolution: float = 0.8  # BEV cell size, metres
    z_range: tuple[float, float] = (-5.0, 3.0)  # the single z cell of the BEV grid (augmented ego frame), metres
    depthnet: DepthNetConfig = field(default_factory=DepthNetConfig)  # camera-aware depth / context network
    bev_encoder: BEVEncoderConfig = field(default_factory=BEVEncoderConfig)  # BEV trunk and neck
    head: HeadConfig = field(default_factory=HeadConfig)  # CenterPoint head
    bevformer: BEVFormerConfig = field(default_factory=BEVFormerConfig)  # detector: bevformer only
    prev_depth: bool = False  # in training, also predict depth (no grad) on batch['prev'] -> preds['prev_depth'] for the temporal L_ov
    depth_normalization: Literal["none", "focal"] = "none"  # none: the depth bins are metres; focal: they hold n = d * k, k = depth_focal_constant * sqrt(fx'^-2 + fy'^-2) per camera (fx', fy': focal lengths of the network input, after augmentation), lifted to d = n / k (the released code's pixel_const, without its double division); preds['depth'] stays metres
    depth_focal_constant: float = 400.0  # c of depth_normalization focal, pixels: the released code's 400 at real scale; choose it so that k ~ 1 on the source rig (the bins then cover the same metres there)
    mask_padding_context: bool = False  # zero the lifted context of depth cells that show mostly padding (batch['img_valid'] averaged over the cell below 0.5): crop, rotation or a virtual camera's zoom-out put nothing there
