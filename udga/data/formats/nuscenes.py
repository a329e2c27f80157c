"""One reader for every nuScenes-schema dataset: nuScenes, Lyft Level 5 and the synthetic world.

The JSON tables under ``{root}/{version}/`` are loaded once into dicts keyed by token and
indexed (key-frame sample_data per (sample, channel), annotations per sample), so building
the frame list is one linear pass. Every sensor is composed exactly into the ego frame of
the key frame: ``sensor -> ego(t_sensor) -> global -> ego(t_key)``, where ``t_key`` is the
timestamp of the key-frame LIDAR_TOP sample_data (the nuScenes convention), or of the first
camera when the dataset has no LiDAR.

Boxes: nuScenes stores the geometric centre in the global frame, ``size = (w, l, h)`` and a
rotation quaternion (w, x, y, z); the reader outputs ``(x, y, z, l, w, h, yaw)`` in the
key-frame ego frame, shifted by ``ego_z_offset`` so that z = 0 is the road (docs/datasets.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from udga.data.formats.splits_io import read_scene_list
from udga.data.records import CameraRecord, FrameRecord
from udga.geometry import invert_transform, make_transform, normalize_quaternion, quat_to_rotmat, rotmat_to_yaw
from udga.utils import get_logger

__all__ = ["NuScenesSchemaReader", "CAMERA_ORDER", "IGNORED_CHANNELS", "REQUIRED_TABLES", "LABEL_TABLES", "official_splits"]

_LOG = get_logger(__name__)

REQUIRED_TABLES = (
    "scene", "sample", "sample_data", "sample_annotation", "ego_pose",
    "calibrated_sensor", "sensor", "instance", "category", "attribute",
)
# the annotation tables a test set (Lyft v1.01-test) does not ship; read as empty there (frames without boxes)
LABEL_TABLES = ("instance", "sample_annotation")
# canonical camera order (BEVDepth / nuScenes surround order); unknown channels follow, sorted
CAMERA_ORDER = (
    "CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_SIDE_LEFT", "CAM_SIDE_RIGHT",
    "CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT",
)
IGNORED_CHANNELS = ("CAM_FRONT_ZOOMED",)  # Lyft's narrow front camera: not part of the surround rig
# Lyft Kaggle layout: data folders carry a "train_" / "test_" prefix that sample_data filenames omit
_LYFT_FOLDERS = ("images", "lidar", "maps")
_MAX_VEL_DT = 1.5  # s; like the devkit, no velocity from annotations further apart than this
_SPLITS_FILE = Path(__file__).with_name("nuscenes_splits.json")


try:  # optional: orjson parses the large tables (sample_data, sample_annotation) several times faster
    from orjson import loads as _json_loads
except ImportError:
    _json_loads = json.loads


def official_splits() -> dict[str, list[str]]:
    """The official nuScenes scene lists (train, val, test, mini_train, mini_val, ...)."""
    with open(_SPLITS_FILE, encoding="utf-8") as f:
        return json.load(f)


def _poses(rows: Sequence[dict], what: str) -> np.ndarray:
    """Rows with ``translation`` [3] and ``rotation`` (w, x, y, z) [4] -> transforms [n, 4, 4].

    Quaternions with abs(|q| - 1) < 1e-3 are normalised; a larger deviation or a wrong shape is
    an error naming the table (``what``) and the row's token.
    """
    if not rows:
        return np.zeros((0, 4, 4))
    try:
        t = np.asarray([r["translation"] for r in rows], dtype=np.float64)
        q = np.asarray([r["rotation"] for r in rows], dtype=np.float64)
    except (ValueError, TypeError):
        t = q = np.zeros((0,))
    if t.shape != (len(rows), 3) or q.shape != (len(rows), 4):
        bad = next(r for r in rows if np.shape(r["translation"]) != (3,) or np.shape(r["rotation"]) != (4,))
        raise ValueError(f"{what} {bad['token']}: expected translation [3] and rotation [4]")
    norm = np.linalg.norm(q, axis=-1)
    bad = np.nonzero(np.abs(norm - 1.0) >= 1e-3)[0]
    if bad.size:
        raise ValueError(f"{what} {rows[bad[0]]['token']}: quaternion norm is {norm[bad[0]]:.6g}, off by >= 1e-3 from a unit quaternion")
    return make_transform(quat_to_rotmat(normalize_quaternion(q)), t)


def _intrinsics(value: Any, what: str) -> np.ndarray:
    K = np.asarray(value, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"{what}: camera_intrinsic must be 3x3, got shape {K.shape}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"{what}: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"{what}: the last row of camera_intrinsic must be (0, 0, 1), got {K[2].tolist()}")
    return K


def _timestamp(value: Any) -> int:
    """Microseconds as int (Lyft stores floats such as 1.557858039302e+15)."""
    return int(round(float(value)))


class NuScenesSchemaReader:
    """Frame records from a nuScenes-schema root.

    Layouts (the first whose ``sample.json`` exists is used; ``sample_data.filename`` is resolved
    under the data folder beside the tables):

    - ``{root}/{version}/*.json``, files under ``{root}`` (nuScenes; Lyft Kaggle layout with the
      tables renamed; Lyft files may also be in ``{root}/train_images`` etc., see ``_path``);
    - Lyft only: ``{root}/{version}/{version}/*.json``, files under ``{root}/{version}``
      (mmdetection3d's layout: ``data/lyft/v1.01-train/{v1.01-train, images, lidar, maps}``);
    - Lyft only: ``{root}/train_data/*.json`` (``test_data`` for a test version), files under
      ``{root}`` (Kaggle's folder names, ``train_images`` / ``test_images`` ...).

    Args:
        root: dataset root (see the layouts above).
        version: table folder name, e.g. ``v1.0-trainval``, ``v1.01-train``, ``v1.01-test``.
        lyft: Lyft quirks (layouts, folder names, float timestamps, CAM_FRONT_ZOOMED ignored).
        repair_lidar: mark records so a LiDAR file with a float count that is not a multiple
            of 5 is padded instead of failing (opt-in, for Lyft).
        ego_z_offset: metres added to every ego-frame z (boxes, sensors) so z = 0 is the road.
        cameras: camera channels in output order; None = every camera channel of the dataset
            (minus ignored ones) in canonical order.
        lidar_channel: the LiDAR channel whose key-frame sample_data defines the ego frame.
        require_labels: whether the annotation tables (:data:`LABEL_TABLES`) must exist. None:
            required unless this is a test set (``test`` in ``version``, e.g. ``v1.01-test``); a test
            set without them gives frames without boxes, for inference.
    """

    def __init__(
        self,
        root: str,
        version: str,
        *,
        lyft: bool = False,
        repair_lidar: bool = False,
        ego_z_offset: float = 0.0,
        cameras: Optional[Sequence[str]] = None,
        lidar_channel: str = "LIDAR_TOP",
        require_labels: Optional[bool] = None,
    ) -> None:
        self.root = str(root)
        self.version = version
        self.lyft = lyft
        self.repair_lidar = repair_lidar
        self.ego_z_offset = float(ego_z_offset)
        self.lidar_channel = lidar_channel
        test_set = "test" in version.lower()
        self._kaggle = "test" if test_set else "train"  # Kaggle folder prefix: train_data, train_images, ...
        self.table_dir, self.data_root = self._find_table_dir()
        if require_labels is None:
            require_labels = not test_set
        self.require_labels = bool(require_labels)
        self.tables = {name: self._load_table(name) for name in REQUIRED_TABLES}
        if self.tables["sample_annotation"] and not self.tables["instance"]:
            raise FileNotFoundError(f"{self.table_dir / 'instance.json'} is missing or empty, but sample_annotation.json has rows")
        self._index()
        self.cameras = list(cameras) if cameras else self._default_cameras()
        unknown = [c for c in self.cameras if self._modality.get(c) != "camera"]
        if unknown:
            raise ValueError(f"unknown camera channel(s) {unknown} in {self.table_dir}; available: {self._default_cameras()}")

    # ------------------------------------------------------------------ loading
    def _find_table_dir(self) -> tuple[Path, Path]:
        """(table folder, data folder that ``sample_data.filename`` is relative to) of the first layout found."""
        root = Path(self.root)
        candidates = [(root / self.version, root)]
        if self.lyft:
            candidates += [(root / self.version / self.version, root / self.version),  # mmdetection3d
                           (root / f"{self._kaggle}_data", root)]  # Kaggle's train_data / test_data
        for tables, data in candidates:
            if (tables / "sample.json").is_file():
                return tables, data
        tried = ", ".join(str(t / "sample.json") for t, _ in candidates)
        raise FileNotFoundError(f"nuScenes-schema tables not found: no {tried}")

    def _load_table(self, name: str) -> dict[str, dict]:
        path = self.table_dir / f"{name}.json"
        if not path.is_file():
            if name in LABEL_TABLES and not self.require_labels:
                _LOG.info("%s: no %s table (test set): frames without boxes", self.table_dir, name)
                return {}
            hint = (f" (only a test set, a version named *test*, may lack the annotation tables {list(LABEL_TABLES)})"
                    if name in LABEL_TABLES else "")
            raise FileNotFoundError(f"nuScenes-schema table missing: {path}{hint}")
        try:
            rows = _json_loads(path.read_bytes())
        except ValueError as err:  # json.JSONDecodeError and orjson.JSONDecodeError are ValueErrors
            raise ValueError(f"table {path} is not valid JSON: {err}") from None
        if not isinstance(rows, list):
            raise ValueError(f"table {path} must hold a JSON list of records")
        return {row["token"]: row for row in rows}

    def _index(self) -> None:
        t = self.tables
        self._channel_of_cs = {
            tok: t["sensor"][cs["sensor_token"]]["channel"] for tok, cs in t["calibrated_sensor"].items()
        }
        self._modality = {s["channel"]: s.get("modality", "") for s in t["sensor"].values()}
        cs_rows = list(t["calibrated_sensor"].values())
        cs_T = _poses(cs_rows, "calibrated_sensor")
        self._cs_pose = {r["token"]: cs_T[i] for i, r in enumerate(cs_rows)}
        self._K: dict[str, np.ndarray] = {}  # validated intrinsics per calibrated_sensor token
        self._key_sd: dict[tuple[str, str], dict] = {}
        for sd in t["sample_data"].values():
            if sd.get("is_key_frame", False):
                channel = self._channel_of_cs[sd["calibrated_sensor_token"]]
                self._key_sd[(sd["sample_token"], channel)] = sd
        self._index_ego_poses()
        self._index_annotations()
        self._scene_by_name = {s["name"]: tok for tok, s in t["scene"].items()}

    def _index_ego_poses(self) -> None:
        """Transforms [P, 4, 4] of the ego poses that key-frame sample_data use, computed at once."""
        poses = self.tables["ego_pose"]
        toks = sorted({sd["ego_pose_token"] for sd in self._key_sd.values()})
        missing = [tk for tk in toks if tk not in poses]
        if missing:
            sd = next(sd for sd in self._key_sd.values() if sd["ego_pose_token"] == missing[0])
            raise KeyError(f"sample_data {sd['token']}: ego_pose {missing[0]} is not in {self.table_dir / 'ego_pose.json'}")
        mats = _poses([poses[tk] for tk in toks], "ego_pose")
        self._ego_pose = {tk: mats[i] for i, tk in enumerate(toks)}

    def _index_annotations(self) -> None:
        """Annotation geometry as arrays (global frame) and per-sample row indices."""
        t = self.tables
        rows = list(t["sample_annotation"].values())
        self._ann_rows = rows
        pose = _poses(rows, "sample_annotation")  # [A, 4, 4] box -> global
        self._ann_pose = pose
        sizes = np.asarray([r["size"] for r in rows], dtype=np.float64).reshape(-1, 3)  # (w, l, h)
        self._ann_lwh = sizes[:, [1, 0, 2]]
        self._ann_npts = np.asarray([int(r.get("num_lidar_pts", -1)) for r in rows], dtype=np.int64)
        self._ann_vel = self._annotation_velocities(rows, pose[:, :3, 3])
        per_sample: dict[str, list[int]] = {}
        for i, r in enumerate(rows):
            per_sample.setdefault(r["sample_token"], []).append(i)
        self._anns_of = {k: np.asarray(v, dtype=np.int64) for k, v in per_sample.items()}
        self._category_of_instance = {
            tok: t["category"][inst["category_token"]]["name"] for tok, inst in t["instance"].items()
        }

    def _annotation_velocities(self, rows: list[dict], centres: np.ndarray) -> np.ndarray:
        """Central-difference velocities [A, 3] m/s, global frame, from the neighbouring annotations.

        Like the devkit: NaN without neighbours, or when they are more than 1.5 s apart
        (3 s for a central difference).
        """
        index = {r["token"]: i for i, r in enumerate(rows)}
        ar = np.arange(len(rows))
        prev = np.asarray([index.get(r.get("prev") or "", -1) for r in rows], dtype=np.int64)
        nxt = np.asarray([index.get(r.get("next") or "", -1) for r in rows], dtype=np.int64)
        samples = self.tables["sample"]
        ts = np.asarray([_timestamp(samples[r["sample_token"]]["timestamp"]) * 1e-6 for r in rows], dtype=np.float64)
        first = np.where(prev >= 0, prev, ar)
        last = np.where(nxt >= 0, nxt, ar)
        dt = ts[last] - ts[first] if len(rows) else np.zeros(0)
        limit = np.where((prev >= 0) & (nxt >= 0), 2 * _MAX_VEL_DT, _MAX_VEL_DT)
        ok = (first != last) & (dt > 0) & (dt <= limit)
        vel = np.full((len(rows), 3), np.nan)
        vel[ok] = (centres[last[ok]] - centres[first[ok]]) / dt[ok, None]
        return vel

    def _default_cameras(self) -> list[str]:
        chans = {c for c, m in self._modality.items() if m == "camera" and c not in IGNORED_CHANNELS}
        return [c for c in CAMERA_ORDER if c in chans] + sorted(chans - set(CAMERA_ORDER))

    # ------------------------------------------------------------------ splits
    def split_scenes(self, split: Optional[str]) -> list[str]:
        """Scene tokens of ``split`` (None: all scenes, in table order).

        ``split`` is a scene-list file path, a key of ``{version}/splits.json``, or an official
        nuScenes split name, tried in that order.
        """
        if split is None:
            return list(self.tables["scene"].keys())
        names = self._split_names(split)
        present = [self._scene_by_name[n] for n in names if n in self._scene_by_name]
        if not present:
            raise ValueError(f"split '{split}': none of its {len(names)} scenes is in {self.table_dir}/scene.json")
        if len(present) < len(names):
            _LOG.warning("split '%s': %d of %d scenes are not in %s", split, len(names) - len(present), len(names), self.table_dir)
        return present

    def _split_names(self, split: str) -> list[str]:
        if os.path.isfile(split):
            return read_scene_list(split)
        splits_json = self.table_dir / "splits.json"
        custom: dict[str, list[str]] = {}
        if splits_json.is_file():
            with open(splits_json, encoding="utf-8") as f:
                custom = json.load(f)
            if split in custom:
                return list(custom[split])
        official = official_splits() if not self.lyft else {}
        if split in official:
            return official[split]
        avail = sorted(set(custom) | set(official))
        raise ValueError(
            f"unknown split '{split}' for {self.table_dir}: not a file, and not one of {avail} "
            f"(splits.json: {'present' if splits_json.is_file() else 'absent'})"
        )

    # ------------------------------------------------------------------ frames
    def frames(self, split: Optional[str] = None) -> list[FrameRecord]:
        """One FrameRecord per key frame of the split's scenes, in scene then time order."""
        out: list[FrameRecord] = []
        for scene_tok in self.split_scenes(split):
            scene = self.tables["scene"][scene_tok]
            tok, seen = scene["first_sample_token"], set()
            while tok:
                sample = self.tables["sample"].get(tok)
                if sample is None:
                    raise KeyError(f"scene {scene['name']}: sample token {tok} is not in sample.json")
                if tok in seen:
                    raise ValueError(f"scene {scene['name']}: the sample 'next' links form a cycle at {tok}")
                seen.add(tok)
                out.append(self._frame(sample, scene_tok))
                tok = sample.get("next", "")
        return out

    def _ego2global(self, sd: dict) -> np.ndarray:
        return self._ego_pose[sd["ego_pose_token"]]

    def _sensor2ego(self, sd: dict) -> tuple[np.ndarray, dict]:
        cs = self.tables["calibrated_sensor"][sd["calibrated_sensor_token"]]
        return self._cs_pose[cs["token"]], cs

    def _path(self, filename: str) -> str:
        """``filename`` under the data folder; for Lyft, when absent there, under Kaggle's ``train_*`` (``test_*``)."""
        path = os.path.join(self.data_root, filename)
        if self.lyft and not os.path.exists(path):
            head, _, rest = filename.replace("\\", "/").partition("/")
            if head in _LYFT_FOLDERS:
                alt = os.path.join(self.data_root, f"{self._kaggle}_{head}", rest)
                if os.path.exists(alt):
                    return alt
        return path

    def _frame(self, sample: dict, scene_tok: str) -> FrameRecord:
        stok = sample["token"]
        lidar_sd = self._key_sd.get((stok, self.lidar_channel))
        ref_sd = lidar_sd
        if ref_sd is None and self.cameras:
            ref_sd = self._key_sd.get((stok, self.cameras[0]))
        if ref_sd is None:
            raise KeyError(f"sample {stok}: no key-frame sample_data for {self.lidar_channel} or {self.cameras[:1]}")
        shift = make_transform(np.eye(3), np.array([0.0, 0.0, self.ego_z_offset]))
        ego2global = self._ego2global(ref_sd) @ invert_transform(shift)  # shifted key ego -> global
        global2ego = invert_transform(ego2global)
        cams = [self._camera(stok, ch, global2ego) for ch in self.cameras]
        lidar2ego, lidar_path = np.eye(4), None
        if lidar_sd is not None:
            s2e, _ = self._sensor2ego(lidar_sd)
            lidar2ego = global2ego @ self._ego2global(lidar_sd) @ s2e
            lidar_path = self._path(lidar_sd["filename"])
        boxes, cats, npts, vel, attrs, insts, anns = self._boxes(stok, global2ego)
        return FrameRecord(
            frame_id=stok, scene_id=scene_tok, timestamp=_timestamp(sample["timestamp"]),
            ego2global=ego2global, cameras=cams, lidar_path=lidar_path, lidar2ego=lidar2ego,
            boxes=boxes, categories=cats, num_lidar_pts=npts, velocities=vel, attributes=attrs,
            instance_ids=insts, annotation_ids=anns, prev_id=sample.get("prev") or None,
            next_id=sample.get("next") or None, lidar_repair=self.repair_lidar,
        )

    def _camera(self, stok: str, channel: str, global2ego: np.ndarray) -> CameraRecord:
        sd = self._key_sd.get((stok, channel))
        if sd is None:
            raise KeyError(f"sample {stok}: no key-frame sample_data for camera {channel}")
        s2e, cs = self._sensor2ego(sd)
        K = self._K.get(cs["token"])
        if K is None:
            K = self._K[cs["token"]] = _intrinsics(cs.get("camera_intrinsic"), f"calibrated_sensor {cs['token']} ({channel})")
        return CameraRecord(
            name=channel, image_path=self._path(sd["filename"]), K=K,
            cam2ego=global2ego @ self._ego2global(sd) @ s2e,
            width=int(sd.get("width") or 0), height=int(sd.get("height") or 0),
        )

    def _boxes(self, stok: str, global2ego: np.ndarray):
        """Boxes [M, 7] and per-box fields of one sample, in the (shifted) key-frame ego frame."""
        idx = self._anns_of.get(stok, np.zeros(0, dtype=np.int64))
        T = global2ego @ self._ann_pose[idx]  # [M, 4, 4] box -> ego
        boxes = np.concatenate([T[:, :3, 3], self._ann_lwh[idx], rotmat_to_yaw(T[:, :3, :3])[:, None]], axis=1)  # [M, 7]
        vel = (self._ann_vel[idx] @ global2ego[:3, :3].T)[:, :2]  # [M, 2] ego-frame xy
        anns = [self._ann_rows[i] for i in idx]
        cats = [self._category_of_instance[a["instance_token"]] for a in anns]
        attr_tab = self.tables["attribute"]
        attrs = [attr_tab[a["attribute_tokens"][0]]["name"] if a.get("attribute_tokens") else "" for a in anns]
        return (boxes.reshape(-1, 7), cats, self._ann_npts[idx], vel, attrs,
                [a["instance_token"] for a in anns], [a["token"] for a in anns])
