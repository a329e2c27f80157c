"""A rig's calibration as an exported graph sees it, and its exact comparison (numpy only, no torch).

An exported graph's lift-splat geometry is constant (:mod:`udga.deploy.export`), so a file is right only for
the calibration it was built for: per camera, the intrinsics at the network input ``K`` [3, 3] (pixels,
``img_aug @ K`` of the evaluation transform) and ``cam2ego`` [4, 4] (OpenCV camera -> key-frame ego frame,
metres). :func:`calibration_mismatch` compares two such calibrations camera by camera **by name** (the order
of the lists does not matter) and exactly: every entry within ``EXACT`` relative to its size (``max(1, |ref|)``),
i.e. float32 rounding and nothing more. The adapter bank's tolerance (2 px, 5 cm, 1 deg) is for choosing an
adapter, never for running a fixed geometry: 0.9 deg of yaw is about 0.8 m of lateral error at 50 m.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np

__all__ = ["EXACT", "Calibration", "calibration_from_dict", "calibration_mismatch", "camera_order", "rotation_degrees"]

EXACT = 1e-6  # relative: |a - b| <= EXACT * max(1, |b|) for every entry of K and cam2ego

Calibration = tuple[tuple[str, ...], np.ndarray, np.ndarray]  # names, K [N, 3, 3], cam2ego [N, 4, 4]


def calibration_from_dict(data: Mapping[str, Any]) -> tuple[Calibration, tuple[int, int]]:
    """The cameras and input size (H, W) of a rig fingerprint dict (``udga.adapters.bank.RigFingerprint.to_dict``,
    as stored in ``adapter.pt`` and in an export's metadata); a malformed dict is a ``ValueError``."""
    try:
        cams = list(data["cameras"])
        K = np.asarray([c["K"] for c in cams], dtype=np.float64).reshape(len(cams), 3, 3)
        T = np.asarray([c["cam2ego"] for c in cams], dtype=np.float64).reshape(len(cams), 4, 4)
        size = tuple(int(v) for v in data["input_size"])
        return (tuple(str(c["name"]) for c in cams), K, T), (size[0], size[1])
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise ValueError(f"malformed rig fingerprint: {type(err).__name__} {err}") from None


def rotation_degrees(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle of ``R_a^T R_b`` in degrees (two 3x3 rotations)."""
    rel = np.asarray(R_a, np.float64).T @ np.asarray(R_b, np.float64)
    return math.degrees(math.acos(float(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))))


def _worst(got: np.ndarray, want: np.ndarray, atol: float) -> tuple[float, int]:
    """(largest |got - want| in units of the allowed difference, flat index of it)."""
    ratio = np.abs(got - want) / (atol * np.maximum(1.0, np.abs(want)))
    i = int(np.argmax(ratio))
    return float(ratio.flat[i]), i


def _camera_mismatch(name: str, K: np.ndarray, T: np.ndarray, K_ref: np.ndarray, T_ref: np.ndarray,
                     atol: float) -> Optional[str]:
    """What differs between one camera's calibration and the reference's beyond ``atol``, or None."""
    parts = []
    if _worst(K, K_ref, atol)[0] > 1.0:
        idx = ([0, 1, 0, 1, 0], [0, 1, 2, 2, 1])
        labels = ("fx", "fy", "cx", "cy", "skew")
        d = np.abs(K[idx] - K_ref[idx])
        parts.append(f"intrinsics {labels[int(np.argmax(d))]} by {float(d.max()):.3g} px (at the network input)")
    if _worst(T[:3, 3], T_ref[:3, 3], atol)[0] > 1.0:
        parts.append(f"translation by {float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3])):.3g} m")
    if _worst(T[:3, :3], T_ref[:3, :3], atol)[0] > 1.0:
        parts.append(f"rotation by {rotation_degrees(T[:3, :3], T_ref[:3, :3]):.3g} deg")
    if _worst(T[3], T_ref[3], atol)[0] > 1.0:
        parts.append(f"cam2ego's last row is {np.round(T[3], 6).tolist()}")
    return f"camera {name}: {', '.join(parts)}" if parts else None


def calibration_mismatch(query: Calibration, ref: Calibration, atol: float = EXACT) -> Optional[str]:
    """None when ``query`` is ``ref``'s calibration (cameras matched by name, every entry within ``atol``
    relative, module docstring), else one line naming the cameras that differ and by how much.

    Args:
        query, ref: (names, K [N, 3, 3] at the network input, cam2ego [N, 4, 4]); the names are unique.
    """
    names, K, T = query
    ref_names, K_ref, T_ref = ref
    if sorted(names) != sorted(ref_names):
        missing = [n for n in ref_names if n not in names]
        extra = [n for n in names if n not in ref_names]
        return (f"other cameras: {', '.join(names)} (the rig has {', '.join(ref_names)}; "
                f"missing {', '.join(missing) or 'none'}, not in it {', '.join(extra) or 'none'})")
    at = {n: i for i, n in enumerate(names)}
    problems = [p for j, n in enumerate(ref_names)
                if (p := _camera_mismatch(n, np.asarray(K[at[n]], np.float64), np.asarray(T[at[n]], np.float64),
                                          np.asarray(K_ref[j], np.float64), np.asarray(T_ref[j], np.float64), atol))]
    return "; ".join(problems) + f" (exact to {atol:g} relative)" if problems else None


def camera_order(names: Sequence[str], ref_names: Sequence[str]) -> list[int]:
    """Indices into ``names`` that give ``ref_names``' order (the same set of cameras, :func:`calibration_mismatch`)."""
    at = {n: i for i, n in enumerate(names)}
    return [at[n] for n in ref_names]
