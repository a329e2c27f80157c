"""Camera rigs of the synthetic world, read from ``rig_files/<name>.yaml`` beside this module.

The rig files are package data (an installed ``udga`` carries them); ``configs/rigs`` in the
repository is a link to that folder.

A rig file holds ``name`` and either ``cameras`` (a list of cameras) or ``base`` (another
rig's name) plus ``shift`` (added to every camera's mount). A camera is ``name, fx, fy, cx,
cy, width, height`` (intrinsics in pixels of the native ``width x height``) and its mount
``x, y, z`` (metres, ego frame: x forward, y left, z up, origin on the road below the rear
axle) and ``roll, pitch, yaw`` in **degrees** (yaw 0 looks along ego +x, positive yaw turns
left, positive pitch looks down; see ``udga.geometry.camera_to_ego_from_mount``).

Shift keys: ``x, y, z`` (m), ``roll, pitch, yaw`` (deg), ``y_outward`` (m) and
``yaw_outward`` (deg), which move a camera away from the centre line: towards +y/+yaw for a
camera with ``y > 0.05``, towards -y/-yaw for ``y < -0.05`` and not at all for centre cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Union

import numpy as np
import yaml

from udga.geometry import camera_to_ego_from_mount, make_transform, rpy_to_rotmat

__all__ = ["Camera", "Rig", "RIGS_DIR", "available_rigs", "load_rig", "LIDAR_MOUNT", "lidar_to_ego"]

RIGS_DIR = Path(__file__).resolve().parent / "rig_files"  # package data (pyproject.toml: **/*.yaml)
_CAMERA_KEYS = ("name", "fx", "fy", "cx", "cy", "width", "height", "x", "y", "z", "roll", "pitch", "yaw")
_SHIFT_KEYS = ("x", "y", "z", "roll", "pitch", "yaw", "y_outward", "yaw_outward")
_CENTRE_Y = 0.05  # |y| below this (m) counts as a centre camera for the outward shifts

# The roof LiDAR is part of the world, not of the camera rig: every rig sees the same cloud,
# so num_lidar_pts and the annotations are identical across rigs. nuScenes-like LIDAR_TOP:
# (x, y, z) m in the ego frame and yaw -90 deg (LiDAR x points to the ego's right).
LIDAR_MOUNT = {"x": 0.94, "y": 0.0, "z": 1.84, "roll": 0.0, "pitch": 0.0, "yaw": -90.0}


@dataclass(frozen=True)
class Camera:
    """One pinhole camera: intrinsics in pixels of ``width x height``, mount in the ego frame (angles in degrees)."""

    name: str
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float

    @property
    def K(self) -> np.ndarray:
        """[3, 3] intrinsics, pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def cam2ego(self) -> np.ndarray:
        """[4, 4] OpenCV camera frame -> ego frame."""
        return camera_to_ego_from_mount(
            self.x, self.y, self.z, math.radians(self.roll), math.radians(self.pitch), math.radians(self.yaw)
        )

    def scaled(self, width: int, height: int) -> "Camera":
        """The same camera (same FOV) imaging ``width x height`` pixels: intrinsics scaled per axis.

        Pixel centres are integer coordinates, so ``c' = (c + 0.5) * s - 0.5``.
        """
        sx, sy = width / self.width, height / self.height
        return replace(
            self, fx=self.fx * sx, fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5,
            width=int(width), height=int(height),
        )


@dataclass(frozen=True)
class Rig:
    """A named set of cameras."""

    name: str
    cameras: tuple[Camera, ...]

    def scaled(self, width: int, height: int) -> "Rig":
        """Every camera re-sampled to ``width x height`` (see ``Camera.scaled``)."""
        return Rig(self.name, tuple(c.scaled(width, height) for c in self.cameras))

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]


def lidar_to_ego() -> np.ndarray:
    """[4, 4] LiDAR frame -> ego frame of the world's roof LiDAR (x forward of the sensor = ego right)."""
    m = LIDAR_MOUNT
    R = rpy_to_rotmat(*(np.float64(math.radians(m[k])) for k in ("roll", "pitch", "yaw")))
    return make_transform(R, np.array([m["x"], m["y"], m["z"]], dtype=np.float64))


def available_rigs() -> list[str]:
    """Names of the rig files in :data:`RIGS_DIR`."""
    return sorted(p.stem for p in RIGS_DIR.glob("*.yaml"))


def _resolve_path(name_or_path: Union[str, Path]) -> Path:
    text = str(name_or_path)
    path = Path(text)
    if text.endswith((".yaml", ".yml")) or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"rig file {path} does not exist")
        return path
    candidate = RIGS_DIR / f"{text}.yaml"
    if not candidate.is_file():
        raise ValueError(f"unknown rig '{text}'; available rigs: {', '.join(available_rigs())} (in {RIGS_DIR})")
    return candidate


def _parse_camera(item: object, where: str) -> Camera:
    if not isinstance(item, dict):
        raise ValueError(f"{where}: a camera must be a mapping with keys {', '.join(_CAMERA_KEYS)}")
    missing = [k for k in _CAMERA_KEYS if k not in item]
    unknown = [k for k in item if k not in _CAMERA_KEYS]
    if missing or unknown:
        raise ValueError(f"{where}: camera {item.get('name', '?')}: missing keys {missing}, unknown keys {unknown}")
    values = {k: (str(item[k]) if k == "name" else int(item[k]) if k in ("width", "height") else float(item[k])) for k in _CAMERA_KEYS}
    cam = Camera(**values)
    if cam.fx <= 0 or cam.fy <= 0 or cam.width <= 0 or cam.height <= 0:
        raise ValueError(f"{where}: camera {cam.name}: focal lengths and image size must be positive")
    return cam


def _apply_shift(cam: Camera, shift: dict, where: str) -> Camera:
    unknown = [k for k in shift if k not in _SHIFT_KEYS]
    if unknown:
        raise ValueError(f"{where}: unknown shift keys {unknown}; valid: {', '.join(_SHIFT_KEYS)}")
    side = 1.0 if cam.y > _CENTRE_Y else -1.0 if cam.y < -_CENTRE_Y else 0.0
    get = lambda k: float(shift.get(k, 0.0))  # noqa: E731
    return replace(
        cam,
        x=cam.x + get("x"), y=cam.y + get("y") + side * get("y_outward"), z=cam.z + get("z"),
        roll=cam.roll + get("roll"), pitch=cam.pitch + get("pitch"), yaw=cam.yaw + get("yaw") + side * get("yaw_outward"),
    )


def load_rig(name_or_path: Union[str, Path], _depth: int = 0) -> Rig:
    """A rig by name (``RIGS_DIR/<name>.yaml``) or by YAML path.

    Raises:
        ValueError: unknown rig name (the message lists the available rigs) or a malformed file.
    """
    path = _resolve_path(name_or_path)
    tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(tree, dict) or "name" not in tree:
        raise ValueError(f"rig file {path}: expected a mapping with 'name' and 'cameras' (or 'base' and 'shift')")
    unknown = [k for k in tree if k not in ("name", "cameras", "base", "shift", "keep")]
    if unknown:
        raise ValueError(f"rig file {path}: unknown keys {unknown}; valid: name, cameras, base, shift, keep")
    if "base" in tree:
        if _depth > 4:
            raise ValueError(f"rig file {path}: 'base' chain too deep (a cycle?)")
        base = load_rig(tree["base"], _depth + 1)
        shift = tree.get("shift") or {}
        cams = tuple(_apply_shift(c, shift, str(path)) for c in base.cameras)
        if "keep" in tree:  # a subset of the base rig's cameras
            keep = list(tree["keep"] or [])
            missing = [k for k in keep if k not in {c.name for c in cams}]
            if missing or not keep:
                raise ValueError(f"rig file {path}: keep names cameras the base rig lacks {missing} (or none)")
            cams = tuple(c for c in cams if c.name in keep)
    elif "keep" in tree:
        raise ValueError(f"rig file {path}: keep needs a base rig")
    else:
        items = tree.get("cameras")
        if not isinstance(items, list) or not items:
            raise ValueError(f"rig file {path}: 'cameras' must be a non-empty list")
        cams = tuple(_parse_camera(item, f"rig file {path}") for item in items)
    names = [c.name for c in cams]
    if len(set(names)) != len(names):
        raise ValueError(f"rig file {path}: duplicate camera names {names}")
    return Rig(str(tree["name"]), cams)
