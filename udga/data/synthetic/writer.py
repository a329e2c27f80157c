"""Writes the synthetic world as complete nuScenes ``v1.0-trainval`` roots, one per rig.

Layout of ``<out>/<rig>/``: ``v1.0-trainval/*.json`` (all 13 tables) and ``splits.json``
(``train``/``val`` scene names), ``samples/<CHANNEL>/<scene>__<CHANNEL>__<timestamp>.jpg``,
``samples/LIDAR_TOP/...pcd.bin`` (float32 x, y, z, intensity, ring in the LiDAR frame),
``maps/`` and, with ``save_depth``, ``depth/<CHANNEL>/<same stem>.npz`` (key ``depth``:
float32 [H, W] camera-z metres, 0 = sky). Scene, sample, instance, annotation and
sample_data tokens depend on (seed, scene, frame, object, channel) only, so they are
identical in every rig; only calibrated_sensor, the images and the depth differ (the
LiDAR is part of the world and is identical too).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Iterator, Optional, Sequence, Union

import cv2
import numpy as np

from udga.data.synthetic.frame import render_frame, render_lidar, visibility_level
from udga.data.synthetic.heading_cue import turned_cars
from udga.data.synthetic.rigs import Rig, lidar_to_ego, load_rig
from udga.data.synthetic.world import CATEGORY_OF_KIND, KEYFRAME_DT, World, sample_world
from udga.geometry import rotmat_to_quat, yaw_to_quat
from udga.utils import get_logger

__all__ = ["generate", "token", "encode_jpeg", "val_scene_count", "VERSION", "ATTRIBUTES", "VISIBILITY"]

log = get_logger(__name__)
VERSION = "v1.0-trainval"
LIDAR = "LIDAR_TOP"
JPEG_QUALITY = 92
ATTRIBUTES = ["vehicle.moving", "vehicle.stopped", "vehicle.parked", "cycle.with_rider", "cycle.without_rider",
              "pedestrian.sitting_lying_down", "pedestrian.standing", "pedestrian.moving"]
VISIBILITY = [("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100")]


def token(*parts: object) -> str:
    """Deterministic 32-hex token of its parts."""
    return hashlib.md5("|".join(str(p) for p in parts).encode()).hexdigest()


def _pose(T: np.ndarray) -> tuple[list, list]:
    """(translation [3], rotation (w, x, y, z) [4]) lists of a [4, 4] transform."""
    return [float(v) for v in T[:3, 3]], [float(v) for v in rotmat_to_quat(T[:3, :3])]


def _attribute(world: World, m: int) -> list[str]:
    kind = world.kinds[m]
    if kind == "car":
        return [token("attribute", "vehicle.moving" if world.moving[m] else "vehicle.parked")]
    if kind == "pedestrian":
        return [token("attribute", "pedestrian.moving" if world.moving[m] else "pedestrian.standing")]
    return []


def encode_jpeg(image: np.ndarray, name: str) -> bytes:
    """JPEG bytes (quality ``JPEG_QUALITY``) of an RGB uint8 [H, W, 3] image; ``name`` labels the error."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {name}")
    return buf.tobytes()


def _stem(scene: str, channel: str, ts: int) -> str:
    return f"{scene}__{channel}__{ts}"


def _scene_job(args: tuple) -> dict:
    """Render and write one scene through every rig; return its table rows (rig independent and per rig)."""
    seed, idx, frames, rigs, out_dir, save_depth, turn_cars = args
    start = time.perf_counter()
    world = sample_world(seed, idx, frames)
    if turn_cars:
        world = turned_cars(world)
    name = f"scene-{idx:04d}"
    samples = [token("sample", seed, idx, f) for f in range(frames)]
    rows: dict = {"sample": [], "sample_annotation": [], "lidar": [], "cams": {r.name: [] for r in rigs}}
    rows.update(seed=seed, idx=idx, name=name, frames=frames, kinds=list(world.kinds), stamps=[world.timestamp(f) for f in range(frames)],
                poses=[_pose(world.ego_pose(f * KEYFRAME_DT)) for f in range(frames)])
    for f in range(frames):
        ts = world.timestamp(f)
        sweep = render_lidar(world, f)
        lidar_name = f"samples/{LIDAR}/{_stem(name, LIDAR, ts)}.pcd.bin"
        payload = sweep["points"].astype(np.float32).tobytes()
        for rig in rigs:
            (Path(out_dir) / rig.name / lidar_name).write_bytes(payload)
            fr = render_frame(world, rig, f, lidar=False)
            for c, cam in enumerate(rig.cameras):
                fname = f"samples/{cam.name}/{_stem(name, cam.name, ts)}.jpg"
                (Path(out_dir) / rig.name / fname).write_bytes(encode_jpeg(fr["images"][c], fname))
                if save_depth:
                    np.savez_compressed(Path(out_dir) / rig.name / "depth" / cam.name / f"{_stem(name, cam.name, ts)}.npz", depth=fr["depths"][c])
                rows["cams"][rig.name].append((f, cam.name, ts, fname))
        rows["lidar"].append((f, LIDAR, ts, lidar_name))
        rows["sample"].append({"token": samples[f], "timestamp": ts, "prev": samples[f - 1] if f else "",
                               "next": samples[f + 1] if f + 1 < frames else "", "scene_token": token("scene", seed, idx)})
        vis = visibility_level(sweep["visible"], sweep["reachable"])
        for m, box in enumerate(world.boxes_at(f * KEYFRAME_DT)):
            ann = lambda g: token("ann", seed, idx, g, m)  # noqa: E731
            rows["sample_annotation"].append({
                "token": ann(f), "sample_token": samples[f], "instance_token": token("instance", seed, idx, m),
                "visibility_token": str(vis[m]), "attribute_tokens": _attribute(world, m),
                "translation": [float(v) for v in box[:3]], "size": [float(box[4]), float(box[3]), float(box[5])],
                "rotation": [float(v) for v in yaw_to_quat(np.float64(box[6]))],
                "prev": ann(f - 1) if f else "", "next": ann(f + 1) if f + 1 < frames else "",
                "num_lidar_pts": int(sweep["visible"][m]), "num_radar_pts": 0,
            })
    rows["seconds"] = time.perf_counter() - start
    return rows


def _sample_data_rows(seed: int, scene: dict, items: list, calib: dict, width: int, height: int) -> tuple[list, list]:
    """sample_data and ego_pose rows of one scene's files ``items`` [(frame, channel, ts, filename)]."""
    sd, poses = [], []
    frames = scene["frames"]
    for f, channel, ts, fname in items:
        tok = lambda g: token("sample_data", seed, scene["idx"], g, channel)  # noqa: E731
        is_cam = channel != LIDAR
        sd.append({"token": tok(f), "sample_token": token("sample", seed, scene["idx"], f), "ego_pose_token": tok(f),
                   "calibrated_sensor_token": calib[channel], "timestamp": ts, "fileformat": "jpg" if is_cam else "pcd",
                   "is_key_frame": True, "height": height if is_cam else 0, "width": width if is_cam else 0,
                   "filename": fname, "prev": tok(f - 1) if f else "", "next": tok(f + 1) if f + 1 < frames else ""})
        translation, rotation = scene["poses"][f]
        poses.append({"token": tok(f), "timestamp": ts, "rotation": rotation, "translation": translation})
    return sd, poses


def _static_tables(rig: Rig, seed: int, scenes: list) -> dict:
    """sensor, calibrated_sensor, category, attribute, visibility, log and map tables."""
    sensors = [{"token": token("sensor", c.name), "channel": c.name, "modality": "camera"} for c in rig.cameras]
    sensors.append({"token": token("sensor", LIDAR), "channel": LIDAR, "modality": "lidar"})
    calib = []
    for c in rig.cameras:
        t, q = _pose(c.cam2ego)
        calib.append({"token": token("calibrated_sensor", rig.name, c.name), "sensor_token": token("sensor", c.name),
                      "translation": t, "rotation": q, "camera_intrinsic": c.K.tolist()})
    t, q = _pose(lidar_to_ego())
    calib.append({"token": token("calibrated_sensor", "world", LIDAR), "sensor_token": token("sensor", LIDAR),
                  "translation": t, "rotation": q, "camera_intrinsic": []})
    cats = sorted(set(CATEGORY_OF_KIND.values()))
    logs = [{"token": token("log", seed, s["idx"]), "logfile": f"udga-synthetic-seed{seed}-{s['name']}", "vehicle": "udga-synth",
             "date_captured": "2026-01-01", "location": "synthetic-town"} for s in scenes]
    return {
        "sensor": sensors,
        "calibrated_sensor": calib,
        "category": [{"token": token("category", n), "name": n, "description": f"nuScenes category {n}", "index": i} for i, n in enumerate(cats)],
        "attribute": [{"token": token("attribute", a), "name": a, "description": a} for a in ATTRIBUTES],
        "visibility": [{"token": tk, "level": lv, "description": f"visibility of the whole object is {lv[1:]} %"} for tk, lv in VISIBILITY],
        "log": logs,
        "map": [{"token": token("map", seed), "log_tokens": [x["token"] for x in logs], "category": "semantic_prior",
                 "filename": f"maps/{token('map', seed)}.png"}],
    }


def _write_root(root: Path, rig: Rig, seed: int, scenes: list, val_names: list, width: int, height: int) -> dict:
    """Assemble and write the 13 tables and splits.json of one rig; returns table sizes."""
    tables = _static_tables(rig, seed, scenes)
    calib = {row["sensor_token"]: row["token"] for row in tables["calibrated_sensor"]}
    calib = {s["channel"]: calib[s["token"]] for s in tables["sensor"]}
    cat_tok = {CATEGORY_OF_KIND[k]: token("category", CATEGORY_OF_KIND[k]) for k in CATEGORY_OF_KIND}
    for key in ("scene", "sample", "sample_data", "ego_pose", "instance", "sample_annotation"):
        tables[key] = []
    for s in scenes:
        sd, poses = _sample_data_rows(seed, s, s["lidar"] + s["cams"][rig.name], calib, width, height)
        tables["sample_data"] += sd
        tables["ego_pose"] += poses
        tables["sample"] += s["sample"]
        tables["sample_annotation"] += s["sample_annotation"]
        tables["scene"].append({"token": token("scene", seed, s["idx"]), "log_token": token("log", seed, s["idx"]),
                                "nbr_samples": s["frames"], "first_sample_token": s["sample"][0]["token"],
                                "last_sample_token": s["sample"][-1]["token"], "name": s["name"],
                                "description": f"synthetic scene {s['idx']} of seed {seed}"})
        for m, kind in enumerate(s["kinds"]):
            first, last = token("ann", seed, s["idx"], 0, m), token("ann", seed, s["idx"], s["frames"] - 1, m)
            tables["instance"].append({"token": token("instance", seed, s["idx"], m), "category_token": cat_tok[CATEGORY_OF_KIND[kind]],
                                       "nbr_annotations": s["frames"], "first_annotation_token": first, "last_annotation_token": last})
    table_dir = root / VERSION
    table_dir.mkdir(parents=True, exist_ok=True)
    for key, rows in tables.items():
        (table_dir / f"{key}.json").write_text(json.dumps(rows, indent=0), encoding="utf-8")
    names = [s["name"] for s in scenes]
    splits = {"train": [n for n in names if n not in val_names], "val": list(val_names)}
    (table_dir / "splits.json").write_text(json.dumps(splits, indent=1), encoding="utf-8")
    cv2.imwrite(str(root / tables["map"][0]["filename"]), np.full((8, 8), 128, np.uint8))
    return {key: len(rows) for key, rows in tables.items()}


def _prepare_dirs(out_dir: Path, rigs: Sequence[Rig], save_depth: bool) -> None:
    for rig in rigs:
        root = out_dir / rig.name
        if (root / VERSION / "sample.json").is_file():
            log.warning("%s already holds a nuScenes root: its tables are replaced (files of an earlier, larger run stay on disk)", root)
        for ch in rig.names + [LIDAR]:
            (root / "samples" / ch).mkdir(parents=True, exist_ok=True)
            if save_depth and ch != LIDAR:
                (root / "depth" / ch).mkdir(parents=True, exist_ok=True)
        (root / "maps").mkdir(parents=True, exist_ok=True)


# thread-pool sizes that OpenMP / OpenBLAS / MKL read once, at import: a spawned worker must
# see them in its environment before it imports numpy (and, via udga.geometry, torch)
_WORKER_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                      "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set ``_WORKER_THREAD_ENV`` in this process's environment (inherited by processes spawned
    meanwhile) and restore the previous values afterwards."""
    saved = {k: os.environ.get(k) for k in _WORKER_THREAD_ENV}
    os.environ.update(_WORKER_THREAD_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _init_worker() -> None:
    """One thread per worker process (OpenCV here; OpenMP and BLAS through the environment): the
    parallelism is across scenes."""
    cv2.setNumThreads(1)


def val_scene_count(num_scenes: int, val_scenes: Optional[int] = None) -> int:
    """Scenes held out for ``val`` (the last ones): ``val_scenes`` when given, else a quarter (at
    least 1 when there are 2 or more scenes). At least one scene stays in ``train``."""
    if val_scenes is None:
        return 0 if num_scenes < 2 else max(1, int(round(num_scenes * 0.25)))
    if not 0 <= val_scenes < num_scenes:
        raise ValueError(f"val_scenes must be from 0 to scenes - 1 = {num_scenes - 1}, got {val_scenes}")
    return val_scenes


def generate(out_dir: Union[str, os.PathLike], rigs: Sequence[Union[str, Rig]], *, scenes: int, frames: int, seed: int,
             width: int, height: int, save_depth: bool = False, workers: int = 1, val_scenes: Optional[int] = None, turn_cars: bool = False,
             extra_train_scenes: int = 0) -> dict:
    """Render ``scenes`` scenes x ``frames`` key frames (2 Hz) of the seeded world through every rig.

    Writes ``<out_dir>/<rig>/`` nuScenes roots (see the module docstring). ``workers`` > 1
    renders scenes in parallel processes; ``val_scenes`` (default: a quarter) of the last scenes
    form the ``val`` split, so the train scenes do not depend on it. ``turn_cars`` (a diagnostic
    world) turns every car by pi (``heading_cue.turned_cars``). ``extra_train_scenes`` renders that many
    more scenes (the worlds numbered ``scenes``, ``scenes + 1``, ...) into ``train`` only: the val split
    stays the last ``val_scenes`` of the first ``scenes``, frame for frame, so a bigger training budget is
    scored on the same val frames (the budget curve of docs/results.md). Returns ``{"roots": {rig: path}, "tables": {rig:
    {table: rows}}, "scenes", "frames", "width", "height", "scene_seconds"}`` (the wall time
    each scene took inside its worker, all rigs).
    """
    if scenes < 1 or frames < 1:
        raise ValueError(f"need at least one scene and one frame, got scenes={scenes} frames={frames}")
    if width < 8 or height < 8:
        raise ValueError(f"image size {width}x{height} is too small")
    if extra_train_scenes < 0:
        raise ValueError(f"extra_train_scenes must be >= 0, got {extra_train_scenes}")
    n_val = val_scene_count(scenes, val_scenes)
    rig_objs = [(r if isinstance(r, Rig) else load_rig(r)).scaled(width, height) for r in rigs]
    if len({r.name for r in rig_objs}) != len(rig_objs):
        raise ValueError(f"duplicate rig names in {[r.name for r in rig_objs]}")
    out = Path(out_dir)
    _prepare_dirs(out, rig_objs, save_depth)
    jobs = [(seed, i, frames, rig_objs, str(out), save_depth, turn_cars) for i in range(scenes + extra_train_scenes)]
    if workers > 1:
        # spawn, not fork: a forked child deadlocks on thread pools (OpenCV, OpenMP) the parent already used
        ctx = multiprocessing.get_context("spawn")
        with _single_threaded_children(), ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
            results = list(pool.map(_scene_job, jobs))
    else:
        results = [_scene_job(j) for j in jobs]
    val_names = [r["name"] for r in results[scenes - n_val:scenes]] if n_val else []
    summary = {"roots": {}, "tables": {}, "scenes": scenes + extra_train_scenes, "frames": frames, "width": width, "height": height,
               "scene_seconds": [r["seconds"] for r in results]}
    for rig in rig_objs:
        root = out / rig.name
        summary["roots"][rig.name] = str(root)
        summary["tables"][rig.name] = _write_root(root, rig, seed, results, val_names, width, height)
        log.info("wrote %s: %d scenes x %d frames, %d cameras at %dx%d", root, scenes + extra_train_scenes, frames, len(rig.cameras), width, height)
    return summary
