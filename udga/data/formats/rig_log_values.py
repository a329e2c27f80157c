"""The value checks of the rig-and-log reader (:mod:`udga.data.formats.rig_log`): every field of ``rig.yaml``,
``frames.jsonl`` and ``labels.jsonl`` is read through these, so a bad value is one :class:`RigLogError` naming the
file (and line) and the field. Rotations: a 3x3 matrix projected to the nearest rotation, or a unit quaternion
(w, x, y, z)."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from udga.geometry import make_transform, quat_to_rotmat

__all__ = ["RigLogError"]

_ORTHO_TOL = 2e-3  # max |R^T R - I| of a rotation matrix (3 typed decimals give up to ~1e-3); the nearest rotation is used
_QUAT_TOL = 1e-3  # max | |q| - 1 | of a quaternion (then normalised), as the nuScenes reader


class RigLogError(ValueError):
    """A bad value in a rig-and-log file; the one-line message names the file (and line) and the field."""


def _fail(where: str, field: str, message: str) -> RigLogError:
    return RigLogError(f"{where}: field '{field}': {message}")


def _check_keys(row: Any, keys: tuple[set[str], set[str]], where: str, field: str = "") -> dict:
    """``row`` as a dict with all required and no unknown keys (``field``: its name, for nested objects)."""
    prefix = f"{field}." if field else ""
    if not isinstance(row, dict):
        raise RigLogError(f"{where}: {field or 'the row'} must be an object (mapping), got {type(row).__name__}")
    required, optional = keys
    unknown = sorted(set(row) - required - optional)
    if unknown:
        raise _fail(where, prefix + str(unknown[0]), f"unknown field (allowed: {sorted(required | optional)})")
    missing = sorted(required - set(row))
    if missing:
        raise _fail(where, prefix + missing[0], "missing")
    return row


def _array(value: Any, shape: tuple[int, ...], where: str, field: str) -> np.ndarray:
    """Finite float64 array of ``shape`` (nulls are not allowed)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, field, f"expected numbers of shape {list(shape)}, got {value!r}") from None
    if arr.shape != shape:
        raise _fail(where, field, f"expected shape {list(shape)}, got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise _fail(where, field, f"values must be finite, got {arr.tolist()}")
    return arr


def _string(value: Any, where: str, field: str) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(where, field, f"expected a non-empty string, got {value!r}")
    return value


def _integer(value: Any, where: str, field: str, minimum: Optional[int] = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or (minimum is not None and value < minimum):
        bound = f" >= {minimum}" if minimum is not None else ""
        raise _fail(where, field, f"expected an integer{bound}, got {value!r}")
    return value


def _rotation_matrix(value: Any, where: str, field: str) -> np.ndarray:
    """A proper rotation [3, 3] (det +1), orthonormal to ``_ORTHO_TOL``: a matrix typed with 3 or 4 decimals is within
    it and is replaced by its nearest rotation (SVD), so the geometry downstream is exactly rigid."""
    R = _array(value, (3, 3), where, field)
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > _ORTHO_TOL:
        raise _fail(where, field, f"not orthonormal (max |R^T R - I| = {err:.3g} > {_ORTHO_TOL})")
    if np.linalg.det(R) < 0:
        raise _fail(where, field, "a reflection (det = -1), not a rotation")
    if err <= 1e-9:
        return R
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def _quaternion(value: Any, where: str, field: str) -> np.ndarray:
    """(w, x, y, z) [4] with abs(|q| - 1) < 1e-3 -> rotation [3, 3]."""
    q = _array(value, (4,), where, field)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) >= _QUAT_TOL:
        raise _fail(where, field, f"quaternion (w, x, y, z) norm is {norm:.6g}, off by >= {_QUAT_TOL} from 1")
    return quat_to_rotmat(q / norm)


def _rigid(row: dict, where: str, prefix: str) -> np.ndarray:
    """Transform [4, 4] from ``translation`` and exactly one of ``rotation`` (3x3) / ``quaternion`` (w, x, y, z)."""
    has_r, has_q = "rotation" in row, "quaternion" in row
    if has_r == has_q:
        raise _fail(where, f"{prefix}rotation", "give exactly one of 'rotation' (3x3) and 'quaternion' (w, x, y, z)")
    R = _rotation_matrix(row["rotation"], where, f"{prefix}rotation") if has_r else _quaternion(row["quaternion"], where, f"{prefix}quaternion")
    return make_transform(R, _array(row["translation"], (3,), where, f"{prefix}translation"))
