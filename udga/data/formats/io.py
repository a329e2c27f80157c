"""File loading shared by the readers and the dataset: images and nuScenes-style LiDAR files.

Every failure raises an error that names the file (``DataFileError`` subclasses
``OSError`` so callers may catch missing and corrupt files together).
"""

from __future__ import annotations

import functools
import os
from typing import Optional

import cv2
import numpy as np

from udga.utils import get_logger

__all__ = ["DataFileError", "LIDAR_DIMS", "REDUCTIONS", "LENS_MODELS", "load_image", "decode_image", "load_lidar_points",
           "undistort_image"]

_LOG = get_logger(__name__)

LIDAR_DIMS = 5  # floats per point in a .pcd.bin / Lyft .bin file: x, y, z, intensity, ring
# decoding at 1/r of the stored size (JPEG DCT scaling): r -> OpenCV's flag
REDUCTIONS = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}


# a camera record's distortion coefficients name their lens model by their count (OpenCV's orders):
# 5 radtan5 (k1, k2, p1, p2, k3), 8 rational8 (k1, k2, p1, p2, k3, k4, k5, k6), 4 fisheye4 (k1..k4, cv2.fisheye)
LENS_MODELS = {5: "radtan5", 8: "rational8", 4: "fisheye4"}


class DataFileError(OSError):
    """A data file that is missing, unreadable, corrupt or of the wrong size; the message names it."""


def _require_file(path: str, what: str) -> None:
    if not os.path.isfile(path):
        raise DataFileError(f"{what} file not found: {path}")


@functools.lru_cache(maxsize=64)
def _undistort_maps(K_bytes: bytes, dist_bytes: bytes, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV remap tables of one camera (undistorted pixel -> stored pixel), computed once per process; the lens
    model is the coefficient count (:data:`LENS_MODELS`)."""
    K = np.frombuffer(K_bytes, dtype=np.float64).reshape(3, 3)
    dist = np.frombuffer(dist_bytes, dtype=np.float64)
    if LENS_MODELS[dist.shape[0]] == "fisheye4":
        return cv2.fisheye.initUndistortRectifyMap(K, dist, np.eye(3), K, (width, height), cv2.CV_16SC2)
    return cv2.initUndistortRectifyMap(K, dist, None, K, (width, height), cv2.CV_16SC2)


def undistort_image(img: np.ndarray, K: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Undistort an image [H, W, 3] with OpenCV, keeping the same K; ``distortion``: 5 (radtan5), 8 (rational8) or
    4 (fisheye4, ``cv2.fisheye``) coefficients (:data:`LENS_MODELS`).

    The remap tables are computed once per (K, distortion, image size), i.e. once per camera,
    and reused for every later image of that camera (bilinear, black outside the stored image).
    """
    dist = np.asarray(distortion, dtype=np.float64).reshape(-1)
    if dist.shape[0] not in LENS_MODELS:
        raise ValueError(f"distortion must have 5 (radtan5: k1, k2, p1, p2, k3), 8 (rational8: ..., k4, k5, k6) or 4 "
                         f"(fisheye4: k1..k4) coefficients, got {dist.shape[0]}")
    if not np.any(dist):
        return img
    K64 = np.ascontiguousarray(K, dtype=np.float64)
    map1, map2 = _undistort_maps(K64.tobytes(), np.ascontiguousarray(dist).tobytes(), img.shape[1], img.shape[0])
    return cv2.remap(img, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def decode_image(
    path: str,
    expected_hw: Optional[tuple[int, int]] = None,
    K: Optional[np.ndarray] = None,
    distortion: Optional[np.ndarray] = None,
    reduce: int = 1,
) -> np.ndarray:
    """Decode an image file to **BGR** uint8 ``[H / reduce, W / reduce, 3]`` (OpenCV's channel order); undistort it
    when ``distortion`` is given (full size only).

    ``reduce`` (1, 2, 4 or 8): decode at that fraction of the stored size (JPEG DCT scaling: about the same as the
    full decode resized by 1/reduce, pixel centres at the same places); ``expected_hw`` is the stored size, which
    ``reduce`` must divide.

    Raises:
        DataFileError: the file is missing, cannot be decoded (corrupt JPEG) or has a size
            different from ``expected_hw`` (height, width) of its calibration.
    """
    if reduce not in REDUCTIONS:
        raise ValueError(f"decoding {path}: reduce must be one of {sorted(REDUCTIONS)}, got {reduce}")
    if reduce > 1 and distortion is not None:
        raise ValueError(f"decoding {path}: a reduced decode cannot be undistorted (its intrinsics are the stored image's)")
    _require_file(path, "image")
    buf = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(buf, REDUCTIONS[reduce]) if buf.size else None
    if img is None:
        raise DataFileError(f"corrupt or unreadable image: {path}")
    if expected_hw is not None:
        want = (expected_hw[0] // reduce, expected_hw[1] // reduce)
        if expected_hw[0] % reduce or expected_hw[1] % reduce or tuple(img.shape[:2]) != want:
            stored = f"{img.shape[1] * reduce}x{img.shape[0] * reduce}" if reduce > 1 else f"{img.shape[1]}x{img.shape[0]}"
            raise DataFileError(f"image {path} is {stored} (WxH) but its calibration says {expected_hw[1]}x{expected_hw[0]}"
                                + (f" (decoded at 1/{reduce})" if reduce > 1 else ""))
    if distortion is not None:
        if K is None:
            raise ValueError(f"undistorting {path} needs its intrinsics K")
        img = undistort_image(img, K, distortion)
    return img


def load_image(
    path: str,
    expected_hw: Optional[tuple[int, int]] = None,
    K: Optional[np.ndarray] = None,
    distortion: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Decode an image file to RGB uint8 ``[H, W, 3]``; undistort it when ``distortion`` is given.

    Raises:
        DataFileError: the file is missing, cannot be decoded (corrupt JPEG) or has a size
            different from ``expected_hw`` (height, width) of its calibration.
    """
    return cv2.cvtColor(decode_image(path, expected_hw, K, distortion), cv2.COLOR_BGR2RGB)


def load_lidar_points(path: str, repair: bool = False, dims: int = LIDAR_DIMS) -> np.ndarray:
    """Read a float32 point file (``dims`` floats per point) -> ``[P, dims]`` float32, LiDAR frame.

    Args:
        path: a nuScenes ``.pcd.bin`` or Lyft ``.bin`` file.
        repair: when the float count is not a multiple of ``dims`` (some Lyft files), pad the
            last point with zeros instead of failing (logged).
    Raises:
        DataFileError: missing file, or a float count that is not a multiple of ``dims``
            (unless ``repair``).
    """
    _require_file(path, "LiDAR")
    size = os.path.getsize(path)
    if size % 4:
        raise DataFileError(f"LiDAR file {path} has {size} bytes, not a whole number of float32 values")
    raw = np.fromfile(path, dtype=np.float32)
    rem = raw.size % dims
    if rem:
        if not repair:
            raise DataFileError(
                f"LiDAR file {path} holds {raw.size} floats, not a multiple of {dims} (x, y, z, intensity, ring); "
                "set data.<domain>.repair_lidar=true to pad the missing values"
            )
        _LOG.warning("LiDAR file %s: padding %d missing values with zeros", path, dims - rem)
        raw = np.concatenate([raw, np.zeros(dims - rem, dtype=np.float32)])
    return raw.reshape(-1, dims)
