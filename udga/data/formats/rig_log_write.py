"""Frame records -> a rig-and-log root (``tools/convert.py``, ``tools/make_synthetic.py --format rig_log``).

The rig is taken from the first frame's cameras; a calibration (K, cam -> ego, image size,
distortion) that changes across frames is refused, since the format has one ``rig.yaml`` per
root. LiDAR is not converted (the format has none). The geometry is written as the records
hold it (their key-frame ego frame) and ``ego_z_offset`` goes into ``rig.yaml``, so reading
the result gives the records shifted by that offset, like the source reader with the option.
"""

from __future__ import annotations

import json
import os
import shutil
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import yaml

from udga.data.formats import read_frames
from udga.data.formats.io import LENS_MODELS
from udga.data.formats.rig_log import FRAMES_FILE, LABELS_FILE, RIG_FILE, SPLITS_FILE
from udga.data.records import CameraRecord, FrameRecord
from udga.utils import get_logger

__all__ = ["CALIBRATION_TOL", "check_fixed_rig", "write_rig_log", "convert_to_rig_log"]

_LOG = get_logger(__name__)
CALIBRATION_TOL = 1e-6  # max abs difference (pixels, metres, unitless) of a camera's calibration across frames


def _distortion(cam: CameraRecord) -> np.ndarray:
    """The camera's coefficients (their count the lens model, ``udga.data.formats.io.LENS_MODELS``); none: radtan5 zeros."""
    return np.zeros(5) if cam.distortion is None else np.asarray(cam.distortion, dtype=np.float64).reshape(-1)


def check_fixed_rig(frames: Sequence[FrameRecord], tol: float = CALIBRATION_TOL) -> list[CameraRecord]:
    """The first frame's cameras, after checking that every frame has the same rig.

    Raises:
        ValueError: a frame with other camera names, or an image size / K / cam2ego / distortion that
            differs from the first frame's by more than ``tol``.
    """
    if not frames:
        raise ValueError("no frames to convert")
    ref = frames[0]
    names = [c.name for c in ref.cameras]
    for fr in frames[1:]:
        if [c.name for c in fr.cameras] != names:
            raise ValueError(f"frame {fr.frame_id}: cameras {[c.name for c in fr.cameras]} differ from frame {ref.frame_id}'s {names}")
        for a, b in zip(ref.cameras, fr.cameras):
            if (a.width, a.height) != (b.width, b.height):
                raise ValueError(f"frame {fr.frame_id} camera {b.name}: image size {b.width}x{b.height} differs from "
                                 f"frame {ref.frame_id}'s {a.width}x{a.height}; rig_log has one rig.yaml per root")
            if _distortion(a).shape != _distortion(b).shape:
                raise ValueError(f"frame {fr.frame_id} camera {b.name}: lens model {LENS_MODELS.get(_distortion(b).size)} "
                                 f"differs from frame {ref.frame_id}'s {LENS_MODELS.get(_distortion(a).size)}")
            for what, x, y in (("K", a.K, b.K), ("cam2ego", a.cam2ego, b.cam2ego), ("distortion", _distortion(a), _distortion(b))):
                diff = float(np.abs(np.asarray(x) - np.asarray(y)).max())
                if diff > tol:
                    raise ValueError(f"frame {fr.frame_id} camera {b.name}: {what} differs from frame {ref.frame_id}'s by "
                                     f"{diff:.3g} (> {tol}); rig_log has one calibration per root (rig.yaml)")
    return list(ref.cameras)


def _rig_dict(cameras: Sequence[CameraRecord], ego_z_offset: float) -> dict[str, Any]:
    cams = []
    for c in cameras:
        row: dict[str, Any] = {"name": c.name, "width": int(c.width), "height": int(c.height),
                               "K": np.asarray(c.K, dtype=float).tolist(),
                               "rotation": np.asarray(c.cam2ego[:3, :3], dtype=float).tolist(),
                               "translation": np.asarray(c.cam2ego[:3, 3], dtype=float).tolist()}
        if c.distortion is not None:
            row["distortion"] = _distortion(c).tolist()
            model = LENS_MODELS[len(row["distortion"])]
            if model != "radtan5":
                row["distortion_model"] = model
        cams.append(row)
    return {"ego_z_offset": float(ego_z_offset), "cameras": cams}


def _safe_part(name: str) -> str:
    """A log or camera name as one path component (separators and a leading dot replaced)."""
    part = name.replace("/", "_").replace(os.sep, "_")
    return "_" + part if part.startswith(".") or not part else part


def _copy_plan(frames: Sequence[FrameRecord], out: str) -> dict[tuple[str, str], str]:
    """(frame id, camera) -> the copy's path ``out/images/<log>/<camera>/<basename>``: logs with the same file
    names stay apart. Two images for one path are refused before anything is copied."""
    plan: dict[tuple[str, str], str] = {}
    sources: dict[str, tuple[str, str]] = {}  # copy path -> (its source, the log)
    for fr in frames:
        for c in fr.cameras:
            dest = os.path.join(out, "images", _safe_part(fr.scene_id), _safe_part(c.name), os.path.basename(c.image_path))
            source = os.path.abspath(c.image_path)
            first = sources.setdefault(dest, (source, fr.scene_id))
            if first[0] != source:
                raise FileExistsError(f"--copy-images: {first[0]} (log {first[1]}) and {source} (log {fr.scene_id}) "
                                      f"would both be copied to {dest}; nothing was written")
            plan[(fr.frame_id, c.name)] = dest
    return plan


def _image_path(path: str, out: str, dest: Optional[str]) -> str:
    """``path`` relative to ``out``; with ``dest`` (``--copy-images``) the file is first copied there."""
    if dest is not None:
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        shutil.copyfile(path, dest)
        path = dest
    return os.path.relpath(os.path.abspath(path), os.path.abspath(out))


def _frame_row(fr: FrameRecord, out: str, plan: Optional[dict[tuple[str, str], str]]) -> dict[str, Any]:
    return {"frame": fr.frame_id, "log": fr.scene_id, "timestamp": int(fr.timestamp),
            "images": {c.name: _image_path(c.image_path, out, plan[(fr.frame_id, c.name)] if plan else None)
                       for c in fr.cameras},
            "ego_pose": np.asarray(fr.ego2global, dtype=float).tolist()}


def _label_rows(fr: FrameRecord) -> list[dict[str, Any]]:
    rows = []
    for i in range(fr.num_boxes):
        row: dict[str, Any] = {"frame": fr.frame_id, "box": np.asarray(fr.boxes[i], dtype=float).tolist(), "class": fr.categories[i]}
        if i < len(fr.annotation_ids) and fr.annotation_ids[i]:
            row["id"] = fr.annotation_ids[i]
        if i < len(fr.instance_ids) and fr.instance_ids[i]:
            row["instance"] = fr.instance_ids[i]
        vel = np.asarray(fr.velocities[i], dtype=float)
        if np.any(np.isfinite(vel)):
            row["velocity"] = [float(v) if np.isfinite(v) else None for v in vel]
        if int(fr.num_lidar_pts[i]) >= 0:
            row["num_points"] = int(fr.num_lidar_pts[i])
        if i < len(fr.attributes) and fr.attributes[i]:
            row["attribute"] = fr.attributes[i]
        rows.append(row)
    return rows


def _write_jsonl(path: str, rows: Sequence[dict]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(json.dumps(r, allow_nan=False) + "\n" for r in rows)


def write_rig_log(splits: Mapping[str, Sequence[FrameRecord]], out: str, *, ego_z_offset: float = 0.0,
                  copy_images: bool = False, overwrite: bool = False) -> dict[str, Any]:
    """Write ``rig.yaml``, ``frames.jsonl``, ``labels.jsonl`` and ``splits.yaml`` under ``out``.

    Args:
        splits: split name -> its frame records (a frame in several splits is written once).
        out: the rig-and-log root; image paths are written relative to it.
        ego_z_offset: the records' ego origin height above the road (goes into ``rig.yaml``).
        copy_images: copy the images to ``out/images/<log>/<camera>/`` instead of pointing at them (two images
            that would land on one file are a ``FileExistsError``).
        overwrite: replace existing rig-and-log files in ``out``.
    Returns:
        ``{"root", "frames", "boxes", "logs", "splits": {name: frames}}``.
    """
    frames = list({fr.frame_id: fr for recs in splits.values() for fr in recs}.values())
    cameras = check_fixed_rig(frames)
    os.makedirs(out, exist_ok=True)
    existing = [n for n in (RIG_FILE, FRAMES_FILE, LABELS_FILE, SPLITS_FILE) if os.path.exists(os.path.join(out, n))]
    if existing and not overwrite:
        raise FileExistsError(f"{out} already holds {existing}; pass overwrite=True (tools/convert.py --overwrite) to replace them")
    plan = _copy_plan(frames, out) if copy_images else None  # a collision is refused before anything is written
    if any(fr.lidar_path for fr in frames):
        _LOG.info("rig_log has no LiDAR: the LiDAR files of %s are not converted", out)
    with open(os.path.join(out, RIG_FILE), "w", encoding="utf-8") as f:
        yaml.safe_dump(_rig_dict(cameras, ego_z_offset), f, sort_keys=False, default_flow_style=None)
    _write_jsonl(os.path.join(out, FRAMES_FILE), [_frame_row(fr, out, plan) for fr in frames])
    labels = [row for fr in frames for row in _label_rows(fr)]
    _write_jsonl(os.path.join(out, LABELS_FILE), labels)
    split_logs = {name: list(dict.fromkeys(fr.scene_id for fr in recs)) for name, recs in splits.items()}
    with open(os.path.join(out, SPLITS_FILE), "w", encoding="utf-8") as f:
        yaml.safe_dump(split_logs, f, sort_keys=False)
    logs = {fr.scene_id for fr in frames}
    _LOG.info("wrote rig_log %s: %d frames, %d logs, %d boxes, %d cameras", out, len(frames), len(logs), len(labels), len(cameras))
    return {"root": str(out), "frames": len(frames), "boxes": len(labels), "logs": len(logs),
            "splits": {name: len(recs) for name, recs in splits.items()}}


def convert_to_rig_log(fmt: str, root: str, version: str, splits: Sequence[str], out: str, *, ego_z_offset: float = 0.0,
                       cameras: Optional[Sequence[str]] = None, copy_images: bool = False,
                       overwrite: bool = False) -> dict[str, Any]:
    """Read ``splits`` of a dataset with :func:`udga.data.formats.read_frames` (``ego_z_offset=0``) and write
    them as a rig-and-log root ``out`` whose ``rig.yaml`` records ``ego_z_offset`` (see :func:`write_rig_log`)."""
    if not splits:
        raise ValueError("name at least one split to convert")
    options: dict[str, Any] = {"cameras": list(cameras)} if cameras else {}
    per_split = {name: read_frames(fmt, root, version, name, **options) for name in splits}
    return write_rig_log(per_split, out, ego_z_offset=ego_z_offset, copy_images=copy_images, overwrite=overwrite)
