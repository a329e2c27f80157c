"""One reader for every nuScenes-schema dataset: nuScenes, Lyft Level 5 and the synthetic world.

The JSON tables under ``{root}/{version}/`` are read once into a :class:`~udga.data.formats.nuscenes_index.NuScenesIndex`
(key-frame sample_data, the ego poses they use, annotations as arrays grouped by sample; sweeps and every
other row are dropped as each table is parsed), which an on-disk cache keeps between processes
(:mod:`udga.data.formats.index_cache`, ``index_cache``). Building the frame list is then one linear pass
with the transforms of all frames composed at once. Every sensor is composed exactly into the ego frame of
the key frame: ``sensor -> ego(t_sensor) -> global -> ego(t_key)``, where ``t_key`` is the timestamp of the
key-frame LIDAR_TOP sample_data (the nuScenes convention), or of the first camera when the dataset has no LiDAR.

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

from udga.data.formats.index_cache import cache_folder, load_entry, store_entry, table_key
from udga.data.formats.nuscenes_index import INDEX_FORMAT, NuScenesIndex, build_index
from udga.data.formats.splits_io import read_scene_list
from udga.data.records import CameraRecord, FrameRecord
from udga.geometry import invert_transform, make_transform, rotmat_to_yaw
from udga.utils import get_logger

__all__ = ["NuScenesSchemaReader", "CAMERA_ORDER", "IGNORED_CHANNELS", "REQUIRED_TABLES", "LABEL_TABLES", "official_splits",
           "find_table_dir"]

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
_SPLITS_FILE = Path(__file__).with_name("nuscenes_splits.json")
_BOX_CHUNK = 1 << 16  # annotations transformed per batch by frames()


def official_splits() -> dict[str, list[str]]:
    """The official nuScenes scene lists (train, val, test, mini_train, mini_val, ...)."""
    with open(_SPLITS_FILE, encoding="utf-8") as f:
        return json.load(f)


def _intrinsics(value: Any, what: str) -> np.ndarray:
    K = np.asarray(value, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"{what}: camera_intrinsic must be 3x3, got shape {K.shape}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"{what}: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not all(abs(x - y) <= 1e-8 + 1e-5 * abs(y) for x, y in zip(K[2].tolist(), (0.0, 0.0, 1.0))):  # np.allclose, per value
        raise ValueError(f"{what}: the last row of camera_intrinsic must be (0, 0, 1), got {K[2].tolist()}")
    return K


def _kaggle_prefix(version: str) -> str:
    return "test" if "test" in version.lower() else "train"


def find_table_dir(root: str, version: str, lyft: bool = False) -> tuple[Path, Path]:
    """(table folder, data folder that ``sample_data.filename`` is relative to) of the first layout found
    (see :class:`NuScenesSchemaReader`). Raises FileNotFoundError naming every ``sample.json`` tried."""
    base = Path(root)
    candidates = [(base / version, base)]
    if lyft:
        kaggle = _kaggle_prefix(version)
        candidates += [(base / version / version, base / version),  # mmdetection3d
                       (base / f"{kaggle}_data", base)]  # Kaggle's train_data / test_data
    for tables, data in candidates:
        if (tables / "sample.json").is_file():
            return tables, data
    tried = ", ".join(str(t / "sample.json") for t, _ in candidates)
    raise FileNotFoundError(f"nuScenes-schema tables not found: no {tried}")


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
        index_cache: the frame-index cache folder (``data.index_cache``): empty = the default
            (:func:`udga.data.formats.index_cache.cache_folder`), ``off`` = none.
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
        index_cache: str = "",
    ) -> None:
        self.root = str(root)
        self.version = version
        self.lyft = lyft
        self.repair_lidar = repair_lidar
        self.ego_z_offset = float(ego_z_offset)
        self.lidar_channel = lidar_channel
        self._kaggle = _kaggle_prefix(version)  # Kaggle folder prefix: train_data, train_images, ...
        self.table_dir, self.data_root = find_table_dir(self.root, version, lyft)
        self._data_root = str(self.data_root)
        self._data_prefix = self._data_root if self._data_root.endswith("/") else self._data_root + "/"
        self.require_labels = bool(not ("test" in version.lower()) if require_labels is None else require_labels)
        self._check_tables()
        self.index = self._load_index(index_cache)
        ix = self.index
        self._scene_row = {tok: i for i, tok in enumerate(ix.scene_token)}
        self._scene_by_name = {name: tok for tok, name in zip(ix.scene_token, ix.scene_name)}
        self._sample_row = {tok: i for i, tok in enumerate(ix.sample_token)}
        self._col = {c: i for i, c in enumerate(ix.channels)}
        self._modality = ix.modality
        self._K: dict[int, np.ndarray] = {}  # validated intrinsics per calibrated_sensor row
        self.cameras = list(cameras) if cameras else self._default_cameras()
        unknown = [c for c in self.cameras if self._modality.get(c) != "camera"]
        if unknown:
            raise ValueError(f"unknown camera channel(s) {unknown} in {self.table_dir}; available: {self._default_cameras()}")

    # ------------------------------------------------------------------ loading
    def _check_tables(self) -> None:
        """Every table of :data:`REQUIRED_TABLES` exists (the label tables only when ``require_labels``)."""
        for name in REQUIRED_TABLES:
            path = self.table_dir / f"{name}.json"
            if path.is_file():
                continue
            if name in LABEL_TABLES and not self.require_labels:
                _LOG.info("%s: no %s table (test set): frames without boxes", self.table_dir, name)
                continue
            hint = (f" (only a test set, a version named *test*, may lack the annotation tables {list(LABEL_TABLES)})"
                    if name in LABEL_TABLES else "")
            raise FileNotFoundError(f"nuScenes-schema table missing: {path}{hint}")

    def _load_index(self, setting: str) -> NuScenesIndex:
        """The index from the cache when its entry is current, else built from the tables (and cached)."""
        folder = cache_folder(setting)
        key = table_key(self.table_dir, REQUIRED_TABLES, INDEX_FORMAT)
        arrays = load_entry(folder, self.table_dir, key)
        if arrays is not None:
            try:
                return NuScenesIndex.from_arrays(arrays)
            except (ValueError, TypeError, KeyError) as err:
                _LOG.warning("frame index cache of %s is corrupt (%s): rebuilding it", self.table_dir, err)
        index = build_index(self.table_dir)
        if table_key(self.table_dir, REQUIRED_TABLES, INDEX_FORMAT) == key:  # not changed while read
            store_entry(folder, self.table_dir, key, index.to_arrays())
        return index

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
            return list(self.index.scene_token)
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
        rows, scenes = self._walk(self.split_scenes(split))
        if not rows:
            return []
        ix = self.index
        rows_a = np.asarray(rows, dtype=np.int64)
        ref, lidar, cams = self._sample_data(rows_a)
        shift = make_transform(np.eye(3), np.array([0.0, 0.0, self.ego_z_offset]))
        ego2global = ix.ego_pose[ix.sd_ego[ref]] @ invert_transform(shift)  # [F, 4, 4] shifted key ego -> global
        global2ego = invert_transform(ego2global)
        cam2ego = (global2ego[:, None] @ ix.ego_pose[ix.sd_ego[cams]]) @ ix.cs_pose[ix.sd_cs[cams]]  # [F, N, 4, 4]
        has_lidar = lidar >= 0
        lidar2ego = np.broadcast_to(np.eye(4), ego2global.shape).copy()
        lr = lidar[has_lidar]
        lidar2ego[has_lidar] = (global2ego[has_lidar] @ ix.ego_pose[ix.sd_ego[lr]]) @ ix.cs_pose[ix.sd_cs[lr]]
        boxes, vel, ann, off = self._boxes(rows_a, global2ego)
        cameras = self._cameras(cams, cam2ego)
        lidar_paths = self._paths(np.maximum(lidar, 0).tolist())
        lidar_paths = [p if k >= 0 else None for p, k in zip(lidar_paths, lidar.tolist())]
        offs, stamps = off.tolist(), ix.sample_timestamp[rows_a].tolist()
        out = []
        for f, (n, scene) in enumerate(zip(rows, scenes)):
            a, b = offs[f], offs[f + 1]
            out.append(FrameRecord(
                frame_id=ix.sample_token[n], scene_id=scene, timestamp=stamps[f], ego2global=ego2global[f],
                cameras=cameras[f], lidar_path=lidar_paths[f],
                lidar2ego=lidar2ego[f], boxes=boxes[a:b], categories=ann["category"][a:b], num_lidar_pts=ann["npts"][a:b],
                velocities=vel[a:b], attributes=ann["attribute"][a:b], instance_ids=ann["instance"][a:b],
                annotation_ids=ann["token"][a:b], prev_id=ix.sample_prev[n] or None, next_id=ix.sample_next[n] or None,
                lidar_repair=self.repair_lidar,
            ))
        return out

    def _walk(self, scene_tokens: Sequence[str]) -> tuple[list[int], list[str]]:
        """Sample rows of the scenes in scene then time order (following ``next``), and each one's scene token."""
        ix, rows, scenes = self.index, [], []
        for scene_tok in scene_tokens:
            s = self._scene_row[scene_tok]
            tok, seen = ix.scene_first[s], set()
            while tok:
                n = self._sample_row.get(tok)
                if n is None:
                    raise KeyError(f"scene {ix.scene_name[s]}: sample token {tok} is not in sample.json")
                if tok in seen:
                    raise ValueError(f"scene {ix.scene_name[s]}: the sample 'next' links form a cycle at {tok}")
                seen.add(tok)
                rows.append(n)
                scenes.append(scene_tok)
                tok = ix.sample_next[n]
        return rows, scenes

    def _sample_data(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Key-frame sample_data rows of each frame: the reference [F] (LiDAR, else the first camera), the LiDAR [F]
        (-1 where none) and the cameras [F, N]; a frame without them is an error naming its sample."""
        none = np.full(len(rows), -1, dtype=np.int64)

        def column(channel: str) -> np.ndarray:
            c = self._col.get(channel)
            return none if c is None else self.index.key_sd[rows, c]
        lidar = column(self.lidar_channel)
        cams = np.stack([column(ch) for ch in self.cameras], axis=1) if self.cameras else np.zeros((len(rows), 0), np.int64)
        ref = np.where(lidar >= 0, lidar, cams[:, 0] if self.cameras else none)
        bad = np.nonzero((ref < 0) | (cams < 0).any(axis=1))[0]
        if bad.size:
            f = int(bad[0])
            stok = self.index.sample_token[rows[f]]
            if ref[f] < 0:
                raise KeyError(f"sample {stok}: no key-frame sample_data for {self.lidar_channel} or {self.cameras[:1]}")
            ch = self.cameras[int(np.argmax(cams[f] < 0))]
            raise KeyError(f"sample {stok}: no key-frame sample_data for camera {ch}")
        return ref, lidar, cams

    def _cameras(self, sd_rows: np.ndarray, cam2ego: np.ndarray) -> list[list[CameraRecord]]:
        """The camera records of every frame: key-frame sample_data rows [F, N], cam2ego [F, N, 4, 4]."""
        ix = self.index
        cs_rows, sizes = ix.sd_cs[sd_rows].tolist(), ix.sd_size[sd_rows].tolist()
        for cs, channel in {c: ch for frame in cs_rows for c, ch in zip(frame, self.cameras)}.items():
            if cs not in self._K:
                self._K[cs] = _intrinsics(ix.cs_intrinsic[cs], f"calibrated_sensor {ix.cs_token[cs]} ({channel})")
        K, names, n = self._K, self.cameras, len(self.cameras)
        paths = self._paths(sd_rows.ravel().tolist())
        return [[CameraRecord(name=ch, image_path=p, K=K[c], cam2ego=c2e, width=w, height=h)
                 for ch, p, c, c2e, (w, h) in zip(names, paths[f * n:(f + 1) * n], cs, frame_c2e, size)]
                for f, (cs, frame_c2e, size) in enumerate(zip(cs_rows, cam2ego, sizes))]

    def _paths(self, sd_rows: Sequence[int]) -> list[str]:
        """:meth:`_path` of the files of key-frame sample_data rows (the plain join at once where it applies)."""
        names = self.index.sd_filename
        if self.lyft or os.sep != "/" or not self._data_root:
            return [self._path(names[k]) for k in sd_rows]
        prefix = self._data_prefix
        return [names[k] if names[k].startswith("/") else prefix + names[k] for k in sd_rows]

    def _path(self, filename: str) -> str:
        """``filename`` under the data folder; for Lyft, when absent there, under Kaggle's ``train_*`` (``test_*``)."""
        path = os.path.join(self._data_root, filename)
        if self.lyft and not os.path.exists(path):
            head, _, rest = filename.replace("\\", "/").partition("/")
            if head in _LYFT_FOLDERS:
                alt = os.path.join(self._data_root, f"{self._kaggle}_{head}", rest)
                if os.path.exists(alt):
                    return alt
        return path

    def _boxes(self, rows: np.ndarray, global2ego: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, list], np.ndarray]:
        """Boxes [M, 7] and velocities [M, 2] (ego-frame xy) of every frame's annotations in the (shifted) key-frame
        ego frame, their per-box fields, and the offsets [F + 1]: frame f's boxes are rows off[f]:off[f + 1]."""
        ix = self.index
        start, end = ix.ann_start[rows], ix.ann_start[rows + 1]
        counts = end - start
        off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        idx = np.repeat(start - off[:-1], counts) + np.arange(off[-1])  # [M] annotation rows, frame by frame
        frame = np.repeat(np.arange(len(rows)), counts)
        boxes = np.zeros((len(idx), 7))
        for a in range(0, len(idx), _BOX_CHUNK):  # [chunk, 4, 4] box -> ego at a time: a bounded temporary
            part = slice(a, a + _BOX_CHUNK)
            T = global2ego[frame[part]] @ ix.ann_pose[idx[part]]
            boxes[part] = np.concatenate([T[:, :3, 3], ix.ann_lwh[idx[part]], rotmat_to_yaw(T[:, :3, :3])[:, None]], axis=1)
        vel = np.concatenate([ix.ann_vel[idx[off[f]:off[f + 1]]] @ global2ego[f, :3, :3].T for f in range(len(rows))])[:, :2]
        pick = idx.tolist()
        names = self._names()
        ann = {"category": [names["category"][i] for i in pick], "attribute": [names["attribute"][i] for i in pick],
               "instance": [names["instance"][i] for i in pick], "token": [ix.ann_token[i] for i in pick],
               "npts": ix.ann_npts[idx]}
        return boxes, vel, ann, off

    def _names(self) -> dict[str, list[str]]:
        """Per annotation row: category and attribute name, instance token (computed once)."""
        if not hasattr(self, "_ann_names"):
            ix = self.index
            self._ann_names = {
                "category": [ix.category_name[c] for c in ix.ann_category.tolist()],
                "attribute": [ix.attribute_name[c] for c in ix.ann_attribute.tolist()],
                "instance": [ix.instance_token[c] for c in ix.ann_instance.tolist()]}
        return self._ann_names
