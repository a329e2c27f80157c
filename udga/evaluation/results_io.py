"""nuScenes detection results JSON: export from, and import to, ego-frame ``FrameBoxes``.

The file is ``{"meta": {...}, "results": {sample_token: [box, ...]}}`` with each box in the
**global** frame: ``translation`` (geometric centre), ``size`` (w, l, h), ``rotation``
(w, x, y, z quaternion), ``velocity`` (global vx, vy; NaN where unknown), ``detection_name``,
``detection_score``, ``attribute_name``. Conversions use each frame's ``ego2global`` [4, 4].
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Union

import numpy as np

from udga.evaluation.boxes import FrameBoxes, validate_frame
from udga.geometry import normalize_quaternion, quat_to_rotmat, rotmat_to_quat, rotmat_to_yaw, yaw_to_quat
from udga.utils import get_logger

__all__ = ["DETECTION_NAMES", "DEFAULT_META", "read_json", "export_results", "import_results"]

_LOG = get_logger(__name__)
PathLike = Union[str, Path]

# the nuScenes detection classes (devkit constants.DETECTION_NAMES)
DETECTION_NAMES = ("car", "truck", "bus", "trailer", "construction_vehicle", "pedestrian", "motorcycle",
                   "bicycle", "traffic_cone", "barrier")
DEFAULT_META = {"use_camera": True, "use_lidar": False, "use_radar": False, "use_map": False, "use_external": False}


def read_json(path: PathLike, what: str = "JSON file") -> Any:
    """Load a JSON file; a missing file or malformed JSON raises an error naming file and position."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as err:
        raise ValueError(f"{what} {path}: malformed JSON at line {err.lineno} column {err.colno} "
                         f"(char {err.pos}): {err.msg}") from None


def _pose(ego2global: Mapping[str, np.ndarray], fid: str) -> np.ndarray:
    if fid not in ego2global:
        raise ValueError(f"frame {fid}: no ego2global pose for this sample token")
    return np.asarray(ego2global[fid], dtype=np.float64)


def export_results(
    preds: Mapping[str, FrameBoxes],
    ego2global: Mapping[str, np.ndarray],
    path: Optional[PathLike] = None,
    meta: Optional[Mapping[str, Any]] = None,
) -> dict:
    """Ego-frame predictions -> nuScenes results dict (global frame); written to ``path`` if given.

    Velocities that are NaN stay NaN (the devkit then counts them as unknown); the file is
    written with Python's JSON NaN literal in that case.
    """
    results: dict[str, list] = {}
    for fid, fb in preds.items():
        validate_frame(fid, fb, is_pred=True)
        T = _pose(ego2global, fid)
        R, t = T[:3, :3], T[:3, 3]
        centre = fb.boxes[:, :3] @ R.T + t  # [M, 3] global
        quat = rotmat_to_quat(R @ quat_to_rotmat(yaw_to_quat(fb.boxes[:, 6])))  # [M, 4] (w, x, y, z)
        vel3 = np.concatenate([fb.velocities, np.zeros((len(fb), 1))], axis=1)  # [M, 3] ego
        vel = (vel3 @ R.T)[:, :2]  # [M, 2] global
        wlh = fb.boxes[:, [4, 3, 5]]
        cols = zip(centre.tolist(), wlh.tolist(), quat.tolist(), vel.tolist(), fb.names.tolist(),
                   fb.scores.tolist(), fb.attributes.tolist())
        results[fid] = [
            {"sample_token": fid, "translation": c, "size": s, "rotation": q, "velocity": v, "detection_name": n,
             "detection_score": sc, "attribute_name": a}
            for c, s, q, v, n, sc, a in cols
        ]
    data = {"meta": dict(DEFAULT_META if meta is None else meta), "results": results}
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w") as f:
            f.write(json.dumps(data))  # one-shot: the C encoder (json.dump streams in pure Python)
    return data


def _get(box: Any, key: str, fid: str, i: int, n: int) -> list:
    if not isinstance(box, dict) or key not in box:
        raise ValueError(f"frame {fid}: result box #{i} has no '{key}'")
    val = box[key]
    if not isinstance(val, (list, tuple)) or len(val) != n:
        raise ValueError(f"frame {fid}: result box #{i} '{key}' must be a list of {n} numbers, got {val!r}")
    return val


def _numeric(rows: list, fid: str, key: str, width: int) -> np.ndarray:
    """Rows of numbers -> float64 [n, width]; anything else is an error naming frame and key."""
    try:
        return np.array(rows, dtype=np.float64).reshape(len(rows), width)
    except (TypeError, ValueError):
        raise ValueError(f"frame {fid}: '{key}' of some result box is not {width} numbers") from None


def _score(box: dict, fid: str, i: int) -> float:
    if "detection_score" not in box:
        raise ValueError(f"frame {fid}: result box #{i} has no 'detection_score'")
    s = box["detection_score"]
    if s is None or isinstance(s, (bool, str)):
        raise ValueError(f"frame {fid}: result box #{i} has an invalid detection_score {s!r}")
    return float(s)


def _frame_from_json(fid: str, boxes: list, T: np.ndarray, known: set, unknown: Counter) -> FrameBoxes:
    if not isinstance(boxes, list):
        raise ValueError(f"frame {fid}: results must be a list of boxes, got {type(boxes).__name__}")
    keep = [b for b in boxes if not isinstance(b, dict) or b.get("detection_name") in known]
    for b in boxes:
        if isinstance(b, dict) and b.get("detection_name") not in known:
            unknown[str(b.get("detection_name"))] += 1
    n = len(keep)
    tr = _numeric([_get(b, "translation", fid, i, 3) for i, b in enumerate(keep)], fid, "translation", 3)
    wlh = _numeric([_get(b, "size", fid, i, 3) for i, b in enumerate(keep)], fid, "size", 3)
    q = _numeric([_get(b, "rotation", fid, i, 4) for i, b in enumerate(keep)], fid, "rotation", 4)
    vel = _numeric([[math.nan if v is None else v for v in (b.get("velocity") or [None, None])] for b in keep],
                   fid, "velocity", 2)
    scores = np.array([_score(b, fid, i) for i, b in enumerate(keep)], dtype=np.float64)
    try:
        q = normalize_quaternion(q) if n else q
    except ValueError as err:
        raise ValueError(f"frame {fid}: {err}") from None
    R, t = T[:3, :3], T[:3, 3]
    centre = (tr - t) @ R  # [n, 3] = R^T (p - t), ego frame
    yaw = rotmat_to_yaw(R.T @ quat_to_rotmat(q)) if n else np.zeros(0)  # [n]
    vel_ego = (np.concatenate([vel, np.zeros((n, 1))], axis=1) @ R)[:, :2]  # [n, 2]
    fb = FrameBoxes(
        np.concatenate([centre, wlh[:, [1, 0, 2]], yaw[:, None]], axis=1), [b["detection_name"] for b in keep],
        scores, None, vel_ego, [str(b.get("attribute_name") or "") for b in keep],
    )
    validate_frame(fid, fb, is_pred=True)
    return fb


def import_results(
    path: PathLike,
    ego2global: Mapping[str, np.ndarray],
    known_classes: Iterable[str] = DETECTION_NAMES,
) -> tuple[dict[str, FrameBoxes], dict]:
    """nuScenes results file -> (``{frame_id: FrameBoxes}`` in the ego frame, meta).

    Boxes whose ``detection_name`` is not in ``known_classes`` are dropped with one warning
    that counts them. Frames without a pose in ``ego2global`` are an error (not in the split).
    """
    data = read_json(path, "results file")
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise ValueError(f"results file {path}: expected an object with a 'results' object keyed by sample token")
    extra = [fid for fid in data["results"] if fid not in ego2global]
    if extra:
        raise ValueError(f"results file {path}: {len(extra)} sample token(s) are not in the evaluated split, e.g. {extra[:3]}")
    known, unknown = set(known_classes), Counter()
    preds = {fid: _frame_from_json(fid, boxes, _pose(ego2global, fid), known, unknown)
             for fid, boxes in data["results"].items()}
    if unknown:
        _LOG.warning("results file %s: ignored %d box(es) with unknown detection_name: %s",
                     path, sum(unknown.values()), dict(unknown))
    return preds, dict(data.get("meta") or {})
