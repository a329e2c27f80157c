"""Camera-aware DepthNet (BEVDepth): SE-gated context and depth branches, residual blocks + ASPP."""

from __future__ import annotations

from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from udga.models.blocks import conv_bn_relu, residual_stage, run_checkpointed
from udga.models.geometry_maps import geometry_channels

__all__ = ["DepthNet", "camera_vector", "CAMERA_VECTOR_DIM", "CAMERA_VECTOR_NAMES", "CAMERA_NORMS"]

CAMERA_NORMS = ("batchnorm", "scaled")

CAMERA_VECTOR_DIM = 27  # fx, fy, cx, cy (4) + img_aug rows 0-1 (6) + bev_aug (5) + cam2ego[:3] (12)
# the entries of camera_vector, in order: intrinsics, image augmentation rows, BEV augmentation, extrinsic rows
CAMERA_VECTOR_NAMES = (["fx", "fy", "cx", "cy"] + [f"ida{i}" for i in range(6)] + [f"bda{i}" for i in range(5)]
                       + [f"ext{r}{c}" for r in range(3) for c in range(4)])


def camera_vector(intrinsics: torch.Tensor, img_aug: torch.Tensor, bev_aug: torch.Tensor, cam2ego: torch.Tensor,
                  input_size: Optional[tuple[int, int]] = None) -> torch.Tensor:
    """The per-camera vector the DepthNet conditions on.

    Args:
        intrinsics: [B, N, 3, 3] K of the stored image.
        img_aug: [B, N, 3, 3] stored pixel -> input pixel.
        bev_aug: [B, 4, 4] ego -> augmented ego.
        cam2ego: [B, N, 4, 4] camera -> ego (before BEV augmentation).
        input_size: None: BEVDepth's vector (fx, fy, cx, cy of the stored image, in pixels).
            (H, W): the intrinsics of the network input, ``img_aug @ K``, divided by its size
            (fx / W, fy / H, cx / W, cy / H): unit-free, the same for a rig stored at any resolution.
    Returns:
        [B, N, 27].
    """
    B, N = intrinsics.shape[:2]
    if input_size is not None:
        K = img_aug @ intrinsics  # [B, N, 3, 3] input-pixel intrinsics
        H, W = input_size
        k = torch.stack([K[..., 0, 0] / W, K[..., 1, 1] / H, K[..., 0, 2] / W, K[..., 1, 2] / H], -1)  # [B, N, 4]
    else:
        k = torch.stack([intrinsics[..., 0, 0], intrinsics[..., 1, 1], intrinsics[..., 0, 2], intrinsics[..., 1, 2]], -1)  # [B, N, 4]
    ida = img_aug[..., :2, :].reshape(B, N, 6)  # [B, N, 6] rotation/scale and translation rows
    bda = torch.stack([bev_aug[:, 0, 0], bev_aug[:, 0, 1], bev_aug[:, 1, 0], bev_aug[:, 1, 1], bev_aug[:, 2, 2]], -1)
    bda = bda[:, None].expand(B, N, 5)  # [B, N, 5]
    ext = cam2ego[..., :3, :].reshape(B, N, 12)  # [B, N, 12]
    return torch.cat([k, ida, bda, ext], -1).float()


class _Mlp(nn.Module):
    def __init__(self, cin: int, hidden: int, cout: int) -> None:
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(cin, hidden), nn.Linear(hidden, cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.relu(self.fc1(x)))


class _SEGate(nn.Module):
    """x * sigmoid(W2 relu(W1 v)): channel gates from the camera embedding v."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.reduce = nn.Conv2d(channels, channels, 1)
        self.expand = nn.Conv2d(channels, channels, 1)

    def forward(self, x: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        gate = torch.sigmoid(self.expand(F.relu(self.reduce(v))))  # [BN, C, 1, 1]
        return x * gate


class _ASPP(nn.Module):
    """Atrous spatial pyramid pooling: 1x1, three dilated 3x3 and an image-pool branch."""

    def __init__(self, channels: int, mid: int, dilations: Sequence[int], dropout: float) -> None:
        super().__init__()
        self.branches = nn.ModuleList(
            [conv_bn_relu(channels, mid, kernel=1, padding=0)] + [conv_bn_relu(channels, mid, 3, dilation=d) for d in dilations]
        )
        self.pool = conv_bn_relu(channels, mid, kernel=1, padding=0)
        self.project = conv_bn_relu(mid * (len(dilations) + 2), channels, kernel=1, padding=0)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = [b(x) for b in self.branches]
        pooled = self.pool(F.adaptive_avg_pool2d(x, 1))  # [BN, mid, 1, 1]
        outs.append(pooled.expand(-1, -1, *x.shape[-2:]))
        return self.dropout(self.project(torch.cat(outs, 1)))


class DepthNet(nn.Module):
    """Image features + camera vector -> depth logits and context features.

    Args:
        in_channels: image feature channels.
        mid_channels: width of the shared reduce conv, MLPs, SE gates and depth trunk.
        context_channels: C.
        depth_channels: D.
        num_res_blocks, aspp_channels, aspp_dilations, aspp_dropout: the depth branch.
        camera_norm: ``batchnorm`` (BEVDepth: BatchNorm1d over the pixel/metre camera vector) or
            ``scaled`` (the vector of :func:`camera_vector` with ``input_size``, unnormalised).
        camera_frame: ``sensor`` (the vector's extrinsics are cam2ego) or ``augmented`` (bev_aug @ cam2ego);
            read by the detector, which builds the vector.
        checkpointing: recompute the residual blocks' activations in backward (``model.depthnet.checkpointing``).
        geometry_maps: the per-cell maps of :mod:`udga.models.geometry_maps` concatenated to the image features
            before the shared reduce conv (``model.depthnet.geometry_maps``; empty: none, the BEVDepth DepthNet);
            built by the detector.
    """

    def __init__(self, in_channels: int, mid_channels: int, context_channels: int, depth_channels: int,
                 num_res_blocks: int = 3, aspp_channels: int = 256, aspp_dilations: Sequence[int] = (6, 12, 18),
                 aspp_dropout: float = 0.5, camera_norm: str = "batchnorm", camera_frame: str = "sensor",
                 checkpointing: bool = False, geometry_maps: Sequence[str] = ()) -> None:
        super().__init__()
        if camera_norm not in CAMERA_NORMS:
            raise ValueError(f"model.depthnet.camera_norm must be one of {CAMERA_NORMS}, got {camera_norm!r}")
        if camera_frame not in ("sensor", "augmented"):
            raise ValueError(f"model.depthnet.camera_frame must be 'sensor' or 'augmented', got {camera_frame!r}")
        self.camera_norm, self.camera_frame, self.checkpointing = camera_norm, camera_frame, checkpointing
        self.geometry_maps = tuple(geometry_maps)
        self.geometry_channels = geometry_channels(self.geometry_maps)
        self.reduce = conv_bn_relu(in_channels + self.geometry_channels, mid_channels)
        # batchnorm (BEVDepth): running statistics of the source rig(s); a camera parameter that is
        # constant there (every cx of one rig) gets a near-zero variance, so another rig's value is
        # thousands of standard deviations out. scaled: unit-free input intrinsics, no statistics.
        self.cam_bn = nn.BatchNorm1d(CAMERA_VECTOR_DIM) if camera_norm == "batchnorm" else nn.Identity()
        self.context_mlp = _Mlp(CAMERA_VECTOR_DIM, mid_channels, mid_channels)
        self.context_se = _SEGate(mid_channels)
        self.context_out = nn.Conv2d(mid_channels, context_channels, 1)
        self.depth_mlp = _Mlp(CAMERA_VECTOR_DIM, mid_channels, mid_channels)
        self.depth_se = _SEGate(mid_channels)
        self.depth_trunk = nn.Sequential(
            residual_stage(mid_channels, mid_channels, num_res_blocks),
            _ASPP(mid_channels, aspp_channels, aspp_dilations, aspp_dropout),
        )
        self.depth_out = nn.Conv2d(mid_channels, depth_channels, 1)

    def forward(self, feats: torch.Tensor, cam_vec: torch.Tensor,
                geometry: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """feats [BN, Cin, h, w], cam_vec [BN, 27], geometry [BN, G, h, w] (with ``geometry_maps``) ->
        (depth logits [BN, D, h, w], context [BN, C, h, w])."""
        if (geometry is None) != (self.geometry_channels == 0) or (
                geometry is not None and geometry.shape[1] != self.geometry_channels):
            got = None if geometry is None else tuple(geometry.shape)
            raise ValueError(f"DepthNet built with geometry maps {list(self.geometry_maps)} "
                             f"({self.geometry_channels} channels) was given geometry {got}")
        x = self.reduce(feats if geometry is None else torch.cat([feats, geometry.to(feats.dtype)], 1))
        v = self.cam_bn(cam_vec.to(x.dtype))  # [BN, 27]
        ctx_gate_in = self.context_mlp(v)[..., None, None]  # [BN, mid, 1, 1]
        depth_gate_in = self.depth_mlp(v)[..., None, None]
        context = self.context_out(self.context_se(x, ctx_gate_in))
        d = self.depth_se(x, depth_gate_in)
        for block in self.depth_trunk[0]:  # the residual blocks, each recomputed in backward with checkpointing
            d = run_checkpointed(block, d, self.checkpointing)
        depth = self.depth_out(self.depth_trunk[1](d))  # ASPP, then the bin logits
        return depth, context
