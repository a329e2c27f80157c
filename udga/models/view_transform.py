"""Lift-splat view transform: frustum geometry and voxel pooling into the BEV grid.

Frustum point ``(d, r, c)`` of camera ``n`` is the feature cell ``(r, c)`` at stride ``s``,
whose centre is the network-input pixel ``(c*s + (s-1)/2, r*s + (s-1)/2)``, lifted to the
depth-bin centre ``dmin + (d + 0.5) * step`` (camera z). It is mapped through the inverse
image augmentation (input pixel -> stored pixel), ``K^-1`` (camera frame), ``cam2ego``
(key-frame ego frame) and ``bev_aug`` (augmented ego frame), and falls in BEV cell
``floor((x + bev_range) / res)``, ``floor((y + bev_range) / res)`` when its z is inside
``z_range`` (docs/ARCHITECTURE.md, pixel and grid conventions).
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from udga.geometry import transform_points, unproject_points
from udga.ops import voxel_pool

__all__ = ["LiftSplat", "depth_bin_centres", "num_depth_bins", "focal_depth_scale", "input_focal_lengths"]


def num_depth_bins(depth_bins: tuple[float, float, float]) -> int:
    """D = round((dmax - dmin) / step)."""
    dmin, dmax, step = depth_bins
    D = int(round((dmax - dmin) / step))
    if D <= 0:
        raise ValueError(f"model.depth_bins {tuple(depth_bins)} give {D} bins")
    return D


def depth_bin_centres(depth_bins: tuple[float, float, float]) -> torch.Tensor:
    """[D] bin centres dmin + (k + 0.5) * step, metres."""
    dmin, _, step = depth_bins
    return dmin + (torch.arange(num_depth_bins(depth_bins), dtype=torch.float64) + 0.5) * step


def focal_depth_scale(intrinsics: torch.Tensor, img_aug: torch.Tensor, constant: float) -> torch.Tensor:
    """k [B, N] of focal depth normalisation: ``constant * sqrt(fx'^-2 + fy'^-2)``, where fx', fy' are the
    network input's focal lengths (the column norms of the 2 x 2 block of ``img_aug @ K``, so an in-plane
    rotation leaves them unchanged). A bin holding n lifts to d = n / k metres: n = d k is proportional to d / f,
    which an object's apparent size fixes whatever the camera.

    Args:
        intrinsics [B, N, 3, 3] of the stored images, img_aug [B, N, 3, 3] stored -> input pixels.
    """
    with torch.autocast(device_type=intrinsics.device.type, enabled=False):
        f = input_focal_lengths(intrinsics, img_aug)  # [B, N, 2] (fx', fy')
        return float(constant) * torch.sqrt((1.0 / f ** 2).sum(-1))


def input_focal_lengths(intrinsics: torch.Tensor, img_aug: torch.Tensor) -> torch.Tensor:
    """[B, N, 2] fx', fy' of the network input: the column norms of the 2 x 2 block of ``img_aug @ K`` (an in-plane
    rotation or a flip leaves them unchanged), fp32."""
    return (img_aug.float() @ intrinsics.float())[..., :2, :2].norm(dim=-2)


class LiftSplat(nn.Module):
    """Frustum geometry (``get_geometry``) and pooling of depth x context into BEV (``forward``).

    Args:
        feat_size: (h, w) feature map size.
        stride: feature stride s w.r.t. the network input.
        depth_bins: (dmin, dmax, step) metres.
        bev_range: half extent of the BEV grid, metres.
        bev_resolution: cell size, metres.
        z_range: (zmin, zmax) of the single z cell, metres.
    """

    def __init__(self, feat_size: tuple[int, int], stride: int, depth_bins: tuple[float, float, float],
                 bev_range: float, bev_resolution: float, z_range: tuple[float, float]) -> None:
        super().__init__()
        h, w = feat_size
        self.bev_range, self.bev_resolution, self.z_range = float(bev_range), float(bev_resolution), tuple(z_range)
        cells = 2 * bev_range / bev_resolution
        if abs(cells - round(cells)) > 1e-6:
            raise ValueError(f"model.bev_range {bev_range} is not a whole number of bev_resolution {bev_resolution} cells")
        self.grid = (int(round(cells)), int(round(cells)))  # (X, Y)
        centres = depth_bin_centres(depth_bins).float()  # [D]
        u = torch.arange(w, dtype=torch.float32) * stride + (stride - 1) / 2  # [w] input-pixel x of each column
        v = torch.arange(h, dtype=torch.float32) * stride + (stride - 1) / 2  # [h]
        D = centres.numel()
        frustum = torch.stack(
            [u.view(1, 1, w).expand(D, h, w), v.view(1, h, 1).expand(D, h, w), centres.view(D, 1, 1).expand(D, h, w)], -1
        )  # [D, h, w, 3] (input u, input v, depth)
        self.register_buffer("frustum", frustum, persistent=False)
        self.register_buffer("bin_centres", centres, persistent=False)

    def get_geometry(self, intrinsics: torch.Tensor, cam2ego: torch.Tensor, img_aug: torch.Tensor, bev_aug: torch.Tensor,
                     depth_scale: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Frustum points in the augmented ego frame.

        Args:
            intrinsics [B, N, 3, 3], cam2ego [B, N, 4, 4], img_aug [B, N, 3, 3], bev_aug [B, 4, 4].
            depth_scale: [B, N] k of focal depth normalisation (bin centre n -> n / k metres); None: metres.
        Returns:
            [B, N, D, h, w, 3] points, metres, augmented ego frame (fp32).
        """
        B, N = intrinsics.shape[:2]
        D, h, w, _ = self.frustum.shape
        with torch.autocast(device_type=intrinsics.device.type, enabled=False):
            pts = self.frustum.reshape(1, 1, -1, 3).expand(B, N, -1, 3)  # [B, N, P, 3]
            uv1 = torch.cat([pts[..., :2], torch.ones_like(pts[..., :1])], -1)  # input pixels, homogeneous
            stored = uv1 @ torch.linalg.inv(img_aug.float()).transpose(-1, -2)  # [B, N, P, 3] stored pixels
            stored = stored[..., :2] / stored[..., 2:3]
            depth = pts[..., 2] if depth_scale is None else pts[..., 2] / depth_scale.float()[..., None]  # [B, N, P] metres
            cam = unproject_points(intrinsics.float(), stored, depth)  # [B, N, P, 3] camera frame
            ego = transform_points(cam2ego.float(), cam)  # key-frame ego frame
            aug = transform_points(bev_aug.float()[:, None], ego)  # augmented ego frame
        return aug.view(B, N, D, h, w, 3)

    def points_to_cells(self, points: torch.Tensor) -> torch.Tensor:
        """[..., 3] augmented-ego points -> [..., 2] int64 (x cell, y cell); -1 outside z_range."""
        cells = torch.floor((points[..., :2] + self.bev_range) / self.bev_resolution).long()
        z = points[..., 2]
        inside_z = (z >= self.z_range[0]) & (z < self.z_range[1])
        return torch.where(inside_z[..., None], cells, torch.full_like(cells, -1))

    def forward(self, depth_probs: torch.Tensor, context: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """depth_probs [B, N, D, h, w], context [B, N, C, h, w], points [B, N, D, h, w, 3] -> BEV [B, C, Y, X]."""
        return voxel_pool(depth_probs, context, self.points_to_cells(points), self.grid)
