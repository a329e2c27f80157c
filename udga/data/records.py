"""The dataset-agnostic frame record every reader produces.

All geometry is in the **key frame's ego frame** (x forward, y left, z up, origin on the
road below the rear axle). Readers compose each sample_data's own ego pose so that every
sensor is expressed in that one frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class CameraRecord:
    """One camera of one frame."""

    name: str  # channel name, e.g. CAM_FRONT
    image_path: str  # absolute path of the image file
    K: np.ndarray  # [3, 3] intrinsics of the stored (undistorted) image, pixels
    cam2ego: np.ndarray  # [4, 4] OpenCV camera frame -> key-frame ego frame
    width: int  # image width, pixels
    height: int  # image height, pixels
    distortion: Optional[np.ndarray] = None  # OpenCV coefficients of the stored image, their count the lens model
    # (udga.data.formats.io.LENS_MODELS): [5] (k1, k2, p1, p2, k3), [8] rational, [4] fisheye; None = already undistorted
    # [3, 3] homography from the undistorted image to the one the record describes (K, cam2ego), applied after
    # decoding (udga.data.rig_height); None = the stored image itself
    prewarp: Optional[np.ndarray] = None


@dataclass
class FrameRecord:
    """One annotated key frame."""

    frame_id: str  # sample token
    scene_id: str  # scene token (or name for Waymo segments)
    timestamp: int  # microseconds
    ego2global: np.ndarray  # [4, 4] key-frame ego frame -> global frame
    cameras: list[CameraRecord]  # in the dataset's camera order
    lidar_path: Optional[str]  # LiDAR point file (None where the dataset has none we can read)
    lidar2ego: np.ndarray  # [4, 4] LiDAR frame -> key-frame ego frame
    boxes: np.ndarray  # [M, 7] (x, y, z, l, w, h, yaw), key-frame ego frame, geometric centre
    categories: list[str]  # [M] raw dataset category names (mapped to unified classes by data.class_map)
    num_lidar_pts: np.ndarray  # [M] int, LiDAR points inside each box, -1 where unknown
    velocities: np.ndarray  # [M, 2] ego-frame xy velocity m/s, NaN where unknown
    attributes: list[str] = field(default_factory=list)  # [M] attribute names ('' where none)
    instance_ids: list[str] = field(default_factory=list)  # [M] instance tokens
    annotation_ids: list[str] = field(default_factory=list)  # [M] annotation tokens
    prev_id: Optional[str] = None  # previous key frame of the scene
    next_id: Optional[str] = None  # next key frame of the scene
    # this record's ego frame is the real one scaled vertically by it (z -> height_scale * z; udga.data.rig_height)
    height_scale: float = 1.0
    lidar_repair: bool = False  # pad a LiDAR file whose float count is not a multiple of 5 (Lyft) instead of failing

    @property
    def num_boxes(self) -> int:
        return int(self.boxes.shape[0])
