"""Image and BEV augmentation as explicit matrices (docs/ARCHITECTURE.md, batch table).

- ``img_aug`` (3x3): stored-image pixel ``(u, v, 1)`` -> network-input pixel, composed of
  resize (OpenCV's half-pixel convention), crop, horizontal flip and rotation about the
  input centre. The image is warped with exactly this matrix, so a point projected with
  ``img_aug @ K`` lands where the augmented image shows it.
- ``bev_aug`` (4x4): key-frame ego frame -> augmented ego frame: ``F @ S @ Rz`` (rotation
  about z, isotropic scale, x/y mirror). GT boxes are transformed with it (centre, size,
  yaw); models apply it to their geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from udga.data.config import AugmentConfig
from udga.geometry import wrap_angle

__all__ = [
    "ImageAugParams", "sample_image_aug", "virtual_camera_aug", "image_aug_matrix", "warp_image", "valid_region", "decode_reduction",
    "sample_bev_aug", "bev_aug_matrix", "transform_boxes", "mirror_parity",
]


@dataclass
class ImageAugParams:
    """One camera's image augmentation."""

    scale: float  # resize factor from the stored image
    crop: tuple[int, int]  # (x0, y0) of the crop window in the resized image (may be negative: padding)
    flip: bool  # horizontal flip of the cropped image
    rotation: float  # degrees, about the input centre


def sample_image_aug(
    rng: np.random.Generator, img_hw: tuple[int, int], out_hw: tuple[int, int], cfg: Optional[AugmentConfig]
) -> ImageAugParams:
    """Random parameters (``cfg``) or the deterministic evaluation ones (``cfg=None``).

    The base scale makes the stored image cover the input (``max(outH/H, outW/W)``); the crop
    keeps the bottom of the image (minus ``bottom_crop``) and is centred (eval) or random (train)
    horizontally.
    """
    H, W = img_hw
    oh, ow = out_hw
    base = max(oh / H, ow / W)
    if cfg is None:
        factor, bot, flip, rot = 1.0, 0.0, False, 0.0
    else:
        factor = float(rng.uniform(*cfg.resize_range))
        bot = float(rng.uniform(*cfg.bottom_crop))
        flip = bool(cfg.flip and rng.random() < 0.5)
        rot = float(rng.uniform(*cfg.rotation))
    scale = base * factor
    new_h, new_w = round(H * scale), round(W * scale)
    y0 = int((1.0 - bot) * new_h) - oh
    spare = max(0, new_w - ow)
    x0 = spare // 2 if cfg is None else int(rng.integers(0, spare + 1))
    if new_w < ow:
        x0 = -((ow - new_w) // 2)
    return ImageAugParams(scale=scale, crop=(x0, y0), flip=flip, rotation=rot)


def virtual_camera_aug(img_hw: tuple[int, int], out_hw: tuple[int, int], K: np.ndarray, focal: float) -> ImageAugParams:
    """The evaluation transform of a stored image with intrinsics ``K`` [3, 3] resampled so that its network-input
    focal length is ``focal`` pixels (fx; the same factor on fy), its principal point where the plain evaluation
    transform puts it. The crop may reach outside the resized image (zero padding, see :func:`valid_region`); the
    rounding of the resized size leaves the focal length within half a pixel of the image width's share."""
    if focal <= 0:
        raise ValueError(f"virtual camera focal length must be > 0 pixels, got {focal}")
    plain = sample_image_aug(np.random.default_rng(0), img_hw, out_hw, None)
    c_in = image_aug_matrix(img_hw, out_hw, plain) @ np.array([K[0, 2], K[1, 2], 1.0])  # input principal point
    scale = float(focal) / float(K[0, 0])
    nh, nw = _resized_hw(img_hw, scale)
    sx, sy = nw / img_hw[1], nh / img_hw[0]
    cx, cy = sx * K[0, 2] + 0.5 * sx - 0.5, sy * K[1, 2] + 0.5 * sy - 0.5  # the principal point in the resized image
    return ImageAugParams(scale=scale, crop=(int(round(cx - c_in[0])), int(round(cy - c_in[1]))), flip=False, rotation=0.0)


def _resized_hw(img_hw: tuple[int, int], scale: float) -> tuple[int, int]:
    return round(img_hw[0] * scale), round(img_hw[1] * scale)


def image_aug_matrix(img_hw: tuple[int, int], out_hw: tuple[int, int], p: ImageAugParams) -> np.ndarray:
    """The 3x3 pixel map of ``p`` (float64): stored image -> network input."""
    H, W = img_hw
    nh, nw = _resized_hw(img_hw, p.scale)
    sx, sy = nw / W, nh / H
    resize = np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1.0]])  # as cv2.resize
    return _post_resize_matrix(out_hw, p) @ resize


def _post_resize_matrix(out_hw: tuple[int, int], p: ImageAugParams) -> np.ndarray:
    oh, ow = out_hw
    crop = np.array([[1.0, 0, -p.crop[0]], [0, 1.0, -p.crop[1]], [0, 0, 1]])
    flip = np.array([[-1.0, 0, ow - 1.0], [0, 1, 0], [0, 0, 1]]) if p.flip else np.eye(3)
    a = math.radians(p.rotation)
    c = np.array([(ow - 1) / 2.0, (oh - 1) / 2.0])
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    rot = np.eye(3)
    rot[:2, :2] = R
    rot[:2, 2] = c - R @ c
    return rot @ flip @ crop


def decode_reduction(img_hw: tuple[int, int], p: ImageAugParams, reductions: tuple[int, ...] = (8, 4, 2)) -> int:
    """The largest JPEG decode reduction ``r`` (of ``reductions``, else 1) that ``p`` allows for a stored image of
    ``img_hw``: ``r`` divides both sides and the resized image is no larger than the stored one decoded at ``1/r``
    (the resize still shrinks, or keeps the size). The geometry is the same either way (:func:`warp_image`)."""
    H, W = img_hw
    nh, nw = _resized_hw(img_hw, p.scale)
    return next((r for r in reductions if H % r == 0 and W % r == 0 and nh <= H // r and nw <= W // r), 1)


def warp_image(img: np.ndarray, img_hw_out: tuple[int, int], p: ImageAugParams,
               stored_hw: Optional[tuple[int, int]] = None, fast: bool = False) -> np.ndarray:
    """Apply ``p`` to an image [H, W, 3] -> [outH, outW, 3] (same dtype), exactly per ``image_aug_matrix``.

    The resize uses ``cv2.resize`` (area filter when shrinking, no aliasing); crop, flip and
    rotation one ``cv2.warpAffine``; pixels from outside the image are 0. ``stored_hw``: the stored size when
    ``img`` was decoded smaller (:func:`decode_reduction`); the resize goes to the size ``p`` gives the stored
    image, so ``image_aug_matrix(stored_hw, ...)`` stays the map (both follow OpenCV's half-pixel convention).
    ``fast`` (``data.reduced_decode``): a shrink by a factor of at least 1/2 is bilinear (several times faster than
    the area filter, which it matches within about a level where the factor is that mild); smaller factors keep it.
    """
    nh, nw = _resized_hw(stored_hw or img.shape[:2], p.scale)
    shrink = p.scale < 1 if stored_hw is None else nw < img.shape[1]
    interp = cv2.INTER_AREA if shrink and not (fast and 2 * nw >= img.shape[1]) else cv2.INTER_LINEAR
    resized = cv2.resize(img, (nw, nh), interpolation=interp)
    oh, ow = img_hw_out
    M = _post_resize_matrix(img_hw_out, p)
    return cv2.warpAffine(resized, M[:2], (ow, oh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def valid_region(img_hw: tuple[int, int], out_hw: tuple[int, int], p: ImageAugParams) -> np.ndarray:
    """bool [outH, outW]: network-input pixels that show the stored image wholly, not the zero padding
    that crop and rotation bring in (the same warp as :func:`warp_image`, applied to a ones image)."""
    nh, nw = _resized_hw(img_hw, p.scale)
    oh, ow = out_hw
    M = _post_resize_matrix(out_hw, p)
    ones = np.ones((nh, nw), np.float32)
    return cv2.warpAffine(ones, M[:2], (ow, oh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 1 - 1e-3


def bev_aug_matrix(rotation_deg: float = 0.0, scale: float = 1.0, flip_x: bool = False, flip_y: bool = False) -> np.ndarray:
    """4x4 (float64) ego -> augmented ego: ``diag(fx, fy, 1) @ scale @ Rz(rotation)``."""
    a = math.radians(rotation_deg)
    M = np.eye(4)
    M[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    M[:3, :3] *= scale
    F = np.diag([-1.0 if flip_x else 1.0, -1.0 if flip_y else 1.0, 1.0, 1.0])
    return F @ M


def sample_bev_aug(rng: np.random.Generator, cfg: Optional[AugmentConfig]) -> np.ndarray:
    """A random BEV augmentation (identity when ``cfg`` is None)."""
    if cfg is None:
        return np.eye(4)
    return bev_aug_matrix(
        float(rng.uniform(*cfg.bev_rotation)), float(rng.uniform(*cfg.bev_scale)),
        bool(rng.random() < cfg.bev_flip_x), bool(rng.random() < cfg.bev_flip_y),
    )


def mirror_parity(bev_aug: np.ndarray) -> bool:
    """Whether ``bev_aug`` [4, 4] mirrors the ego frame (negative determinant of its planar part).

    Flipping every image exactly then keeps the scene's handedness: a mirrored world seen through
    mirrored images is a real (rotated) view, so a car's appearance agrees with its heading label.
    """
    return bool(np.linalg.det(np.asarray(bev_aug, dtype=np.float64)[:2, :2]) < 0)


def transform_boxes(boxes: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Boxes (x, y, z, l, w, h, yaw) [M, 7] through a BEV augmentation ``M`` [4, 4] -> [M, 7].

    The centre is mapped by ``M``, sizes scale by ``|det M|^(1/3)``, and yaw follows the mapped
    heading vector (a mirror reverses the yaw direction).
    """
    out = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    A = M[:3, :3]
    out[:, :3] = boxes[:, :3] @ A.T + M[:3, 3]  # [M, 3]
    out[:, 3:6] *= abs(np.linalg.det(A)) ** (1.0 / 3.0)
    head = np.stack([np.cos(boxes[:, 6]), np.sin(boxes[:, 6])], -1) @ A[:2, :2].T  # [M, 2]
    out[:, 6] = wrap_angle(np.arctan2(head[:, 1], head[:, 0]))
    return out
