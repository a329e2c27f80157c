"""The part of a nuScenes-schema root that frame records are made of, as columns (:class:`NuScenesIndex`).

:func:`build_index` reads the ten tables block by block (:func:`udga.data.formats.json_tables.read_table`) and
keeps only what ``NuScenesSchemaReader.frames()`` uses: key-frame sample_data (about 15 % of nuScenes'
sample_data rows; sweeps are dropped as each block is parsed), the ego poses those use (as [P, 4, 4]
transforms), calibrated sensors, scenes, samples and the annotations' geometry with their names. The index
is plain arrays and JSON-able lists, so it is also what the on-disk cache stores
(:mod:`udga.data.formats.index_cache`): :meth:`NuScenesIndex.to_arrays` / :meth:`NuScenesIndex.from_arrays`.

Frames: transforms are float64; ``sensor -> ego`` (calibrated_sensor), ``ego -> global`` (ego_pose),
``box -> global`` (sample_annotation), quaternions (w, x, y, z).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from udga.data.formats.json_tables import orjson_module, read_table, token_in, unless_false
from udga.geometry import make_transform, normalize_quaternion, quat_to_rotmat

__all__ = ["NuScenesIndex", "build_index", "poses", "timestamp", "INDEX_FORMAT", "MAX_VEL_DT"]

INDEX_FORMAT = 1  # bump when the index's fields or their meaning change (older cache files are then rebuilt)
MAX_VEL_DT = 1.5  # s; like the devkit, no velocity from annotations further apart than this


def timestamp(value: Any) -> int:
    """Microseconds as int (Lyft stores floats such as 1.557858039302e+15)."""
    return int(round(float(value)))


def poses(rows: Sequence[dict], what: str) -> np.ndarray:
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


@dataclass
class NuScenesIndex:
    """What frame records are made of. ``S`` scenes, ``N`` samples, ``K`` key-frame sample_data, ``P`` ego
    poses, ``C`` calibrated sensors, ``A`` annotations (grouped by sample, table order within a sample)."""

    modality: dict[str, str]  # sensor channel -> modality (camera, lidar, radar)
    channels: list[str]  # the columns of key_sd
    cs_channel: list[str]  # [C] channel of each calibrated sensor
    cs_token: list[str]  # [C]
    cs_pose: np.ndarray  # [C, 4, 4] sensor -> ego
    cs_intrinsic: list  # [C] camera_intrinsic as stored (checked when a camera uses it)
    scene_token: list[str]  # [S]
    scene_name: list[str]  # [S]
    scene_first: list[str]  # [S] first sample token
    sample_token: list[str]  # [N]
    sample_timestamp: np.ndarray  # [N] int64 microseconds
    sample_prev: list[str]  # [N] '' at a scene's first sample
    sample_next: list[str]  # [N] '' at a scene's last sample
    key_sd: np.ndarray  # [N, len(channels)] int64 row of the key-frame sample_data, -1 where none
    sd_filename: list[str]  # [K] relative to the data folder
    sd_ego: np.ndarray  # [K] int64 row of ego_pose
    sd_cs: np.ndarray  # [K] int64 row of the calibrated sensor
    sd_size: np.ndarray  # [K, 2] int64 (width, height), 0 where unknown
    ego_pose: np.ndarray  # [P, 4, 4] ego -> global
    ann_start: np.ndarray  # [N + 1] int64: sample n's annotations are rows ann_start[n]:ann_start[n + 1]
    ann_pose: np.ndarray  # [A, 4, 4] box -> global (geometric centre)
    ann_lwh: np.ndarray  # [A, 3] (l, w, h) metres
    ann_npts: np.ndarray  # [A] int64 LiDAR points in the box, -1 where unknown
    ann_vel: np.ndarray  # [A, 3] m/s, global frame, NaN where unknown
    ann_token: list[str]  # [A]
    ann_instance: np.ndarray  # [A] int64 into instance_token
    instance_token: list[str]  # the instances the annotations use
    ann_category: np.ndarray  # [A] int64 into category_name
    category_name: list[str]
    ann_attribute: np.ndarray  # [A] int64 into attribute_name ('' where the annotation has none)
    attribute_name: list[str]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Every field as an array (lists and dicts as their JSON bytes, uint8) for ``np.savez``."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v if isinstance(v, np.ndarray) else np.frombuffer(orjson_module().dumps(v), dtype=np.uint8)
        return out

    @classmethod
    def from_arrays(cls, arrays: Any) -> "NuScenesIndex":
        """The inverse of :meth:`to_arrays`; ``arrays`` is a mapping (e.g. an ``np.load`` file).

        Raises:
            ValueError: a field is missing or of the wrong kind, or the columns disagree in length.
        """
        kw = {}
        for f in dataclasses.fields(cls):
            if f.name not in arrays:
                raise ValueError(f"index field {f.name} is missing")
            v = np.asarray(arrays[f.name])
            kw[f.name] = v if f.type == "np.ndarray" else orjson_module().loads(v.tobytes())
        index = cls(**kw)
        index.check()
        return index

    def check(self) -> None:
        """Raise ValueError when the columns disagree (lengths, index ranges)."""
        N, K, A = len(self.sample_token), len(self.sd_filename), len(self.ann_token)
        shapes = {"key_sd": (N, len(self.channels)), "sample_timestamp": (N,), "ann_start": (N + 1,), "sd_ego": (K,),
                  "sd_cs": (K,), "sd_size": (K, 2), "ann_pose": (A, 4, 4), "ann_lwh": (A, 3), "ann_npts": (A,),
                  "ann_vel": (A, 3), "ann_instance": (A,), "ann_category": (A,), "ann_attribute": (A,),
                  "cs_pose": (len(self.cs_token), 4, 4)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"index field {name} has shape {getattr(self, name).shape}, expected {shape}")
        ranges = {"key_sd": K, "sd_ego": len(self.ego_pose), "sd_cs": len(self.cs_token), "ann_instance": len(self.instance_token),
                  "ann_category": len(self.category_name), "ann_attribute": len(self.attribute_name)}
        for name, n in ranges.items():
            v = getattr(self, name)
            if v.size and (v.min() < (-1 if name == "key_sd" else 0) or v.max() >= n):
                raise ValueError(f"index field {name} points outside its table of {n} rows")
        if A and (self.ann_start[0] != 0 or self.ann_start[-1] != A or np.any(np.diff(self.ann_start) < 0)):
            raise ValueError("index field ann_start is not a monotone partition of the annotations")


def _codes(values: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """Strings -> (codes [n] int64, the distinct strings in first-seen order)."""
    vocab = {v: i for i, v in enumerate(dict.fromkeys(values))}
    return np.fromiter(map(vocab.__getitem__, values), dtype=np.int64, count=len(values)), list(vocab)


def _whole(table_dir: Path, name: str) -> list[dict]:
    return [r for part in read_table(table_dir / f"{name}.json", lambda rows: rows) for r in part]


def _key_frames(table_dir: Path) -> list[tuple]:
    """Key-frame sample_data as (sample, calibrated sensor, ego pose, filename, width, height, token), table order."""
    def keep(rows: list[dict]) -> list[tuple]:
        return [(r["sample_token"], r["calibrated_sensor_token"], r["ego_pose_token"], r["filename"],
                 int(r.get("width") or 0), int(r.get("height") or 0), r["token"]) for r in rows if r.get("is_key_frame", False)]
    return [r for part in read_table(table_dir / "sample_data.json", keep, select=unless_false("is_key_frame")) for r in part]


def _ego_poses(table_dir: Path, key: list[tuple]) -> tuple[dict[str, int], np.ndarray]:
    """{token: row} and transforms [P, 4, 4] of the ego poses that key-frame sample_data use (others dropped)."""
    needed = {k[2] for k in key}

    def keep(rows: list[dict]) -> tuple[list[str], np.ndarray]:
        rows = [r for r in rows if r["token"] in needed]
        return [r["token"] for r in rows], poses(rows, "ego_pose")
    parts = read_table(table_dir / "ego_pose.json", keep, select=token_in(needed))
    toks = [t for p in parts for t in p[0]]
    row = {t: i for i, t in enumerate(toks)}
    missing = sorted(needed - row.keys())
    if missing:
        sd = next(k for k in key if k[2] == missing[0])
        raise KeyError(f"sample_data {sd[6]}: ego_pose {missing[0]} is not in {table_dir / 'ego_pose.json'}")
    return row, np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 4, 4))


def _annotation_parts(table_dir: Path, sample_row: dict[str, int], instance: dict[str, tuple[str, str]],
                      attribute: dict[str, str]) -> dict[str, Any]:
    """The annotation columns in table order (rows of ``sample_annotation.json``; empty when it is absent).

    ``instance``: token -> (the same token, its category name); ``attribute``: token -> name. Each block keeps only
    compact columns: sample rows, instance tokens and names shared with those tables, links inside the block
    shared with its tokens."""
    path = table_dir / "sample_annotation.json"

    def keep(rows: list[dict]) -> dict[str, Any]:
        if rows and not instance:
            raise FileNotFoundError(f"{table_dir / 'instance.json'} is missing or empty, but sample_annotation.json has rows")
        tokens, samples, insts = (list(map(itemgetter(k), rows)) for k in ("token", "sample_token", "instance_token"))
        own = dict(zip(tokens, tokens))  # a link to a row of this block shares its token's string
        missing = next((i for i, t in enumerate(samples) if t not in sample_row), None)
        if missing is not None:
            raise KeyError(f"sample_annotation {tokens[missing]}: sample {samples[missing]} is not in {table_dir / 'sample.json'}")
        inst = list(map(instance.__getitem__, insts))
        prev = [r.get("prev") or "" for r in rows]
        nxt = [r.get("next") or "" for r in rows]
        return {"token": list(own) if len(own) == len(rows) else tokens,
                "sample": np.fromiter(map(sample_row.__getitem__, samples), dtype=np.int64, count=len(rows)),
                "instance": [i[0] for i in inst], "category": [i[1] for i in inst],
                "attribute": [attribute[r["attribute_tokens"][0]] if r.get("attribute_tokens") else "" for r in rows],
                "prev": [own.get(t, t) for t in prev], "next": [own.get(t, t) for t in nxt],
                "npts": np.asarray([int(r.get("num_lidar_pts", -1)) for r in rows], dtype=np.int64),
                "size": np.asarray([r["size"] for r in rows], dtype=np.float64).reshape(-1, 3), "pose": poses(rows, "sample_annotation")}
    parts = read_table(path, keep) if path.is_file() else []
    out: dict[str, Any] = {k: [v for p in parts for v in p[k]] for k in ("token", "instance", "category", "attribute", "prev", "next")}
    for k, shape in (("sample", (0,)), ("npts", (0,)), ("size", (0, 3)), ("pose", (0, 4, 4))):
        out[k] = np.concatenate([p[k] for p in parts]) if parts else np.zeros(shape, dtype=np.int64 if len(shape) == 1 else np.float64)
    return out


def _velocities(ann: dict[str, Any], ts: np.ndarray) -> np.ndarray:
    """Central-difference velocities [A, 3] m/s, global frame, from the neighbouring annotations.

    Like the devkit: NaN without neighbours, or when they are more than 1.5 s apart (3 s for a
    central difference). ``ts``: [A] seconds of each annotation's sample.
    """
    row = {t: i for i, t in enumerate(ann["token"])}
    n = len(ann["token"])
    ar = np.arange(n)
    row[""] = -1  # no link (a token "" is no annotation)
    prev = np.fromiter((row.get(t, -1) for t in ann["prev"]), dtype=np.int64, count=n)
    nxt = np.fromiter((row.get(t, -1) for t in ann["next"]), dtype=np.int64, count=n)
    centres = ann["pose"][:, :3, 3]
    first = np.where(prev >= 0, prev, ar)
    last = np.where(nxt >= 0, nxt, ar)
    dt = ts[last] - ts[first] if n else np.zeros(0)
    limit = np.where((prev >= 0) & (nxt >= 0), 2 * MAX_VEL_DT, MAX_VEL_DT)
    ok = (first != last) & (dt > 0) & (dt <= limit)
    vel = np.full((n, 3), np.nan)
    vel[ok] = (centres[last[ok]] - centres[first[ok]]) / dt[ok, None]
    return vel


def _annotations(table_dir: Path, sample_row: dict[str, int], sample_ts: np.ndarray, names: Callable[[str], dict[str, str]]) -> dict[str, Any]:
    """The index's ``ann_*`` fields (grouped by sample), ``names(table)``: token -> name of a small table."""
    labelled = (table_dir / "sample_annotation.json").is_file()
    category = names("category")
    instance = {r["token"]: (r["token"], category[r["category_token"]])
                for r in (_whole(table_dir, "instance") if labelled and (table_dir / "instance.json").is_file() else [])}
    ann = _annotation_parts(table_dir, sample_row, instance, names("attribute"))
    sample = ann["sample"]
    vel = _velocities(ann, sample_ts[sample] * 1e-6 if len(sample) else np.zeros(0))
    order = np.argsort(sample, kind="stable")  # by sample, table order within a sample
    pick = order.tolist()
    inst_codes, inst_tokens = _codes([ann["instance"][i] for i in pick])
    cat_codes, cat_names = _codes([ann["category"][i] for i in pick])
    attr_codes, attr_names = _codes([ann["attribute"][i] for i in pick])
    return {"ann_start": np.concatenate([[0], np.cumsum(np.bincount(sample, minlength=len(sample_ts)))]).astype(np.int64),
            "ann_pose": ann["pose"][order], "ann_lwh": ann["size"][order][:, [1, 0, 2]],
            "ann_npts": ann["npts"][order], "ann_vel": vel[order],
            "ann_token": [ann["token"][i] for i in pick], "ann_instance": inst_codes, "instance_token": inst_tokens,
            "ann_category": cat_codes, "category_name": cat_names, "ann_attribute": attr_codes, "attribute_name": attr_names}


def build_index(table_dir: Path) -> NuScenesIndex:
    """Read the tables of ``table_dir`` into a :class:`NuScenesIndex` (a missing annotation table: no annotations).

    Raises:
        ValueError / KeyError: a malformed table (naming the table and the row's token), a dangling token.
    """
    sensors = _whole(table_dir, "sensor")
    channel_of_sensor = {s["token"]: s["channel"] for s in sensors}
    cs_rows = _whole(table_dir, "calibrated_sensor")
    cs_row = {r["token"]: i for i, r in enumerate(cs_rows)}
    cs_channel = [channel_of_sensor[cs["sensor_token"]] for cs in cs_rows]
    scenes, samples = _whole(table_dir, "scene"), _whole(table_dir, "sample")
    sample_row = {s["token"]: i for i, s in enumerate(samples)}
    key = _key_frames(table_dir)
    channels = list(dict.fromkeys(cs_channel))
    key_sd = np.full((len(samples), len(channels)), -1, dtype=np.int64)
    col = {c: i for i, c in enumerate(channels)}
    for k, sd in enumerate(key):
        n = sample_row.get(sd[0])
        if n is not None:  # a later row of the same (sample, channel) wins
            key_sd[n, col[cs_channel[cs_row[sd[1]]]]] = k
    ego_row, ego = _ego_poses(table_dir, key)
    sample_ts = np.asarray([timestamp(s["timestamp"]) for s in samples], dtype=np.int64)

    def names(table: str) -> dict[str, str]:
        path = table_dir / f"{table}.json"
        return {r["token"]: r["name"] for r in _whole(table_dir, table)} if path.is_file() else {}
    return NuScenesIndex(
        modality={s["channel"]: s.get("modality", "") for s in sensors}, channels=channels, cs_channel=cs_channel,
        cs_token=[r["token"] for r in cs_rows], cs_pose=poses(cs_rows, "calibrated_sensor"),
        cs_intrinsic=[r.get("camera_intrinsic") for r in cs_rows],
        scene_token=[s["token"] for s in scenes], scene_name=[s["name"] for s in scenes],
        scene_first=[s["first_sample_token"] for s in scenes], sample_token=[s["token"] for s in samples],
        sample_timestamp=sample_ts, sample_prev=[s.get("prev") or "" for s in samples],
        sample_next=[s.get("next") or "" for s in samples], key_sd=key_sd, sd_filename=[k[3] for k in key],
        sd_ego=np.asarray([ego_row[k[2]] for k in key], dtype=np.int64),
        sd_cs=np.asarray([cs_row[k[1]] for k in key], dtype=np.int64),
        sd_size=np.asarray([(k[4], k[5]) for k in key], dtype=np.int64).reshape(-1, 2), ego_pose=ego,
        **_annotations(table_dir, sample_row, sample_ts, names),
    )
