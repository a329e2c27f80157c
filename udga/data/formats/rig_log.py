"""The plain "rig-and-log" format (``format: rig_log``): one fixed camera rig and a table of frames.

A root holds (docs/datasets.md, "Rig and log"):

- ``rig.yaml``: ``cameras`` (per camera ``name``, ``width``, ``height``, intrinsics ``fx, fy, cx, cy``
  or a 3x3 ``K``, cam -> ego pose as ``rotation`` (3x3) or ``quaternion`` (w, x, y, z) plus
  ``translation`` (metres), optional OpenCV ``distortion`` of ``distortion_model`` ``radtan5`` (default: k1, k2, p1,
  p2, k3), ``rational8`` (k1, k2, p1, p2, k3, k4, k5, k6) or ``fisheye4`` (k1..k4, ``cv2.fisheye``)), optional
  ``ego_z_offset`` (the ego origin's height above the road, added to every ego z) and optional
  ``label_range`` (xmin, ymin, zmin, xmax, ymax, zmax: label centres outside it are an error);
- ``frames.jsonl``: one JSON object per line, ``frame`` (id), ``log`` (scene id), ``timestamp``
  (microseconds), ``images`` (camera name -> path relative to the root), optional ``ego_pose``
  (ego -> global: a 4x4 matrix, or ``translation`` with ``quaternion`` (w, x, y, z) or ``rotation`` (3x3),
  as in ``rig.yaml``), optional ``cameras`` (per camera its own ``timestamp`` and / or ``ego_pose`` for
  staggered exposures, composed into cam -> ego: :mod:`udga.data.formats.rig_log_poses`);
- ``labels.jsonl`` (optional): one box per line, ``frame``, ``box`` (x, y, z, l, w, h, yaw; ego
  frame, geometric centre), ``class``, optional ``instance``, ``id``, ``velocity`` (vx, vy m/s,
  ego frame; null = unknown), ``num_points`` (-1 = unknown) and ``attribute``;
- ``splits.yaml`` (optional): split name -> list of log ids (a split is its key first, then a log-list file
  under the root or named explicitly, :meth:`RigLogReader.split_logs`).

Frames: OpenCV camera frame (x right, y down, z forward), ego frame x forward, y left, z up.
Consecutive frames (by timestamp) of one log link as prev / next when the log has ego poses.
Every bad value is a :class:`RigLogError` naming the file (and line) and the field; unknown
fields are errors too (nothing is silently ignored).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Hashable, Iterator, Optional, Sequence

import numpy as np
import yaml

from udga.data.formats.rig_log_poses import CameraTime, camera_pose, compose_cam2ego, parse_cameras
from udga.data.formats.rig_log_values import (RigLogError, _array, _check_keys, _fail, _integer, _rigid,
                                              _rotation_matrix, _string)
from udga.data.formats.splits_io import read_scene_list
from udga.data.records import CameraRecord, FrameRecord
from udga.geometry import invert_transform, make_transform
from udga.utils import get_logger

__all__ = ["RigLogError", "RigCamera", "Rig", "RigLogReader", "read_rig", "read_jsonl", "DISTORTION_MODELS",
           "RIG_FILE", "FRAMES_FILE", "LABELS_FILE", "SPLITS_FILE", "DEFAULT_LABEL_RANGE"]

_LOG = get_logger(__name__)

RIG_FILE, FRAMES_FILE, LABELS_FILE, SPLITS_FILE = "rig.yaml", "frames.jsonl", "labels.jsonl", "splits.yaml"
DEFAULT_LABEL_RANGE = (-250.0, -250.0, -20.0, 250.0, 250.0, 20.0)  # metres, ego frame: a label beyond is a frame mix-up

_RIG_KEYS = ({"cameras"}, {"ego_z_offset", "label_range"})  # (required, optional)
_CAMERA_KEYS = ({"name", "width", "height", "translation"},
                {"fx", "fy", "cx", "cy", "K", "rotation", "quaternion", "distortion", "distortion_model"})
DISTORTION_MODELS = {"radtan5": 5, "rational8": 8, "fisheye4": 4}  # model -> coefficients (OpenCV's order)
_FRAME_KEYS = ({"frame", "log", "timestamp", "images"}, {"ego_pose", "cameras"})
_LABEL_KEYS = ({"frame", "box", "class"}, {"instance", "id", "velocity", "num_points", "attribute"})
_POSE_KEYS = ({"translation"}, {"rotation", "quaternion"})
_PINHOLE = ("fx", "fy", "cx", "cy")


@dataclass
class RigCamera:
    """One camera of the rig (fixed over the whole root)."""

    name: str
    width: int  # pixels
    height: int  # pixels
    K: np.ndarray  # [3, 3] intrinsics, pixels
    cam2ego: np.ndarray  # [4, 4] OpenCV camera -> ego frame, before ego_z_offset
    distortion: Optional[np.ndarray] = None  # OpenCV coefficients of the stored images: [5] radtan5, [8] rational8, [4] fisheye4


@dataclass
class Rig:
    """``rig.yaml``: the cameras, the ego origin's height above the road and the label range."""

    cameras: list[RigCamera]
    ego_z_offset: float = 0.0  # metres added to every ego z (the ego origin's height above the road)
    label_range: tuple[float, ...] = DEFAULT_LABEL_RANGE  # (xmin, ymin, zmin, xmax, ymax, zmax), ego frame


def _intrinsics(row: dict, where: str, p: str) -> np.ndarray:
    """K [3, 3] from ``K`` or ``fx, fy, cx, cy``; positive focal lengths, principal point inside the image."""
    has_k = "K" in row
    if has_k == any(k in row for k in _PINHOLE):
        raise _fail(where, f"{p}K", "give exactly one of 'K' (3x3) and 'fx', 'fy', 'cx', 'cy'")
    if has_k:
        K = _array(row["K"], (3, 3), where, f"{p}K")
        if not np.array_equal(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise _fail(where, f"{p}K", f"expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
    else:
        missing = [k for k in _PINHOLE if k not in row]
        if missing:
            raise _fail(where, f"{p}{missing[0]}", "missing (intrinsics need fx, fy, cx, cy)")
        fx, fy, cx, cy = (float(_array(row[k], (), where, f"{p}{k}")) for k in _PINHOLE)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    name = (lambda k: f"{p}K") if has_k else (lambda k: f"{p}{k}")  # noqa: E731
    for k, value in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if not value > 0:
            raise _fail(where, name(k), f"focal length must be positive, got {value}")
    for k, value, size in (("cx", K[0, 2], row["width"]), ("cy", K[1, 2], row["height"])):
        if not 0 <= value <= size:
            raise _fail(where, name(k), f"principal point ({K[0, 2]}, {K[1, 2]}) is outside the "
                        f"{row['width']}x{row['height']} image (width x height)")
    return K


def _rig_camera(row: Any, where: str, index: int) -> RigCamera:
    p = f"cameras[{index}]."
    row = _check_keys(row, _CAMERA_KEYS, where, f"cameras[{index}]")
    name = _string(row["name"], where, f"{p}name")
    width = _integer(row["width"], where, f"{p}width", 1)
    height = _integer(row["height"], where, f"{p}height", 1)
    K = _intrinsics(row, where, p)
    model = row.get("distortion_model", "radtan5")
    if model not in DISTORTION_MODELS:
        raise _fail(where, f"{p}distortion_model", f"unknown lens model {model!r} (one of {sorted(DISTORTION_MODELS)})")
    dist = None
    if row.get("distortion") is not None:
        dist = _array(row["distortion"], (DISTORTION_MODELS[model],), where, f"{p}distortion")  # its count: the model
    elif "distortion_model" in row:
        raise _fail(where, f"{p}distortion", f"missing: distortion_model {model} needs its coefficients")
    return RigCamera(name=name, width=width, height=height, K=K, cam2ego=_rigid(row, where, p), distortion=dist)


class _UniqueKeyLoader(yaml.SafeLoader):
    """The safe YAML loader, refusing a key given twice in one mapping (the second would silently replace the first)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, Hashable) and key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"field '{key}' appears twice", key_node.start_mark)
            seen.add(key if isinstance(key, Hashable) else id(key_node))
        return super().construct_mapping(node, deep=deep)


def _load_yaml(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.load(f, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise RigLogError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None


def read_rig(path: str) -> Rig:
    """Read and check ``rig.yaml`` (see the module docstring)."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"rig file not found: {path}")
    data = _check_keys(_load_yaml(path), _RIG_KEYS, path)
    if not isinstance(data["cameras"], list) or not data["cameras"]:
        raise _fail(path, "cameras", "expected a non-empty list of cameras")
    cams = [_rig_camera(c, path, i) for i, c in enumerate(data["cameras"])]
    names = [c.name for c in cams]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _fail(path, "cameras", f"camera name '{dup}' appears twice")
    offset = float(_array(data.get("ego_z_offset", 0.0), (), path, "ego_z_offset"))
    rng = _array(data.get("label_range", DEFAULT_LABEL_RANGE), (6,), path, "label_range")
    if np.any(rng[:3] >= rng[3:]):
        raise _fail(path, "label_range", f"expected (xmin, ymin, zmin, xmax, ymax, zmax) with min < max, got {rng.tolist()}")
    return Rig(cameras=cams, ego_z_offset=offset, label_range=tuple(float(v) for v in rng))


class _DuplicateKey(Exception):
    """A key given twice in one JSON object (raised by :func:`_unique_pairs`)."""


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict:
    keys = [k for k, _ in pairs]
    dup = next((k for i, k in enumerate(keys) if k in keys[:i]), None)
    if dup is not None:
        raise _DuplicateKey(dup)
    return dict(pairs)


def read_jsonl(path: str) -> Iterator[tuple[str, Any]]:
    """(``path:line``, parsed object) of every non-blank line of a JSON-lines file (a key given twice is an error)."""
    with open(path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, start=1):
            if not line.strip():
                continue
            where = f"{path}:{lineno}"
            try:
                obj = json.loads(line, object_pairs_hook=_unique_pairs)
            except _DuplicateKey as err:
                raise _fail(where, str(err.args[0]), "appears twice in one object") from None
            except ValueError as err:
                raise RigLogError(f"{where}: not valid JSON: {err}") from None
            yield where, obj


def _ego_pose(value: Any, where: str, name: str = "ego_pose") -> np.ndarray:
    """ego -> global [4, 4] from a 4x4 matrix, or ``translation`` [3] with ``quaternion`` (w, x, y, z) or ``rotation`` [3, 3]."""
    if isinstance(value, dict):
        return _rigid(_check_keys(value, _POSE_KEYS, where, name), where, f"{name}.")
    T = _array(value, (4, 4), where, name)
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise _fail(where, name, f"the last row of a 4x4 pose must be (0, 0, 0, 1), got {T[3].tolist()}")
    T = T.copy()
    T[:3, :3] = _rotation_matrix(T[:3, :3], where, name)  # the nearest rotation, as the dict form
    return T


@dataclass
class _FrameRow:
    """One checked row of ``frames.jsonl``."""

    where: str  # file:line
    frame_id: str
    log: str
    timestamp: int  # microseconds
    images: dict[str, str]  # camera name -> absolute image path
    ego2global: Optional[np.ndarray]  # [4, 4] ego -> global as written (before ego_z_offset), None = no pose
    cameras: dict[str, CameraTime] = field(default_factory=dict)  # per-camera exposure times / poses (optional)


def _frame_row(row: Any, where: str, root: str, rig_cameras: Sequence[str]) -> _FrameRow:
    row = _check_keys(row, _FRAME_KEYS, where)
    images = row["images"]
    if not isinstance(images, dict):
        raise _fail(where, "images", f"expected an object camera name -> image path, got {type(images).__name__}")
    unknown = sorted(set(images) - set(rig_cameras))
    if unknown:
        raise _fail(where, f"images.{unknown[0]}", f"camera not in {RIG_FILE} (cameras: {list(rig_cameras)})")
    paths = {}
    for cam in rig_cameras:
        if cam not in images:
            raise _fail(where, f"images.{cam}", f"missing: every camera of {RIG_FILE} needs an image path")
        rel = _string(images[cam], where, f"images.{cam}")
        if os.path.isabs(rel):
            raise _fail(where, f"images.{cam}", f"image paths are relative to the root, got the absolute path {rel}")
        paths[cam] = os.path.abspath(os.path.join(root, rel))
    pose = row.get("ego_pose")
    cams = {}
    if row.get("cameras") is not None:
        if pose is None:
            raise _fail(where, "cameras", "per-camera times and poses need the frame's own ego_pose")
        cams = parse_cameras(row["cameras"], where, rig_cameras, _check_keys, _ego_pose, _integer, _fail)
    return _FrameRow(where=where, frame_id=_string(row["frame"], where, "frame"), log=_string(row["log"], where, "log"),
                     timestamp=_integer(row["timestamp"], where, "timestamp", 0), images=paths,
                     ego2global=None if pose is None else _ego_pose(pose, where), cameras=cams)


@dataclass
class _Box:
    """One checked row of ``labels.jsonl`` (ego frame, before ego_z_offset)."""

    box: np.ndarray  # [7] (x, y, z, l, w, h, yaw)
    category: str
    instance: str
    ann_id: str
    velocity: np.ndarray  # [2] vx, vy m/s, NaN = unknown
    num_points: int  # -1 = unknown
    attribute: str


def _velocity(value: Any, where: str) -> np.ndarray:
    """(vx, vy) with null entries as NaN -> [2]."""
    ok = isinstance(value, list) and len(value) == 2 and all(
        v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)) for v in value)
    if not ok:
        raise _fail(where, "velocity", f"expected [vx, vy] (finite numbers or null), got {value!r}")
    return np.array([np.nan if v is None else float(v) for v in value])


def _label_row(row: Any, where: str, label_range: Sequence[float], index: int) -> tuple[str, _Box]:
    """(frame id, box) of one label line; ``index``: default annotation id suffix."""
    row = _check_keys(row, _LABEL_KEYS, where)
    frame_id = _string(row["frame"], where, "frame")
    box = _array(row["box"], (7,), where, "box")
    if not np.all(box[3:6] > 0):
        raise _fail(where, "box", f"sizes (l, w, h) must be positive, got {box[3:6].tolist()}")
    lo, hi = np.asarray(label_range[:3]), np.asarray(label_range[3:])
    if not np.all((box[:3] >= lo) & (box[:3] <= hi)):
        raise _fail(where, "box", f"centre {box[:3].tolist()} is outside the ego range {list(label_range)} "
                    f"(rig.yaml label_range; ego-frame boxes, not global)")
    opt_str = lambda key, default: default if row.get(key) is None else _string(row[key], where, key)  # noqa: E731
    vel = np.full(2, np.nan) if row.get("velocity") is None else _velocity(row["velocity"], where)
    npts = -1 if row.get("num_points") is None else _integer(row["num_points"], where, "num_points", -1)
    return frame_id, _Box(box=box, category=_string(row["class"], where, "class"), instance=opt_str("instance", ""),
                          ann_id=opt_str("id", f"{frame_id}_{index}"), velocity=vel, num_points=npts,
                          attribute=opt_str("attribute", ""))


def _order_and_link(rows: Sequence[_FrameRow]) -> tuple[dict[str, list[_FrameRow]], dict[str, tuple[Optional[str], Optional[str]]]]:
    """Frames per log (first-appearance order, each by timestamp) and (prev, next) ids per frame.

    Consecutive frames link when the log has ego poses (all its frames, or none)."""
    logs: dict[str, list[_FrameRow]] = {}
    for r in rows:
        logs.setdefault(r.log, []).append(r)
    links: dict[str, tuple[Optional[str], Optional[str]]] = {}
    for log, frames in logs.items():
        frames.sort(key=lambda r: r.timestamp)
        for a, b in zip(frames, frames[1:]):
            if a.timestamp == b.timestamp:
                raise _fail(b.where, "timestamp", f"{b.timestamp} repeats in log '{log}' (also at {a.where})")
        posed = [r.ego2global is not None for r in frames]
        if any(posed) and not all(posed):
            bad = frames[posed.index(False)]
            raise _fail(bad.where, "ego_pose", f"missing, while other frames of log '{log}' have one (all or none)")
        ids = [r.frame_id for r in frames] if all(posed) else [None] * len(frames)
        for i, r in enumerate(frames):
            links[r.frame_id] = (ids[i - 1] if i else None, ids[i + 1] if i + 1 < len(ids) else None)
    return logs, links


class RigLogReader:
    """Frame records from a rig-and-log root (see the module docstring).

    Args:
        root: the folder holding ``rig.yaml`` and ``frames.jsonl``.
        ego_z_offset: metres added to every ego z on top of ``rig.yaml``'s ``ego_z_offset``
            (``data.<domain>.ego_z_offset``; leave 0 when the rig file states the height).
        cameras: camera names in output order; None = all cameras of ``rig.yaml`` in its order.
    """

    def __init__(self, root: str, *, ego_z_offset: float = 0.0, cameras: Optional[Sequence[str]] = None) -> None:
        self.root = str(root)
        self.rig = read_rig(os.path.join(self.root, RIG_FILE))
        names = [c.name for c in self.rig.cameras]
        self.cameras = list(cameras) if cameras else names
        unknown = [c for c in self.cameras if c not in names]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown} for {os.path.join(self.root, RIG_FILE)}; available: {names}")
        self.ego_z_offset = self.rig.ego_z_offset + float(ego_z_offset)
        rows = self._read_frames(names)
        self._logs, self._links = _order_and_link(rows)
        self._boxes = self._read_labels({r.frame_id for r in rows})

    def _read_frames(self, rig_cameras: Sequence[str]) -> list[_FrameRow]:
        path = os.path.join(self.root, FRAMES_FILE)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"frame table not found: {path}")
        rows, seen = [], {}
        for where, obj in read_jsonl(path):
            row = _frame_row(obj, where, self.root, rig_cameras)
            if row.frame_id in seen:
                raise _fail(where, "frame", f"duplicate frame id '{row.frame_id}' (first at {seen[row.frame_id]})")
            seen[row.frame_id] = where
            rows.append(row)
        if not rows:
            raise RigLogError(f"{path}: no frames")
        return rows

    def _read_labels(self, frame_ids: set[str]) -> dict[str, list[_Box]]:
        """Boxes per frame id from ``labels.jsonl`` (absent file: no boxes anywhere)."""
        path = os.path.join(self.root, LABELS_FILE)
        boxes: dict[str, list[_Box]] = {}
        if not os.path.isfile(path):
            _LOG.info("%s: no %s, frames without boxes", self.root, LABELS_FILE)
            return boxes
        for where, obj in read_jsonl(path):
            fid = obj.get("frame") if isinstance(obj, dict) else None
            fid = fid if isinstance(fid, str) else None  # any other type is refused by _label_row, in one line
            frame_id, box = _label_row(obj, where, self.rig.label_range, len(boxes.get(fid, [])))
            if frame_id not in frame_ids:
                raise _fail(where, "frame", f"'{frame_id}' is not a frame of {FRAMES_FILE}")
            boxes.setdefault(frame_id, []).append(box)
        return boxes

    # ------------------------------------------------------------------ splits
    def _splits(self) -> dict[str, list[str]]:
        path = os.path.join(self.root, SPLITS_FILE)
        if not os.path.isfile(path):
            return {}
        data = _load_yaml(path) or {}
        if not isinstance(data, dict):
            raise RigLogError(f"{path}: expected a mapping split name -> list of log ids")
        for name, logs in data.items():
            if not isinstance(logs, list) or not all(isinstance(x, str) for x in logs):
                raise _fail(path, str(name), f"expected a list of log ids (strings), got {logs!r}")
        return {str(k): list(v) for k, v in data.items()}

    def split_logs(self, split: Optional[str]) -> list[str]:
        """Log ids of ``split``: None = all logs (table order); else, in this order, a key of ``splits.yaml``, a
        log-list file under the root (``split`` relative to it), or a log-list file named explicitly (an absolute
        path, or a relative one with a folder in it, ``./logs.txt``, ``splits/a.txt``: the working directory's). A
        bare name is never looked up in the working directory, so a stray ``./train`` there cannot replace the key
        ``train``."""
        if split is None:
            return list(self._logs)
        splits = self._splits()
        under_root = os.path.join(self.root, split)
        explicit = os.path.isabs(split) or "/" in split or os.sep in split
        if split in splits:
            names = splits[split]
        elif not os.path.isabs(split) and os.path.isfile(under_root):
            names = read_scene_list(under_root)
        elif explicit and os.path.isfile(split):
            names = read_scene_list(split)
        else:
            state = "present" if os.path.isfile(os.path.join(self.root, SPLITS_FILE)) else "absent"
            hint = f"; for the file {split} in the working directory write ./{split}" if os.path.isfile(split) else ""
            raise ValueError(f"unknown split '{split}' for {self.root}: not one of {sorted(splits)} ({SPLITS_FILE}: "
                             f"{state}), nor a file under the root{'' if explicit else ' or an explicit path'}{hint}")
        present = [n for n in names if n in self._logs]
        if not present:
            raise ValueError(f"split '{split}': none of its {len(names)} logs is in {os.path.join(self.root, FRAMES_FILE)}")
        if len(present) < len(names):
            _LOG.warning("split '%s': %d of %d logs are not in %s", split, len(names) - len(present), len(names), self.root)
        return present

    def posed_logs(self) -> list[str]:
        """Log ids whose frames have ego poses (a log has them for all its frames or none)."""
        return [log for log, rows in self._logs.items() if rows[0].ego2global is not None]

    # ------------------------------------------------------------------ frames
    def frames(self, split: Optional[str] = None) -> list[FrameRecord]:
        """One FrameRecord per frame of the split's logs, in log then time order."""
        return [self._record(row) for log in self.split_logs(split) for row in self._logs[log]]

    def _cam2ego(self, row: _FrameRow, name: str) -> np.ndarray:
        """Camera ``name`` -> the key frame's ego frame (rig.yaml's, before ego_z_offset): the rig's mount, composed
        with the camera's own ego pose where the row gives its exposure (:mod:`udga.data.formats.rig_log_poses`)."""
        mount = next(c.cam2ego for c in self.rig.cameras if c.name == name)
        if name not in row.cameras:
            return mount
        log = self._logs[row.log]
        pose = camera_pose(row.cameras[name], [r.timestamp for r in log], [r.ego2global for r in log], row.where, name, _fail)
        return compose_cam2ego(mount, row.ego2global, pose)

    def _record(self, row: _FrameRow) -> FrameRecord:
        shift = make_transform(np.eye(3), np.array([0.0, 0.0, self.ego_z_offset]))
        ego2global = (row.ego2global if row.ego2global is not None else np.eye(4)) @ invert_transform(shift)
        by_name = {c.name: c for c in self.rig.cameras}
        cams = [CameraRecord(name=n, image_path=row.images[n], K=by_name[n].K, cam2ego=shift @ self._cam2ego(row, n),
                             width=by_name[n].width, height=by_name[n].height, distortion=by_name[n].distortion)
                for n in self.cameras]
        boxes = self._boxes.get(row.frame_id, [])
        geom = np.asarray([b.box for b in boxes], dtype=np.float64).reshape(-1, 7).copy()
        geom[:, 2] += self.ego_z_offset
        prev_id, next_id = self._links[row.frame_id]
        return FrameRecord(
            frame_id=row.frame_id, scene_id=row.log, timestamp=row.timestamp, ego2global=ego2global, cameras=cams,
            lidar_path=None, lidar2ego=np.eye(4), boxes=geom, categories=[b.category for b in boxes],
            num_lidar_pts=np.asarray([b.num_points for b in boxes], dtype=np.int64),
            velocities=np.asarray([b.velocity for b in boxes], dtype=np.float64).reshape(-1, 2),
            attributes=[b.attribute for b in boxes], instance_ids=[b.instance for b in boxes],
            annotation_ids=[b.ann_id for b in boxes], prev_id=prev_id, next_id=next_id,
        )
