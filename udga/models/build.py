"""``build_detector(cfg.model, cfg.data.input_size)``: the one place where the model section becomes constructor
arguments. The network input size is the data pipeline's (``data.input_size``), not a model key: the model is
built for the images the data section makes."""

from __future__ import annotations

from typing import Sequence

from torch import nn

from udga.models.backbone import ImageEncoder, stage_channels
from udga.models.bev_encoder import BEVEncoder
from udga.models.bevformer import BEVFormerDetector, SingleScaleFPN
from udga.models.bevformer_head import DETRHead
from udga.models.bevformer_transformer import BEVEncoder as BEVFormerEncoder
from udga.models.bevformer_transformer import Decoder
from udga.models.config import ModelConfig
from udga.models.depthnet import DepthNet
from udga.models.detector import BEVDepthDetector
from udga.models.head import CenterPointHead
from udga.models.view_transform import LiftSplat, num_depth_bins
from udga.utils import get_logger
from udga.utils.tensors import parameter_counts

__all__ = ["build_detector", "build_bevdepth", "build_bevformer"]

logger = get_logger(__name__)


def build_detector(cfg: ModelConfig, input_size: Sequence[int]) -> nn.Module:
    """Build the detector of ``model.detector`` for ``input_size`` images; logs the parameter count."""
    if cfg.detector == "bevformer":
        return build_bevformer(cfg, input_size)
    return build_bevdepth(cfg, input_size)


def build_bevdepth(cfg: ModelConfig, input_size: Sequence[int]) -> BEVDepthDetector:
    """Build the BEVDepth-style detector from the ``model`` section for ``input_size`` images; logs the parameter count.

    Args:
        cfg: the ``model`` section.
        input_size: (H, W) of the network input, ``data.input_size``.
    Raises:
        ValueError: ``input_size`` is not divisible by the backbone's strides.
    """
    bb = cfg.backbone
    H, W = (int(v) for v in input_size)
    if H % bb.out_stride or W % bb.out_stride:
        raise ValueError(f"data.input_size {H}x{W} is not divisible by model.backbone.out_stride {bb.out_stride}")
    deepest = 2 ** (bb.num_stages + 1)
    if H % deepest or W % deepest:
        raise ValueError(f"data.input_size {H}x{W} must be divisible by {deepest} (the stride of the ResNet's "
                         f"deepest kept stage, model.backbone.num_stages={bb.num_stages})")
    encoder = ImageEncoder(bb.depth, bb.out_stride, bb.neck_channels, bb.frozen_stages, bb.pretrained, bb.num_stages,
                           checkpointing=bb.checkpointing)
    D = num_depth_bins(cfg.depth_bins)
    dn = cfg.depthnet
    depthnet = DepthNet(encoder.out_channels, dn.mid_channels, cfg.context_channels, D, dn.num_res_blocks,
                        dn.aspp_channels, dn.aspp_dilations, dn.aspp_dropout, dn.camera_norm, dn.camera_frame,
                        checkpointing=dn.checkpointing, geometry_maps=dn.geometry_maps)
    lift = LiftSplat((H // bb.out_stride, W // bb.out_stride), bb.out_stride, cfg.depth_bins, cfg.bev_range,
                     cfg.bev_resolution, cfg.z_range)
    be = cfg.bev_encoder
    bev_encoder = BEVEncoder(cfg.context_channels, be.channels, be.blocks, be.strides, be.neck_channels, be.stem)
    hd = cfg.head
    head = CenterPointHead(
        bev_encoder.out_channels, hd.tasks, hd.heads, lift.grid, cfg.bev_range, cfg.bev_resolution,
        shared_channels=hd.shared_channels, head_channels=hd.head_channels, heatmap_bias=hd.heatmap_bias,
        gaussian_overlap=hd.gaussian_overlap, min_radius=hd.min_radius, heatmap_weight=hd.heatmap_weight,
        bbox_weight=hd.bbox_weight, code_weights=hd.code_weights, focal_alpha=hd.focal_alpha,
        focal_gamma=hd.focal_gamma, top_k=hd.top_k, score_threshold=hd.score_threshold,
        post_center_range=hd.post_center_range, nms_radius=hd.nms_radius, max_per_sample=hd.max_per_sample,
        yaw_frame=hd.yaw_frame,
    )
    model = BEVDepthDetector(encoder, depthnet, lift, bev_encoder, head, cfg.num_cameras, (H, W),
                             cfg.depth_bins, cfg.prev_depth, cfg.depth_normalization, cfg.depth_focal_constant,
                             cfg.mask_padding_context)
    counts = parameter_counts(model)
    logger.info("built BEVDepth detector: ResNet-%d (%d stages), %d depth bins, BEV %dx%d, %.2fM parameters (%.2fM trainable)",
                bb.depth, bb.num_stages, D, lift.grid[0], lift.grid[1], counts["total"] / 1e6, counts["trainable"] / 1e6)
    return model


def build_bevformer(cfg: ModelConfig, input_size: Sequence[int]) -> BEVFormerDetector:
    """Build the BEVFormer-style detector (``model.bevformer``, with ``model.backbone``'s ResNet, ``model.bev_range``,
    ``model.z_range``, ``model.head.tasks`` and ``model.num_cameras``) for ``input_size`` images.

    Raises:
        ValueError: ``input_size`` is not divisible by the stride of the deepest kept ResNet stage.
    """
    bb, bf = cfg.backbone, cfg.bevformer
    H, W = (int(v) for v in input_size)
    deepest = 2 ** (bb.num_stages + 1)
    if H % deepest or W % deepest:
        raise ValueError(f"data.input_size {H}x{W} must be divisible by {deepest} (the stride of the ResNet's "
                         f"deepest kept stage, model.backbone.num_stages={bb.num_stages})")
    if not 1 <= bf.num_levels <= bb.num_stages:
        raise ValueError(f"model.bevformer.num_levels must be in [1, model.backbone.num_stages={bb.num_stages}], "
                         f"got {bf.num_levels}")
    C = bf.embed_dims
    fpn = SingleScaleFPN(stage_channels(bb.depth)[bb.num_stages - bf.num_levels:bb.num_stages], C)
    image_encoder = ImageEncoder(bb.depth, deepest, C, bb.frozen_stages, bb.pretrained, bb.num_stages, neck=fpn,
                                 checkpointing=bb.checkpointing)
    encoder = BEVFormerEncoder(bf.encoder_layers, C, bf.num_heads, bf.num_levels, bf.ffn_channels, bf.dropout,
                               bf.tsa_points, bf.sca_points)
    decoder = Decoder(bf.decoder_layers, C, bf.num_heads, bf.ffn_channels, bf.dropout, bf.decoder_points)
    class_ids = sorted({i for task in cfg.head.tasks for i in task})
    head = DETRHead(C, bf.decoder_layers, class_ids, cfg.bev_range, cfg.z_range, bf.branch_layers,
                    (bf.cls_weight, bf.bbox_weight), (bf.focal_alpha, bf.focal_gamma), bf.aux_loss,
                    bf.max_per_sample, bf.score_threshold)
    model = BEVFormerDetector(image_encoder, encoder, decoder, head, cfg.num_cameras, (H, W), bf.bev_size,
                              cfg.bev_range, cfg.z_range, bf.pillar_points, bf.num_queries, bf.temporal)
    counts = parameter_counts(model)
    logger.info("built BEVFormer detector: ResNet-%d (%d stages), BEV %dx%d queries, %d+%d layers, %d queries, "
                "%.2fM parameters (%.2fM trainable)", bb.depth, bb.num_stages, bf.bev_size, bf.bev_size,
                bf.encoder_layers, bf.decoder_layers, bf.num_queries, counts["total"] / 1e6, counts["trainable"] / 1e6)
    return model
