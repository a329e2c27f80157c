"""Per-camera exposure times and ego poses of a rig-and-log frame (``frames.jsonl`` field ``cameras``).

A rolling rig rarely exposes its cameras at the key frame's instant: each camera's image is taken at its own
``timestamp`` (microseconds), where the car was at its own ego pose. As the nuScenes reader does with each
camera's sample_data, the camera's mount is composed into the key frame's ego frame:

    cam2ego_key = inv(ego2global_key) @ ego2global_camera @ cam2ego_rig          (rig.yaml's ego frame)

``cameras`` maps a camera name of ``rig.yaml`` to ``{"timestamp": int, "ego_pose": pose}`` (both optional;
``ego_pose`` in any form of the frame's ``ego_pose``). A camera with an ``ego_pose`` uses it; one with only a
``timestamp`` gets the ego pose of its log interpolated at that time (translation linear, rotation spherical
linear) between the two posed frames around it (a time outside the log is an error: no extrapolation); a
camera without an entry is at the key frame. ``cameras`` needs the frame's own ``ego_pose``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence

import numpy as np

from udga.geometry import invert_transform, make_transform, quat_to_rotmat, rotmat_to_quat

__all__ = ["CameraTime", "parse_cameras", "interpolate_pose", "camera_pose", "CAMERA_TIME_KEYS"]

CAMERA_TIME_KEYS = (set(), {"timestamp", "ego_pose"})  # (required, optional) of one ``cameras`` entry


@dataclass(frozen=True)
class CameraTime:
    """One camera's exposure: its time (µs) and / or its ego -> global pose [4, 4] (None: not given)."""

    timestamp: Optional[int]
    ego2global: Optional[np.ndarray]


def parse_cameras(value: Any, where: str, rig_cameras: Sequence[str], check_keys: Callable[..., dict],
                  pose: Callable[[Any, str, str], np.ndarray], integer: Callable[..., int],
                  fail: Callable[[str, str, str], Exception]) -> dict[str, CameraTime]:
    """The checked ``cameras`` field of one ``frames.jsonl`` row (the reader's checkers are passed in, so every
    message has its form: file:line, field, what is wrong)."""
    if not isinstance(value, dict):
        raise fail(where, "cameras", f"expected an object camera name -> {{timestamp, ego_pose}}, got {type(value).__name__}")
    out = {}
    for name, entry in value.items():
        if name not in rig_cameras:
            raise fail(where, f"cameras.{name}", f"camera not in rig.yaml (cameras: {list(rig_cameras)})")
        entry = check_keys(entry, CAMERA_TIME_KEYS, where, f"cameras.{name}")
        stamp = None if entry.get("timestamp") is None else integer(entry["timestamp"], where, f"cameras.{name}.timestamp", 0)
        T = None if entry.get("ego_pose") is None else pose(entry["ego_pose"], where, f"cameras.{name}.ego_pose")
        out[name] = CameraTime(stamp, T)
    return out


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    """Unit quaternions (w, x, y, z) ``q0`` -> ``q1`` at fraction ``a`` along the shorter arc."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly the same rotation: linear, then normalised
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1.0 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)


def interpolate_pose(times: Sequence[int], poses: Sequence[np.ndarray], t: int) -> Optional[np.ndarray]:
    """The ego -> global pose [4, 4] at time ``t`` between the (time-sorted) posed frames ``times`` / ``poses``
    [T, 4, 4], or None when ``t`` is outside ``[times[0], times[-1]]``."""
    times = np.asarray(times, dtype=np.int64)
    if not times.size or t < times[0] or t > times[-1]:
        return None
    j = int(np.searchsorted(times, t, side="right"))
    if j >= len(times):
        return np.asarray(poses[-1], dtype=np.float64)
    i = j - 1
    a = (t - times[i]) / float(times[j] - times[i])
    P0, P1 = np.asarray(poses[i], np.float64), np.asarray(poses[j], np.float64)
    q = _slerp(np.asarray(rotmat_to_quat(P0[:3, :3])), np.asarray(rotmat_to_quat(P1[:3, :3])), a)
    return make_transform(quat_to_rotmat(q), (1.0 - a) * P0[:3, 3] + a * P1[:3, 3])


def camera_pose(cam: CameraTime, times: Sequence[int], poses: Sequence[np.ndarray], where: str,
                name: str, fail: Callable[[str, str, str], Exception]) -> np.ndarray:
    """The ego -> global pose [4, 4] at which camera ``name`` exposed (module docstring); ``times`` / ``poses``:
    the posed frames of its log, by time."""
    if cam.ego2global is not None:
        return cam.ego2global
    pose = interpolate_pose(times, poses, int(cam.timestamp))
    if pose is None:
        raise fail(where, f"cameras.{name}.timestamp", f"{cam.timestamp} is outside its log's posed frames "
                   f"({times[0]} .. {times[-1]}): give the camera's ego_pose")
    return pose


def compose_cam2ego(cam2ego_rig: np.ndarray, ego2global_key: np.ndarray, ego2global_cam: np.ndarray) -> np.ndarray:
    """camera -> the key frame's ego frame [4, 4] of a camera exposed at another ego pose (all in rig.yaml's
    ego frame, before ``ego_z_offset``)."""
    return invert_transform(ego2global_key) @ ego2global_cam @ cam2ego_rig
