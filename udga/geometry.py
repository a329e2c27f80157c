"""Pure geometric transforms, vectorised, for torch tensors and numpy arrays alike.

Conventions (docs/ARCHITECTURE.md):

- ego frame: x forward, y left, z up; origin on the road below the rear axle (z = 0 is ground);
- camera frame: OpenCV, x right, y down, z forward;
- quaternions: (w, x, y, z);
- boxes: (x, y, z, l, w, h, yaw), geometric centre, yaw from +x towards +y in [-pi, pi);
- a transform ``T_a_from_b`` (4x4) maps points in frame b to frame a: ``p_a = T @ p_b``.

Every function accepts leading batch dimensions and returns the input's array type.
"""

from __future__ import annotations

import importlib
import math
import sys
from typing import Any, Union

import numpy as np


class _LazyTorch:
    """``torch``, imported on first attribute access: the numpy paths (the synthetic world's
    worker processes, config tools) never pay torch's import time."""

    def __getattr__(self, name: str) -> Any:
        return getattr(importlib.import_module("torch"), name)


torch = _LazyTorch()
Array = Union[np.ndarray, "torch.Tensor"]

__all__ = [
    "height_scaling_homography",
    "CV_TO_BODY",
    "wrap_angle",
    "normalize_quaternion",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "yaw_to_quat",
    "quat_to_yaw",
    "rotmat_to_yaw",
    "rpy_to_rotmat",
    "make_transform",
    "invert_transform",
    "transform_points",
    "project_points",
    "unproject_points",
    "box_corners",
    "camera_to_ego_from_mount",
]

# Rotation taking OpenCV camera axes (x right, y down, z forward) to body axes
# (x forward, y left, z up): the columns are the camera axes expressed in the body frame.
CV_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _is_torch(x: Array) -> bool:
    mod = sys.modules.get("torch")  # an array can only be a tensor once torch is imported
    return mod is not None and isinstance(x, mod.Tensor)


def _like(value: np.ndarray, ref: Array) -> Array:
    """A numpy constant as the array type, dtype and device of ``ref``."""
    if _is_torch(ref):
        dtype = ref.dtype if ref.is_floating_point() else torch.float32
        return torch.as_tensor(value, dtype=dtype, device=ref.device)
    return np.asarray(value, dtype=ref.dtype if np.issubdtype(np.asarray(ref).dtype, np.floating) else np.float64)


def _stack(items: list, axis: int, ref: Array) -> Array:
    return torch.stack(items, dim=axis) if _is_torch(ref) else np.stack(items, axis=axis)


def _atan2(y: Array, x: Array) -> Array:
    return torch.atan2(y, x) if _is_torch(y) else np.arctan2(y, x)


def _cos(x: Array) -> Array:
    return torch.cos(x) if _is_torch(x) else np.cos(x)


def _sin(x: Array) -> Array:
    return torch.sin(x) if _is_torch(x) else np.sin(x)


def _swap_last(x: Array) -> Array:
    return x.transpose(-1, -2) if _is_torch(x) else np.swapaxes(x, -1, -2)


def wrap_angle(angle: Array) -> Array:
    """Wrap angles (radians) into [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def normalize_quaternion(q: Array, tol: float = 1e-3) -> Array:
    """Normalise (w, x, y, z) quaternions whose norm is within ``tol`` of 1; raise otherwise.

    Args:
        q: [..., 4].
    Raises:
        ValueError: when some | |q| - 1 | >= tol (a corrupt calibration or pose).
    """
    if _is_torch(q):
        norm = torch.linalg.norm(q, dim=-1, keepdim=True)
        dev = float((norm - 1).abs().max()) if norm.numel() else 0.0
    else:
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
        dev = float(np.abs(norm - 1).max()) if norm.size else 0.0
    if dev >= tol:
        raise ValueError(f"quaternion norm is off by {dev:.3g} (>= {tol}); expected a unit quaternion (w, x, y, z)")
    return q / norm


def quat_to_rotmat(q: Array) -> Array:
    """(w, x, y, z) unit quaternions [..., 4] -> rotation matrices [..., 3, 3]."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return _stack([_stack(r, -1, q) for r in rows], -2, q)


def rotmat_to_quat(R: Array) -> Array:
    """Rotation matrices [..., 3, 3] -> (w, x, y, z) unit quaternions [..., 4] with w >= 0."""
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # four candidate (unnormalised) quaternions; pick the numerically largest per element
    cands = [
        _stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1, R),
        _stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1, R),
        _stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1, R),
        _stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1, R),
    ]
    diag = _stack([1 + tr, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1, R)
    allc = _stack(cands, -2, R)  # [..., 4 candidates, 4]
    if _is_torch(R):
        idx = diag.argmax(-1)
        q = torch.take_along_dim(allc, idx[..., None, None].expand(*idx.shape, 1, 4), dim=-2)[..., 0, :]
        q = q / torch.linalg.norm(q, dim=-1, keepdim=True)
        return torch.where(q[..., :1] < 0, -q, q)
    idx = np.argmax(diag, axis=-1)
    q = np.take_along_axis(allc, idx[..., None, None].repeat(4, -1), axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def yaw_to_quat(yaw: Array) -> Array:
    """Rotation about +z by ``yaw`` [...] -> (w, x, y, z) [..., 4]."""
    half = yaw * 0.5
    zero = half * 0
    return _stack([_cos(half), zero, zero, _sin(half)], -1, yaw)


def rotmat_to_yaw(R: Array) -> Array:
    """Heading of the rotated +x axis in the xy plane, [..., 3, 3] -> [...] in [-pi, pi)."""
    return wrap_angle(_atan2(R[..., 1, 0], R[..., 0, 0]))


def quat_to_yaw(q: Array) -> Array:
    """Heading (yaw) of (w, x, y, z) quaternions [..., 4] -> [...] in [-pi, pi)."""
    return rotmat_to_yaw(quat_to_rotmat(q))


def rpy_to_rotmat(roll: Array, pitch: Array, yaw: Array) -> Array:
    """Intrinsic z-y'-x'' (yaw, then pitch, then roll) rotation: R = Rz(yaw) Ry(pitch) Rx(roll).

    Angles in radians, broadcastable [...] -> [..., 3, 3]. Positive pitch tilts +x towards -z
    (nose down) under the right-hand rule about +y.
    """
    cr, sr, cp, sp, cy, sy = _cos(roll), _sin(roll), _cos(pitch), _sin(pitch), _cos(yaw), _sin(yaw)
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return _stack([_stack(r, -1, cy) for r in rows], -2, cy)


def make_transform(R: Array, t: Array) -> Array:
    """Rotation [..., 3, 3] and translation [..., 3] -> homogeneous transform [..., 4, 4]."""
    if _is_torch(R):
        T = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    else:
        T = np.zeros(R.shape[:-2] + (4, 4), dtype=np.result_type(R, t, np.float32))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_transform(T: Array) -> Array:
    """Inverse of rigid transforms [..., 4, 4] (exact for rotation + translation)."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = _swap_last(R)
    return make_transform(Rt, -(Rt @ t[..., None])[..., 0])


def transform_points(T: Array, points: Array) -> Array:
    """Apply transforms [..., 4, 4] to points [..., P, 3] -> [..., P, 3]."""
    R = T[..., :3, :3]
    t = T[..., None, :3, 3]
    return points @ _swap_last(R) + t


def project_points(K: Array, points_cam: Array, eps: float = 1e-6) -> tuple[Array, Array]:
    """Pinhole projection of camera-frame points.

    Args:
        K: intrinsics [..., 3, 3].
        points_cam: [..., P, 3] in the OpenCV camera frame.
    Returns:
        (uv [..., P, 2] pixels, depth [..., P] along +z). Points behind the camera get
        uv from a clamped depth; mask them with ``depth > 0``.
    """
    depth = points_cam[..., 2]
    safe = depth.clamp(min=eps) if _is_torch(depth) else np.maximum(depth, eps)
    uvw = points_cam @ _swap_last(K)
    uv = uvw[..., :2] / safe[..., None]
    return uv, depth


def unproject_points(K: Array, uv: Array, depth: Array) -> Array:
    """Back-project pixels [..., P, 2] at z-depth [..., P] to camera-frame points [..., P, 3]."""
    ones = uv[..., :1] * 0 + 1
    pix = (torch.cat if _is_torch(uv) else np.concatenate)([uv, ones], -1)
    Kinv = torch.linalg.inv(K) if _is_torch(K) else np.linalg.inv(K)
    rays = pix @ _swap_last(Kinv)
    return rays * depth[..., None]


# corner order: x (length) +/- , y (width) +/-, z (height) +/- ; bottom face first
_CORNER_SIGNS = np.array(
    [[1, 1, -1], [1, -1, -1], [-1, -1, -1], [-1, 1, -1], [1, 1, 1], [1, -1, 1], [-1, -1, 1], [-1, 1, 1]],
    dtype=np.float64,
) * 0.5


def box_corners(boxes: Array) -> Array:
    """The 8 corners of boxes (x, y, z, l, w, h, yaw) [..., 7] -> [..., 8, 3], same frame.

    Corners 0-3 are the bottom face (counter-clockwise seen from above, starting front-left),
    4-7 the top face in the same order.
    """
    signs = _like(_CORNER_SIGNS, boxes)
    dims = boxes[..., None, 3:6]  # [..., 1, 3]
    local = signs * dims  # [..., 8, 3]
    yaw = boxes[..., 6]
    c, s = _cos(yaw)[..., None], _sin(yaw)[..., None]
    x = local[..., 0] * c - local[..., 1] * s
    y = local[..., 0] * s + local[..., 1] * c
    rotated = _stack([x, y, local[..., 2]], -1, boxes)
    return rotated + boxes[..., None, :3]


def camera_to_ego_from_mount(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """cam-to-ego [4, 4] of a camera mounted at (x, y, z) m with body roll/pitch/yaw (radians).

    The mount angles rotate a forward-looking body frame (x forward, y left, z up); the
    camera frame is then the OpenCV frame attached to it. yaw = 0 looks along ego +x,
    positive pitch looks down.
    """
    R_body = rpy_to_rotmat(np.float64(roll), np.float64(pitch), np.float64(yaw))
    return make_transform(R_body @ CV_TO_BODY, np.array([x, y, z], dtype=np.float64))



def height_scaling_homography(K: np.ndarray, cam2ego: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """How a camera sees the world scaled vertically by ``scale`` (ego z -> scale * z, the road plane fixed).

    The twin camera keeps the real one's orientation and x, y, at the height ``scale * z``. It sees the scaled
    world through a linear map of the real camera's coordinates, ``A = R^T diag(1, 1, scale) R`` (R: camera -> ego
    rotation), so its image is the real one through the homography ``K A K^-1``. For a level camera this stretches
    the image about the horizon row (v -> cy + scale * (v - cy)) and keeps every depth.

    Args:
        K: [3, 3] intrinsics of the (undistorted) image; the twin keeps them.
        cam2ego: [4, 4] the real camera -> ego.
        scale: the vertical scale (> 0).

    Returns:
        (twin cam2ego [4, 4], H [3, 3]: real pixel -> twin pixel).
    """
    if not scale > 0:
        raise ValueError(f"height_scaling_homography: scale must be > 0, got {scale}")
    K = np.asarray(K, dtype=np.float64)
    twin = np.array(cam2ego, dtype=np.float64, copy=True)
    R = twin[:3, :3]
    A = R.T @ np.diag([1.0, 1.0, float(scale)]) @ R  # real camera coordinates -> twin camera coordinates
    twin[2, 3] *= scale
    return twin, K @ A @ np.linalg.inv(K)
