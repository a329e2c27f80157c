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

__all__ = ["DataFileError", "LIDAR_DIMS", "load_image", "load_lidar_points", "undistort_image"]

_LOG = get_logger(__name__)

LIDAR_DIMS = 5  # floats per point in a .pcd.bin / Lyft .bin file: x, y, z, intensity, ring


class DataFileError(OSError):
    """A data file that is missing, unreadable, corrupt or of the wrong size; the message names it."""


def _require_file(path: str, what: str) -> None:
    if not os.path.isfile(path):
        raise DataFileError(f"{what} file not found: {path}")


@functools.lru_cache(maxsize=64)
def _undistort_maps(K_bytes: bytes, dist_bytes: bytes, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV remap tables of one camera (undistorted pixel -> stored pixel), computed once per process."""
    K = np.frombuffer(K_bytes, dtype=np.float64).reshape(3, 3)
    dist = np.frombuffer(dist_bytes, dtype=np.float64)
    return cv2.initUndistortRectifyMap(K, dist, None, K, (width, height), cv2.CV_16SC2)


def undistort_image(img: np.ndarray, K: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Undistort an image [H, W, 3] with OpenCV (k1, k2, p1, p2, k3), keeping the same K.

    The remap tables are computed once per (K, distortion, image size), i.e. once per camera,
    and reused for every later image of that camera (bilinear, black outside the stored image).
    """
    dist = np.asarray(distortion, dtype=np.float64).reshape(-1)
    if dist.shape[0] != 5:
        raise ValueError(f"distortion must have 5 coefficients (k1, k2, p1, p2, k3), got {dist.shape[0]}")
    if not np.any(dist):
        return img
    K64 = np.ascontiguousarray(K, dtype=np.float64)
    map1, map2 = _undistort_maps(K64.tobytes(), np.ascontiguousarray(dist).tobytes(), img.shape[1], img.shape[0])
    return cv2.remap(img, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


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
    _require_file(path, "image")
    buf = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise DataFileError(f"corrupt or unreadable image: {path}")
    if expected_hw is not None and tuple(img.shape[:2]) != tuple(expected_hw):
        raise DataFileError(
            f"image {path} is {img.shape[1]}x{img.shape[0]} (WxH) but its calibration says "
            f"{expected_hw[1]}x{expected_hw[0]}"
        )
    img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if distortion is not None:
        if K is None:
            raise ValueError(f"undistorting {path} needs its intrinsics K")
        img = undistort_image(img, K, distortion)
    return img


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
