"""Speed of the nuScenes-schema reader on nuScenes-sized tables (a benchmark, not a test).

``write_large_tables`` writes the 13 tables of a schema-valid nuScenes root (no data files) that the
devkit's ``NuScenes(...)`` loads too: ``num_samples`` key frames in scenes of ``samples_per_scene``, one
calibrated sensor per channel and scene, 6 cameras + LIDAR_TOP (+ 5 radars with ``radars``), every
sample_data with its own ego pose, and with ``sweeps`` the non-key-frame sample_data of nuScenes' rates
(5 per camera, 9 LiDAR, about 5.2 per radar between two key frames: 77 sample_data per sample, as
v1.0-trainval's 2,631,083 for 34,149 samples). Annotations follow instances along their scene (tracks
with prev / next), and the devkit's 4 map masks as 1x1 PNGs under ``maps/``. The tables are formatted as nuScenes ships them (JSON, ``indent=0``).

``write_trainval_fraction`` writes such a root at a fraction of v1.0-trainval's row counts
(:data:`TRAINVAL_ROWS`); ``benchmark_reader()`` times loading and ``frames()`` on key-frame-only tables.
The metadata-scale case (cold / warm cache, the devkit, peak memory) is :mod:`udga.benchmarks.index`.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from typing import IO, Optional

import cv2
import numpy as np

from udga.data.formats.nuscenes import NuScenesSchemaReader

__all__ = ["TRAINVAL_ROWS", "write_large_tables", "write_trainval_fraction", "benchmark_reader"]

_CAMERAS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")
_RADARS = ("RADAR_FRONT", "RADAR_FRONT_LEFT", "RADAR_FRONT_RIGHT", "RADAR_BACK_LEFT", "RADAR_BACK_RIGHT")
# sweeps between two key frames per channel (cameras 12 Hz, LiDAR 20 Hz, radars ~13 Hz; one radar one more)
_SWEEPS = {**{c: 5 for c in _CAMERAS}, "LIDAR_TOP": 9, **{r: 5 for r in _RADARS}, "RADAR_BACK_RIGHT": 6}
TRAINVAL_ROWS = {"scene": 850, "sample": 34149, "sample_annotation": 1166187, "instance": 64386, "log": 68,
                 "sample_data": 2631083, "ego_pose": 2631083, "calibrated_sensor": 10200}  # nuScenes v1.0-trainval
_CATEGORIES = (
    "animal", "human.pedestrian.adult", "human.pedestrian.child", "human.pedestrian.construction_worker",
    "human.pedestrian.personal_mobility", "human.pedestrian.police_officer", "human.pedestrian.stroller",
    "human.pedestrian.wheelchair", "movable_object.barrier", "movable_object.debris", "movable_object.pushable_pullable",
    "movable_object.trafficcone", "static_object.bicycle_rack", "vehicle.bicycle", "vehicle.bus.bendy", "vehicle.bus.rigid",
    "vehicle.car", "vehicle.construction", "vehicle.emergency.ambulance", "vehicle.emergency.police", "vehicle.motorcycle",
    "vehicle.trailer", "vehicle.truck",
)
_ATTRIBUTES = ("vehicle.moving", "vehicle.stopped", "vehicle.parked", "cycle.with_rider", "cycle.without_rider",
               "pedestrian.sitting_lying_down", "pedestrian.standing", "pedestrian.moving")
_TABLES = ("attribute", "calibrated_sensor", "category", "ego_pose", "instance", "log", "map", "sample",
           "sample_annotation", "sample_data", "scene", "sensor", "visibility")
_K = [[1266.417203046554, 0.0, 816.2670197447984], [0.0, 1266.417203046554, 491.50706579294757], [0.0, 0.0, 1.0]]
_INDENT = re.compile(rb"\n +")


def _quats(rng: np.random.Generator, n: int) -> list[list[float]]:
    yaw = rng.uniform(-np.pi, np.pi, n)
    return np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], -1).round(8).tolist()


class _TableWriter:
    """The 13 JSON tables written row batch by row batch (``[`` ... ``]``, ``indent=0`` like nuScenes)."""

    def __init__(self, table_dir: str) -> None:
        import orjson

        self._dumps = lambda rows: _INDENT.sub(b"\n", orjson.dumps(rows, option=orjson.OPT_INDENT_2))
        os.makedirs(table_dir, exist_ok=True)
        self.table_dir = table_dir
        self.files: dict[str, IO[bytes]] = {t: open(os.path.join(table_dir, f"{t}.json"), "wb") for t in _TABLES}
        self.started = {t: False for t in _TABLES}

    def write(self, table: str, rows: list[dict]) -> None:
        if not rows:
            return
        body = self._dumps(rows)[1:-1].strip(b"\n")  # the rows without the brackets
        self.files[table].write((b",\n" if self.started[table] else b"[\n") + body)
        self.started[table] = True

    def close(self) -> None:
        for t, f in self.files.items():
            f.write(b"\n]\n" if self.started[t] else b"[]\n")
            f.close()


class _Tokens:
    """32-hex-digit tokens like nuScenes', drawn from ``rng``."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, n: int) -> list[str]:
        text = self.rng.bytes(16 * n).hex()
        return [text[32 * i:32 * i + 32] for i in range(n)]


def _static_tables(w: _TableWriter, new: _Tokens, n_logs: int, channels: tuple[str, ...]) -> dict[str, list[str]]:
    """category, attribute, visibility, sensor, log and map rows; their tokens by table."""
    toks = {t: new(n) for t, n in (("category", len(_CATEGORIES)), ("attribute", len(_ATTRIBUTES)), ("sensor", len(channels)),
                                   ("log", n_logs), ("map", 4))}
    toks["visibility"] = ["1", "2", "3", "4"]
    w.write("category", [{"token": t, "name": n, "description": ""} for t, n in zip(toks["category"], _CATEGORIES)])
    w.write("attribute", [{"token": t, "name": n, "description": ""} for t, n in zip(toks["attribute"], _ATTRIBUTES)])
    w.write("visibility", [{"token": t, "level": f"v{t}", "description": ""} for t in toks["visibility"]])
    w.write("sensor", [{"token": t, "channel": c, "modality": "camera" if c.startswith("CAM") else c.split("_")[0].lower()}
                       for t, c in zip(toks["sensor"], channels)])
    w.write("log", [{"token": t, "logfile": f"n015-2018-07-{i:04d}", "vehicle": "n015", "date_captured": "2018-07-24",
                     "location": "singapore-onenorth"} for i, t in enumerate(toks["log"])])
    w.write("map", [{"token": t, "category": "semantic_prior", "filename": f"maps/{t}.png",
                     "log_tokens": toks["log"][i::4]} for i, t in enumerate(toks["map"])])
    maps = os.path.join(os.path.dirname(os.path.abspath(w.table_dir)), "maps")
    os.makedirs(maps, exist_ok=True)
    for t in toks["map"]:  # the devkit opens each map mask's file (a 1x1 PNG here)
        cv2.imwrite(os.path.join(maps, f"{t}.png"), np.zeros((1, 1), np.uint8))
    return toks


def _scene_sample_data(w: _TableWriter, new: _Tokens, rng: np.random.Generator, s: int, samples: list[str],
                       stamps: list[int], cs: dict[str, str], sweeps: bool) -> None:
    """sample_data + ego_pose rows of one scene: per channel, key frames (and sweeps) linked by prev / next."""
    for ch, tok_cs in cs.items():
        n_sw = _SWEEPS[ch] if sweeps else 0
        n = len(samples) * (1 + n_sw)
        toks, q = new(n), _quats(rng, n)
        ext = "jpg" if ch.startswith("CAM") else "pcd.bin" if ch.startswith("LIDAR") else "pcd"
        sd, ep = [], []
        for k in range(n):
            i, j = divmod(k, 1 + n_sw)  # sample i, j-th record after its key frame (0: the key frame)
            ts = stamps[i] + j * 500_000 // (1 + n_sw)
            key = j == 0
            sd.append({"token": toks[k], "sample_token": samples[i], "ego_pose_token": toks[k], "calibrated_sensor_token": tok_cs,
                       "timestamp": ts, "fileformat": ext.split(".")[0], "is_key_frame": key,
                       "height": 900 if ext == "jpg" else 0, "width": 1600 if ext == "jpg" else 0,
                       "filename": f"{'samples' if key else 'sweeps'}/{ch}/n015-2018-07-{s:04d}__{ch}__{ts}.{ext}",
                       "prev": toks[k - 1] if k else "", "next": toks[k + 1] if k + 1 < n else ""})
            ep.append({"token": toks[k], "timestamp": ts, "rotation": q[k], "translation": [0.5 * k / (1 + n_sw), float(s), 0.0]})
        w.write("sample_data", sd)
        w.write("ego_pose", ep)


def _scene_annotations(w: _TableWriter, new: _Tokens, rng: np.random.Generator, samples: list[str], n_anns: int,
                       track_len: float, toks: dict[str, list[str]]) -> int:
    """Instances of one scene as tracks over consecutive samples until ``n_anns`` annotations; returns the instance count."""
    n, instances, anns = len(samples), [], []
    while len(anns) < n_anns:
        length = int(min(n, max(1, rng.poisson(track_len)), n_anns - len(anns)))
        start = int(rng.integers(0, n - length + 1))
        inst, ann_toks = new(1)[0], new(length)
        c = int(rng.integers(len(_CATEGORIES)))
        instances.append({"token": inst, "category_token": toks["category"][c], "nbr_annotations": length,
                          "first_annotation_token": ann_toks[0], "last_annotation_token": ann_toks[-1]})
        x0, y0, q = rng.uniform(-50, 50, 2).round(3).tolist() + [_quats(rng, 1)[0]]
        for j in range(length):
            anns.append({"token": ann_toks[j], "sample_token": samples[start + j], "instance_token": inst,
                         "visibility_token": "4", "attribute_tokens": [toks["attribute"][int(rng.integers(len(_ATTRIBUTES)))]],
                         "translation": [x0 + 0.3 * j, y0, 1.0], "size": [1.9, 4.5, 1.6], "rotation": q,
                         "prev": ann_toks[j - 1] if j else "", "next": ann_toks[j + 1] if j + 1 < length else "",
                         "num_lidar_pts": int(rng.integers(0, 200)), "num_radar_pts": int(rng.integers(0, 10))})
    w.write("instance", instances)
    w.write("sample_annotation", anns)
    return len(instances)


def write_large_tables(table_dir: str, num_samples: int, anns_per_sample: float, samples_per_scene: int = 40, seed: int = 0,
                       *, sweeps: bool = False, radars: bool = False, track_len: float = 18.1) -> dict[str, int]:
    """Write the 13 tables of a schema-valid nuScenes root into ``table_dir`` (no data files); returns the scene,
    sample and annotation counts. ``track_len``: mean samples per instance (v1.0-trainval: 18.1)."""
    rng = np.random.default_rng(seed)
    new = _Tokens(rng)
    channels = (*_CAMERAS, "LIDAR_TOP", *(_RADARS if radars else ()))
    n_scenes = max(1, round(num_samples / samples_per_scene))
    w = _TableWriter(table_dir)
    try:
        toks = _static_tables(w, new, max(1, round(n_scenes * 68 / 850)), channels)
        counts = {"scenes": n_scenes, "samples": 0, "annotations": 0, "instances": 0}
        for s in range(n_scenes):
            n = num_samples // n_scenes + (1 if s < num_samples % n_scenes else 0)
            samples, scene_tok = new(n), new(1)[0]
            stamps = [1_530_000_000_000_000 + s * 10**8 + i * 500_000 for i in range(n)]
            w.write("scene", [{"token": scene_tok, "log_token": toks["log"][s % len(toks["log"])], "nbr_samples": n,
                               "first_sample_token": samples[0], "last_sample_token": samples[-1],
                               "name": f"scene-{s + 1:04d}", "description": ""}])
            w.write("sample", [{"token": t, "timestamp": stamps[i], "prev": samples[i - 1] if i else "",
                                "next": samples[i + 1] if i + 1 < n else "", "scene_token": scene_tok} for i, t in enumerate(samples)])
            cs = dict(zip(channels, new(len(channels))))
            w.write("calibrated_sensor", [{"token": t, "sensor_token": toks["sensor"][channels.index(ch)],
                                           "translation": [1.0, 0.0, 1.5], "rotation": [0.5, -0.5, 0.5, -0.5],
                                           "camera_intrinsic": _K if ch.startswith("CAM") else []} for ch, t in cs.items()])
            _scene_sample_data(w, new, rng, s, samples, stamps, cs, sweeps)
            n_anns = int(round(anns_per_sample * (counts["samples"] + n))) - counts["annotations"]
            counts["instances"] += _scene_annotations(w, new, rng, samples, n_anns, track_len, toks)
            counts["samples"] += n
            counts["annotations"] += n_anns
    finally:
        w.close()
    return counts


def write_trainval_fraction(root: str, fraction: float, seed: int = 0, version: str = "v1.0-trainval") -> dict[str, int]:
    """A schema-valid nuScenes root (tables only) at ``fraction`` of v1.0-trainval's rows: sweeps of 6 cameras,
    LiDAR and 5 radars with their ego poses, :data:`TRAINVAL_ROWS` scaled. Returns the counts written."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    samples = max(1, round(TRAINVAL_ROWS["sample"] * fraction))
    return write_large_tables(os.path.join(root, version), samples, TRAINVAL_ROWS["sample_annotation"] / TRAINVAL_ROWS["sample"],
                              samples_per_scene=round(TRAINVAL_ROWS["sample"] / TRAINVAL_ROWS["scene"]), seed=seed,
                              sweeps=True, radars=True)


def benchmark_reader(num_samples: int = 34149, anns_per_sample: int = 35, work_dir: Optional[str] = None) -> dict[str, float]:
    """Seconds to load key-frame-only tables (no cache) and to build the frame list, and frames per second."""
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        t0 = time.perf_counter()
        write_large_tables(os.path.join(tmp, "v1.0-trainval"), num_samples, anns_per_sample)
        t1 = time.perf_counter()
        reader = NuScenesSchemaReader(tmp, "v1.0-trainval")
        t2 = time.perf_counter()
        frames = reader.frames()
        t3 = time.perf_counter()
    return {
        "samples": float(len(frames)), "annotations": float(sum(f.num_boxes for f in frames)),
        "write_s": t1 - t0, "load_tables_s": t2 - t1, "frames_s": t3 - t2, "frames_per_s": len(frames) / max(t3 - t2, 1e-9),
    }
