"""Waymo Open Dataset v2 (parquet components) -> frame records.

Layout: ``{root}/{split_dir}/{component}/{segment}.parquet`` with the components
``camera_image``, ``camera_calibration``, ``vehicle_pose`` and ``lidar_box`` (or
``lidar_camera_synced_box``). Join rules:

- camera images, vehicle poses and boxes join on ``(key.segment_context_name, key.frame_timestamp_micros)``;
- calibrations join on ``(key.segment_context_name, key.camera_name)``;
- ``lidar_camera_synced_box`` joins ``lidar_box`` on ``key.laser_object_id`` for the type and point counts.

Waymo's camera frame is x forward, y left, z up; ``cam2ego = extrinsic @ CV_TO_BODY`` gives
the OpenCV camera. Each image carries its own SDC pose, composed exactly into the frame's
vehicle pose. Images are stored distorted: the JPEG bytes are extracted once into a cache
folder and the records carry (k1, k2, p1, p2, k3) so the dataset undistorts at load time
(same K). LiDAR depth supervision is not provided (range images need Waymo's own tools):
``lidar_path`` is None. pyarrow is an optional extra (``pip install udga[waymo]``).

Every column the reader reads is checked against its Arrow type in the official v2 component
definitions (``waymo_open_dataset/v2/perception/{base,camera_image,context,pose,box}.py``); a
file with another type is an error naming the file and the column.

Box velocities: ``[LiDARBoxComponent].speed`` is a world-frame vector, rotated here into the
vehicle (ego) frame of its frame (see ``_ego_velocities``). The unlabelled ``testing`` split has no
``lidar_box``: its frames have no boxes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from udga.data.formats.splits_io import read_scene_list
from udga.data.records import CameraRecord, FrameRecord
from udga.geometry import CV_TO_BODY, invert_transform, make_transform, wrap_angle
from udga.utils import get_logger

__all__ = ["WaymoV2Reader", "WAYMO_CAMERAS", "WAYMO_BOX_TYPES", "COLUMN_TYPES"]

_LOG = get_logger(__name__)

# camera_name enum -> channel name (CAM_ prefix, like the nuScenes schema and the synthetic waymo rig)
WAYMO_CAMERAS = {1: "CAM_FRONT", 2: "CAM_FRONT_LEFT", 3: "CAM_FRONT_RIGHT", 4: "CAM_SIDE_LEFT", 5: "CAM_SIDE_RIGHT"}
_CAMERA_ORDER = (2, 1, 3, 4, 5)  # front row left to right, then the sides (udga's canonical order); no rear camera
WAYMO_BOX_TYPES = {0: "TYPE_UNKNOWN", 1: "TYPE_VEHICLE", 2: "TYPE_PEDESTRIAN", 3: "TYPE_SIGN", 4: "TYPE_CYCLIST"}

SEG, TS, CAM, OBJ = "key.segment_context_name", "key.frame_timestamp_micros", "key.camera_name", "key.laser_object_id"
_IMG = "[CameraImageComponent]"
_CAL = "[CameraCalibrationComponent]"
_POSE = "[VehiclePoseComponent].world_from_vehicle.transform"
_BOX = "[LiDARBoxComponent]"
_SYNC = "[LiDARCameraSyncedBoxComponent]"
_INTR = ("f_u", "f_v", "c_u", "c_v", "k1", "k2", "p1", "p2", "k3")
_GEOM = ("center.x", "center.y", "center.z", "size.x", "size.y", "size.z", "heading")  # column_types.Box3d

# Official Arrow type of every column the reader reads (v2/perception/base.py keys, camera_image.py,
# context.py, pose.py, box.py; column_types.Transform is pa.list_(pa.float64(), 16)). Integer columns
# also accept other integer widths, strings a dictionary of strings (hive partitions), transforms a
# variable-size list<double> (its length is checked per row); anything else is an error naming the column.
_T16 = "fixed_size_list<double>[16]"
COLUMN_TYPES: dict[str, str] = {
    SEG: "string", TS: "int64", CAM: "int8", OBJ: "string",
    f"{_IMG}.image": "binary", f"{_IMG}.pose.transform": _T16,
    **{f"{_CAL}.intrinsic.{k}": "double" for k in _INTR},
    f"{_CAL}.extrinsic.transform": _T16, f"{_CAL}.width": "int32", f"{_CAL}.height": "int32",
    _POSE: _T16,
    **{f"{_BOX}.box.{k}": "double" for k in _GEOM},
    f"{_BOX}.type": "int8", f"{_BOX}.num_lidar_points_in_box": "int64",
    **{f"{_BOX}.speed.{c}": "double" for c in "xyz"},
    **{f"{_SYNC}.camera_synced_box.{k}": "double" for k in _GEOM},
}


def _pq():
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError("reading Waymo v2 parquet files needs pyarrow: pip install udga[waymo]") from None
    return pq


_ALSO_READ = {"int8": "any integer type", "int32": "any integer type", "int64": "any integer type",
              _T16: "a list<double> of 16 values", "string": "a dictionary of strings"}  # for the error message


def _type_ok(official: str, t: Any) -> bool:
    """Whether Arrow type ``t`` reads into the same values as the official type ``official``."""
    import pyarrow.types as pat

    if official.startswith("int"):
        return pat.is_integer(t)
    if official == "double":
        return pat.is_float64(t)
    if official == "string":
        return pat.is_string(t) or pat.is_large_string(t) or (pat.is_dictionary(t) and pat.is_string(t.value_type))
    if official == "binary":
        return pat.is_binary(t) or pat.is_large_binary(t)
    if official == _T16:
        sized = pat.is_fixed_size_list(t) and t.list_size == 16
        return (sized or pat.is_list(t) or pat.is_large_list(t)) and pat.is_float64(t.value_type)
    raise ValueError(f"unknown official column type '{official}'")


def _schema(path: Path) -> Any:
    """The Arrow schema of a parquet file; a missing file is an error naming it."""
    if not path.is_file():
        raise FileNotFoundError(f"Waymo component file missing: {path}")
    return _pq().read_schema(path)


def _read(path: Path, columns: Sequence[str]) -> dict[str, list]:
    """Columns of a parquet file as {column: python list}; a missing file / column or a column whose
    Arrow type is not the official v2 type (:data:`COLUMN_TYPES`) is an error naming the path and column."""
    schema = _schema(path)
    missing = [c for c in columns if c not in schema.names]
    if missing:
        raise KeyError(f"{path}: missing column(s) {missing}; has {schema.names}")
    for c in columns:
        t = schema.field(c).type
        official = COLUMN_TYPES.get(c)
        if official is not None and not _type_ok(official, t):
            also = f" ({_ALSO_READ[official]} is read too)" if official in _ALSO_READ else ""
            raise ValueError(f"{path}: column '{c}' has Arrow type {t}, but the Waymo v2 schema has {official}{also}")
    return _pq().read_table(path, columns=list(columns)).to_pydict()


def _mat(value: Any, what: str) -> np.ndarray:
    m = np.asarray(value, dtype=np.float64)
    if m.size != 16:
        raise ValueError(f"{what}: expected a flattened 4x4 transform (16 values), got {m.size}")
    m = m.reshape(4, 4)  # row-major
    R = m[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3):
        raise ValueError(f"{what}: rotation part is not orthonormal")
    return m


def _speeds(lb: dict[str, list], n: int) -> list[list[float]]:
    """Rows of ``[LiDARBoxComponent].speed`` (x, y, z), world frame; NaN where x or y is null, z = 0 where
    absent (the official v1 -> v2 converter, compat_v1/box.py, also fills a missing speed_z with 0)."""
    out = []
    for x, y, z in zip(*(lb.get(f"{_BOX}.speed.{a}", [None] * n) for a in "xyz")):
        known = x is not None and y is not None
        out.append([float(x) if known else np.nan, float(y) if known else np.nan, 0.0 if z is None else float(z)])
    return out


def _ego_velocities(speeds: Sequence[Sequence[float]], ego2global: np.ndarray) -> np.ndarray:
    """World-frame box speeds [M, 3] -> ego-frame xy velocities [M, 2] m/s (rotation only).

    Frame decision: the v2 code documents the box as "defined w.r.t. the frame vehicle pose coordinate
    system" (v2/perception/box.py) but says nothing of ``speed``, a copy of v1's ``Label.Metadata.speed_*``
    (v2/perception/compat_v1/box.py). A Waymo maintainer answered that these speeds are in the global frame,
    computed from the box centres over time (waymo-research/waymo-open-dataset#39, #178), and CenterPoint's
    Waymo decoder (det3d/datasets/waymo/waymo_decoder.py, ``global_vel_to_ref``) rotates them by the inverse
    rotation of the frame's vehicle pose; mmdetection3d's Waymo converter does not read them. So
    ``v_ego = R_world_from_vehicle^T v_world``: the same convention as the nuScenes reader (the global
    annotation velocity rotated into the key ego frame; no ego-motion subtraction, a parked car is 0).
    """
    v = np.asarray(speeds, dtype=np.float64).reshape(-1, 3)
    return (v @ ego2global[:3, :3])[:, :2]  # row-vector form of R^T v


class WaymoV2Reader:
    """Frame records from Waymo Open Dataset v2 parquet components.

    Args:
        root: dataset root holding ``{split_dir}/{component}/``.
        split_dir: ``training`` / ``validation`` / ``testing`` (or any folder name).
        box_component: ``lidar_box`` or ``lidar_camera_synced_box``.
        cache_dir: where the (still distorted) JPEG bytes are extracted; default
            ``{root}/{split_dir}/udga_images``.
        ego_z_offset: metres added to every vehicle-frame z so z = 0 is the road.
        frame_step: keep every ``frame_step``-th frame of a segment (5: 10 Hz -> 2 Hz).
        require_labels: whether ``lidar_box`` must exist. None: required unless the split folder's
            name starts with ``testing`` (the unlabelled test split). Without a ``lidar_box`` folder
            an unlabelled split gives frames without boxes (inference, results export); when the
            folder exists, every segment needs its file.
    """

    def __init__(
        self,
        root: str,
        split_dir: str = "training",
        *,
        box_component: str = "lidar_box",
        cache_dir: Optional[str] = None,
        ego_z_offset: float = 0.0,
        frame_step: int = 1,
        require_labels: Optional[bool] = None,
    ) -> None:
        if box_component not in ("lidar_box", "lidar_camera_synced_box"):
            raise ValueError(f"box_component must be 'lidar_box' or 'lidar_camera_synced_box', got '{box_component}'")
        self.dir = Path(root) / split_dir
        if not self.dir.is_dir():
            raise FileNotFoundError(f"Waymo v2 split folder not found: {self.dir}")
        self.box_component = box_component
        self.cache_dir = Path(cache_dir) if cache_dir else self.dir / "udga_images"
        self.ego_z_offset = float(ego_z_offset)
        self.frame_step = max(1, int(frame_step))
        if require_labels is None:
            require_labels = not Path(split_dir).name.startswith("testing")
        self.require_labels = bool(require_labels)
        self.has_labels = self.require_labels or (self.dir / "lidar_box").is_dir()
        if not self.has_labels:
            _LOG.info("%s has no lidar_box component (unlabelled split): frames have no boxes", self.dir)

    def segments(self) -> list[str]:
        """Segment names (file stems of ``camera_image/*.parquet``), sorted."""
        img_dir = self.dir / "camera_image"
        if not img_dir.is_dir():
            raise FileNotFoundError(f"Waymo component folder missing: {img_dir}")
        return sorted(p.stem for p in img_dir.glob("*.parquet"))

    def frames(self, split: Optional[str] = None) -> list[FrameRecord]:
        """Frames of every segment (``split``: optional segment-list file, or None for all)."""
        segs = self.segments()
        if split is not None:
            wanted = read_scene_list(split)
            unknown = sorted(set(wanted) - set(segs))
            if unknown:
                raise ValueError(f"split file {split}: segments not under {self.dir}/camera_image: {unknown[:5]}")
            segs = [s for s in segs if s in set(wanted)]
        out: list[FrameRecord] = []
        for seg in segs:
            out += self._segment(seg)
        return out

    # ------------------------------------------------------------------ one segment
    def _calibrations(self, seg: str) -> dict[int, dict]:
        cols = [SEG, CAM, f"{_CAL}.extrinsic.transform", f"{_CAL}.width", f"{_CAL}.height"] + [
            f"{_CAL}.intrinsic.{k}" for k in _INTR
        ]
        path = self.dir / "camera_calibration" / f"{seg}.parquet"
        tab = _read(path, cols)
        cal: dict[int, dict] = {}
        for i, cam in enumerate(tab[CAM]):
            what = f"{path} camera {WAYMO_CAMERAS.get(cam, cam)}"
            f_u, f_v, c_u, c_v, *dist = (float(tab[f"{_CAL}.intrinsic.{k}"][i]) for k in _INTR)
            if not (f_u > 0 and f_v > 0):
                raise ValueError(f"{what}: non-positive focal length f_u={f_u}, f_v={f_v}")
            extr = _mat(tab[f"{_CAL}.extrinsic.transform"][i], what)
            cv_to_cam = make_transform(CV_TO_BODY, np.zeros(3))
            cal[int(cam)] = dict(
                K=np.array([[f_u, 0, c_u], [0, f_v, c_v], [0, 0, 1]], dtype=np.float64),
                dist=np.array(dist, dtype=np.float64), cam2vehicle=extr @ cv_to_cam,
                width=int(tab[f"{_CAL}.width"][i]), height=int(tab[f"{_CAL}.height"][i]),
            )
        return cal

    def _boxes(self, seg: str) -> dict[int, dict[str, list]]:
        """Per timestamp: box rows (x, y, z, l, w, h, yaw), type name, point count, world-frame speed, object id."""
        if not self.has_labels:
            return {}
        box_path = self.dir / "lidar_box" / f"{seg}.parquet"
        if not box_path.is_file():
            why = (f"split '{self.dir.name}' needs box labels; only an unlabelled split (a folder named testing*, or "
                   "require_labels=False) is read without them" if self.require_labels
                   else "the split has a lidar_box folder, so every segment needs its file")
            raise FileNotFoundError(f"Waymo component file missing: {box_path} ({why})")
        names = _schema(box_path).names
        speed_cols = [c for c in (f"{_BOX}.speed.{a}" for a in "xyz") if c in names]
        cols = [SEG, TS, OBJ, f"{_BOX}.type", f"{_BOX}.num_lidar_points_in_box"]
        cols += [f"{_BOX}.box.{k}" for k in _GEOM] + speed_cols
        lb = _read(box_path, cols)
        geom = {k: lb[f"{_BOX}.box.{k}"] for k in _GEOM}
        if self.box_component == "lidar_camera_synced_box":
            geom = self._synced_geometry(seg, lb)
        speed = _speeds(lb, len(lb[TS]))
        per_ts: dict[int, dict[str, list]] = {}
        for i, ts in enumerate(lb[TS]):
            if geom["center.x"][i] is None:
                continue  # this object has no camera-synced box (seen by no camera)
            row = per_ts.setdefault(int(ts), {"boxes": [], "cats": [], "npts": [], "vel": [], "ids": []})
            row["boxes"].append([geom[k][i] for k in _GEOM])
            row["cats"].append(WAYMO_BOX_TYPES.get(int(lb[f"{_BOX}.type"][i]), f"TYPE_{lb[f'{_BOX}.type'][i]}"))
            row["npts"].append(int(lb[f"{_BOX}.num_lidar_points_in_box"][i]))
            row["vel"].append(speed[i])
            row["ids"].append(str(lb[OBJ][i]))
        return per_ts

    def _synced_geometry(self, seg: str, lb: dict[str, list]) -> dict[str, list]:
        """Camera-synced box geometry aligned to the rows of ``lidar_box`` (None where absent)."""
        cols = [SEG, TS, OBJ] + [f"{_SYNC}.camera_synced_box.{k}" for k in _GEOM]
        sb = _read(self.dir / "lidar_camera_synced_box" / f"{seg}.parquet", cols)
        index = {(int(t), o): i for i, (t, o) in enumerate(zip(sb[TS], sb[OBJ]))}
        rows = [index.get((int(t), o)) for t, o in zip(lb[TS], lb[OBJ])]
        return {k: [None if r is None else sb[f"{_SYNC}.camera_synced_box.{k}"][r] for r in rows] for k in _GEOM}

    def _segment(self, seg: str) -> list[FrameRecord]:
        cal = self._calibrations(seg)
        poses = _read(self.dir / "vehicle_pose" / f"{seg}.parquet", [SEG, TS, _POSE])
        pose_of = {int(t): _mat(m, f"vehicle_pose {seg} @ {t}") for t, m in zip(poses[TS], poses[_POSE])}
        img_path = self.dir / "camera_image" / f"{seg}.parquet"
        has_pose = f"{_IMG}.pose.transform" in _schema(img_path).names
        imgs = _read(img_path, [SEG, TS, CAM] + ([f"{_IMG}.pose.transform"] if has_pose else []))
        paths = [self._cache_path(seg, int(t), int(c)) for t, c in zip(imgs[TS], imgs[CAM])]
        if not all(p.is_file() for p in paths):  # extract the JPEG bytes once; later reads skip the image column
            for path, data in zip(paths, _read(img_path, [f"{_IMG}.image"])[f"{_IMG}.image"]):
                self._write_once(path, data)
        per_ts: dict[int, dict[int, int]] = {}
        for i, (t, c) in enumerate(zip(imgs[TS], imgs[CAM])):
            per_ts.setdefault(int(t), {})[int(c)] = i
        boxes = self._boxes(seg)
        stamps = sorted(per_ts)[:: self.frame_step]
        shift = make_transform(np.eye(3), np.array([0.0, 0.0, self.ego_z_offset]))
        out = []
        for k, ts in enumerate(stamps):
            if ts not in pose_of:
                raise KeyError(f"{seg}: no vehicle_pose row for frame_timestamp_micros={ts}")
            ego2global = pose_of[ts] @ invert_transform(shift)
            global2ego = invert_transform(ego2global)
            cams = []
            for cam in _CAMERA_ORDER:
                if cam not in per_ts[ts] or cam not in cal:
                    raise KeyError(f"{seg} @ {ts}: camera {WAYMO_CAMERAS[cam]} missing from camera_image or camera_calibration")
                i = per_ts[ts][cam]
                c = cal[cam]
                img_pose = _mat(imgs[f"{_IMG}.pose.transform"][i], f"{img_path} image pose") if has_pose else pose_of[ts]
                cams.append(CameraRecord(
                    name=WAYMO_CAMERAS[cam], image_path=str(paths[i]),
                    K=c["K"], cam2ego=global2ego @ img_pose @ c["cam2vehicle"], width=c["width"],
                    height=c["height"], distortion=c["dist"],
                ))
            out.append(self._record(seg, ts, k, stamps, cams, ego2global, boxes.get(ts)))
        return out

    def _record(self, seg, ts, k, stamps, cams, ego2global, b) -> FrameRecord:
        b = b or {"boxes": [], "cats": [], "npts": [], "vel": [], "ids": []}
        arr = np.asarray(b["boxes"], dtype=np.float64).reshape(-1, 7)
        arr[:, 2] += self.ego_z_offset
        arr[:, 6] = wrap_angle(arr[:, 6])
        fid = lambda t: f"{seg}_{t}"  # noqa: E731
        return FrameRecord(
            frame_id=fid(ts), scene_id=seg, timestamp=int(ts), ego2global=ego2global, cameras=cams,
            lidar_path=None, lidar2ego=np.eye(4), boxes=arr, categories=list(b["cats"]),
            num_lidar_pts=np.asarray(b["npts"], dtype=np.int64), velocities=_ego_velocities(b["vel"], ego2global),
            attributes=[""] * len(b["cats"]), instance_ids=list(b["ids"]),
            annotation_ids=[f"{seg}_{ts}_{o}" for o in b["ids"]],
            prev_id=fid(stamps[k - 1]) if k > 0 else None, next_id=fid(stamps[k + 1]) if k + 1 < len(stamps) else None,
        )

    def _cache_path(self, seg: str, ts: int, cam: int) -> Path:
        return self.cache_dir / seg / f"{ts}_{WAYMO_CAMERAS.get(cam, cam)}.jpg"

    @staticmethod
    def _write_once(path: Path, data: bytes) -> None:
        if path.is_file():
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)  # atomic: concurrent readers never see a partial JPEG
