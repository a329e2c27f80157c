"""Adjacent view pairs from the calibration alone (no camera names).

Two cameras are *adjacent* when their viewing frustums overlap within the depth range:
a grid of frustum samples of camera i (pixels x log-spaced depths) is transformed into
camera j, and the fraction that lands inside image j in front of it is the overlap
``o[i, j]``. The ordered pairs (i, j) and (j, i) are kept when ``max(o[i, j], o[j, i])``
reaches ``min_overlap`` in any sample of the batch, so a pair set is shared by the batch
and per-pixel validity handles the rest. This works for nuScenes' ring of 6, Waymo's 5
front/side cameras, or any user rig.

Temporal pairs join each current camera with itself in the previous key frame.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from udga.losses.warp import reproject, relative_transforms

__all__ = ["NoOverlapError", "frustum_overlap", "spatial_pairs", "temporal_pairs"]


class NoOverlapError(ValueError):
    """A rig without any adjacent camera pair while a multi-view loss is on."""


def _frustum_samples(image_hw: tuple[int, int], depth_range: tuple[float, float], grid: tuple[int, int, int], device: torch.device) -> tuple[Tensor, Tensor]:
    """Pixels [M, 2] and depths [M] of a (rows x cols x depths) frustum grid, M = rows*cols*depths."""
    H, W = image_hw
    rows, cols, nd = grid
    near, far = depth_range
    if not (0 < near < far):
        raise ValueError(f"pair depth_range must satisfy 0 < near < far, got {depth_range}")
    v = (torch.arange(rows, device=device, dtype=torch.float32) + 0.5) * (H / rows) - 0.5
    u = (torch.arange(cols, device=device, dtype=torch.float32) + 0.5) * (W / cols) - 0.5
    d = torch.logspace(math.log10(near), math.log10(far), nd, device=device, dtype=torch.float32)
    vv, uu, dd = torch.meshgrid(v, u, d, indexing="ij")  # [rows, cols, nd]
    return torch.stack([uu, vv], -1).reshape(-1, 2), dd.reshape(-1)


def frustum_overlap(
    K: Tensor, A: Tensor, image_hw: tuple[int, int], depth_range: tuple[float, float], grid: tuple[int, int, int] = (12, 24, 12)
) -> Tensor:
    """Overlap fractions o [B, N, N]: share of camera i's frustum samples seen by camera j (diagonal 0).

    Args:
        K: [B, N, 3, 3] augmented intrinsics (camera -> input pixel).
        A: [B, N, 4, 4] augmented extrinsics (camera -> augmented ego frame).
        image_hw: network input (H, W) in pixels.
        depth_range: (near, far) metres of the samples; seen points must also lie beyond ``near`` in j.
    """
    B, N = K.shape[:2]
    uv, d = _frustum_samples(image_hw, depth_range, grid, K.device)  # [M, 2], [M]
    ii, jj = torch.meshgrid(torch.arange(N, device=K.device), torch.arange(N, device=K.device), indexing="ij")
    ii, jj = ii.reshape(-1), jj.reshape(-1)  # [N*N]
    T = relative_transforms(A[:, ii], A[:, jj])  # [B, NN, 4, 4]
    depth = d.expand(B, N * N, -1)  # [B, NN, M]
    uv_j, z_j, _ = reproject(uv, depth, K[:, ii], K[:, jj], T)
    H, W = image_hw
    seen = (z_j > depth_range[0]) & (uv_j[..., 0] >= -0.5) & (uv_j[..., 0] <= W - 0.5)
    seen &= (uv_j[..., 1] >= -0.5) & (uv_j[..., 1] <= H - 0.5)
    frac = seen.float().mean(-1).reshape(B, N, N)
    return frac * (1 - torch.eye(N, device=K.device))


def spatial_pairs(overlap: Tensor, min_overlap: float) -> list[tuple[int, int]]:
    """Ordered adjacent pairs (i, j), both directions, from overlap fractions [B, N, N]."""
    sym = torch.maximum(overlap, overlap.transpose(1, 2)).amax(0)  # [N, N]
    idx = torch.nonzero(sym >= min_overlap).tolist()
    return [(int(i), int(j)) for i, j in idx if i != j]


def temporal_pairs(num_cameras: int) -> list[tuple[int, int]]:
    """(i, N + i): current camera i with the same camera in the previous key frame (view N + i)."""
    return [(i, num_cameras + i) for i in range(num_cameras)]
