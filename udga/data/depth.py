"""LiDAR points -> per-camera depth maps at the feature stride (docs/ARCHITECTURE.md).

A point projected to network-input pixel ``(u, v)`` falls in cell
``(floor((v + 0.5) / s), floor((u + 0.5) / s))``; a cell holds the minimum camera-frame z
("depth") of its points, 0 where it has none.
"""

from __future__ import annotations

import numpy as np

from udga.geometry import invert_transform, project_points, transform_points

__all__ = ["lidar_depth_maps", "cell_centre_pixels", "true_depth_cells"]


def lidar_depth_maps(
    points_ego: np.ndarray,
    cam2ego: np.ndarray,
    K: np.ndarray,
    img_aug: np.ndarray,
    input_hw: tuple[int, int],
    stride: int,
    min_depth: float = 0.1,
) -> np.ndarray:
    """Depth maps of every camera.

    Args:
        points_ego: [P, 3] LiDAR points in the key-frame ego frame (before BEV augmentation).
        cam2ego: [N, 4, 4] OpenCV camera -> key-frame ego frame.
        K: [N, 3, 3] intrinsics of the stored images.
        img_aug: [N, 3, 3] stored-image pixel -> network-input pixel.
        input_hw: network input (H, W); both divisible by ``stride``.
        stride: feature stride s.
        min_depth: points closer than this (m, camera z) are ignored.
    Returns:
        float32 [N, H / s, W / s], metres, 0 where empty.
    """
    H, W = input_hw
    if H % stride or W % stride:
        raise ValueError(f"input size {H}x{W} is not divisible by the depth stride {stride}")
    hs, ws = H // stride, W // stride
    N = cam2ego.shape[0]
    out = np.full((N, hs * ws), np.inf, dtype=np.float64)
    pts = np.asarray(points_ego, dtype=np.float64).reshape(-1, 3)
    for n in range(N):
        cam = transform_points(invert_transform(cam2ego[n].astype(np.float64)), pts)  # [P, 3] camera frame
        uv, d = project_points(img_aug[n].astype(np.float64) @ K[n].astype(np.float64), cam)  # [P, 2], [P]
        col = np.floor((uv[:, 0] + 0.5) / stride)
        row = np.floor((uv[:, 1] + 0.5) / stride)
        ok = (d > min_depth) & (col >= 0) & (col < ws) & (row >= 0) & (row < hs)
        idx = row[ok].astype(np.int64) * ws + col[ok].astype(np.int64)
        np.minimum.at(out[n], idx, d[ok])
    out[np.isinf(out)] = 0.0
    return out.reshape(N, hs, ws).astype(np.float32)


def cell_centre_pixels(input_hw: tuple[int, int], stride: int) -> np.ndarray:
    """[3, h*w] homogeneous network-input pixels of the depth-cell centres, row-major: ``(s - 1) / 2 + s * index``
    (docs/ARCHITECTURE.md; ``udga.losses.warp.cell_centres`` is the same grid in torch)."""
    h, w = input_hw[0] // stride, input_hw[1] // stride
    off = (stride - 1) / 2.0
    vv, uu = np.meshgrid(np.arange(h) * stride + off, np.arange(w) * stride + off, indexing="ij")
    return np.stack([uu.ravel(), vv.ravel(), np.ones(h * w)])


def true_depth_cells(depth: np.ndarray, img_aug: np.ndarray, input_hw: tuple[int, int], stride: int,
                     planar_tolerance: float = 0.02) -> np.ndarray:
    """A dense true depth map of a stored image (``make_synthetic.py --save-depth``) at the depth cells.

    Each cell takes the depth of the ray through its centre (input pixel ``(s - 1) / 2 + s * index``, the
    point the losses reproject), mapped into the stored image through ``img_aug``. Inverse depth is
    interpolated bilinearly there, which is exact on a plane (inverse depth is affine in the pixel), when
    the 4 x 4 stored pixels around the point lie on one plane: every second difference of their inverse
    depth, along rows and columns, is within ``planar_tolerance`` of the inverse depth. Elsewhere (a depth
    edge, the sky) the nearest stored pixel is used.

    Args:
        depth: [H0, W0] camera z (metres) of the stored image, 0 where nothing was hit; render it finer
            than the input (>= 2x) so that a cell centre lies within a fraction of a cell of its samples.
        img_aug: [3, 3] stored pixel -> network-input pixel.
        input_hw: network input (H, W); stride: depth-cell stride s.
    Returns:
        float32 [H / s, W / s] metres, 0 on the sky and outside the stored image.
    """
    h, w = input_hw[0] // stride, input_hw[1] // stride
    src = np.linalg.inv(np.asarray(img_aug, dtype=np.float64)) @ cell_centre_pixels(input_hw, stride)
    x, y = src[0] / src[2], src[1] / src[2]  # [M] stored-image pixels
    d = np.asarray(depth, dtype=np.float64)
    H0, W0 = d.shape
    inside = (x >= -0.5) & (x <= W0 - 0.5) & (y >= -0.5) & (y <= H0 - 0.5)
    x0 = np.clip(np.floor(x), 0, W0 - 2).astype(np.int64)
    y0 = np.clip(np.floor(y), 0, H0 - 2).astype(np.int64)
    fx, fy = np.clip(x - x0, 0, 1), np.clip(y - y0, 0, 1)
    inv = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)
    k = np.arange(-1, 3)
    rows = np.clip(y0[:, None] + k, 0, H0 - 1)[:, :, None]  # [M, 4, 1]
    cols = np.clip(x0[:, None] + k, 0, W0 - 1)[:, None, :]  # [M, 1, 4]
    patch = inv[rows, cols]  # [M, 4, 4] inverse depth around the point
    second = np.maximum(np.abs(np.diff(patch, 2, axis=1)).max((1, 2)), np.abs(np.diff(patch, 2, axis=2)).max((1, 2)))
    planar = (d[rows, cols] > 0).all((1, 2)) & (second <= planar_tolerance * patch[:, 1:3, 1:3].mean((1, 2)))
    quad = patch[:, 1:3, 1:3]  # [M, 2, 2]
    bil = (quad[:, 0, 0] * (1 - fx) * (1 - fy) + quad[:, 0, 1] * fx * (1 - fy) + quad[:, 1, 0] * (1 - fx) * fy
           + quad[:, 1, 1] * fx * fy)
    near = d[np.clip(np.round(y), 0, H0 - 1).astype(np.int64), np.clip(np.round(x), 0, W0 - 1).astype(np.int64)]
    out = np.where(planar, 1.0 / np.maximum(bil, 1e-9), near)
    return np.where(inside, out, 0.0).reshape(h, w).astype(np.float32)
