"""Speed of the nuScenes-schema reader on nuScenes-sized tables (a benchmark, not a test).

``benchmark_reader()`` writes tables shaped like nuScenes trainval (34,149 key frames,
6 cameras + LIDAR_TOP key-frame sample_data with their own ego poses, ~35 annotations per
sample; no sweeps, no files) into a temporary folder and times loading and ``frames()``.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from typing import Optional

import numpy as np

from udga.data.formats.nuscenes import NuScenesSchemaReader

__all__ = ["write_large_tables", "benchmark_reader"]

_CHANNELS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT", "LIDAR_TOP")


def _quats(rng: np.random.Generator, n: int) -> list[list[float]]:
    yaw = rng.uniform(-np.pi, np.pi, n)
    return np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], -1).round(8).tolist()


def write_large_tables(table_dir: str, num_samples: int, anns_per_sample: int, samples_per_scene: int = 40, seed: int = 0) -> None:
    """Write the 13 tables of a synthetic nuScenes-sized root into ``table_dir`` (no data files)."""
    rng = np.random.default_rng(seed)
    os.makedirs(table_dir, exist_ok=True)
    T: dict[str, list] = {k: [] for k in ("attribute", "calibrated_sensor", "category", "ego_pose", "instance", "log", "map",
                                          "sample", "sample_annotation", "sample_data", "scene", "sensor", "visibility")}
    T["category"] = [{"token": "cat", "name": "vehicle.car"}]
    T["attribute"] = [{"token": "att", "name": "vehicle.moving"}]
    K = [[1266.0, 0.0, 816.0], [0.0, 1266.0, 491.0], [0.0, 0.0, 1.0]]
    for ch in _CHANNELS:
        T["sensor"].append({"token": f"s_{ch}", "channel": ch, "modality": "lidar" if ch == "LIDAR_TOP" else "camera"})
        T["calibrated_sensor"].append({"token": f"cs_{ch}", "sensor_token": f"s_{ch}", "translation": [1.0, 0.0, 1.5],
                                       "rotation": [0.5, -0.5, 0.5, -0.5], "camera_intrinsic": [] if ch == "LIDAR_TOP" else K})
    n_scenes = max(1, num_samples // samples_per_scene)
    insts = [f"i{j}" for j in range(anns_per_sample)]
    T["instance"] = [{"token": t, "category_token": "cat"} for t in insts]
    ego_q = _quats(rng, num_samples * len(_CHANNELS))
    ann_q = _quats(rng, num_samples * anns_per_sample)
    k = a = 0
    for s in range(n_scenes):
        n = num_samples // n_scenes + (1 if s < num_samples % n_scenes else 0)
        toks = [f"sm{s}_{i}" for i in range(n)]
        T["scene"].append({"token": f"sc{s}", "name": f"scene-{s:05d}", "first_sample_token": toks[0], "last_sample_token": toks[-1], "nbr_samples": n})
        for i, tok in enumerate(toks):
            ts = 1_500_000_000_000_000 + s * 10**8 + i * 500_000
            T["sample"].append({"token": tok, "timestamp": ts, "scene_token": f"sc{s}", "prev": toks[i - 1] if i else "", "next": toks[i + 1] if i + 1 < n else ""})
            for ch in _CHANNELS:
                T["ego_pose"].append({"token": f"ep{k}", "timestamp": ts, "translation": [float(i), float(s), 0.0], "rotation": ego_q[k]})
                T["sample_data"].append({"token": f"sd{k}", "sample_token": tok, "ego_pose_token": f"ep{k}", "calibrated_sensor_token": f"cs_{ch}",
                                         "timestamp": ts, "is_key_frame": True, "width": 1600, "height": 900, "filename": f"samples/{ch}/{k}.jpg"})
                k += 1
            for j in range(anns_per_sample):
                T["sample_annotation"].append({
                    "token": f"a{s}_{i}_{j}", "sample_token": tok, "instance_token": insts[j], "attribute_tokens": ["att"],
                    "translation": [float(i) + j, float(s) + 0.5 * j, 0.8], "size": [1.9, 4.5, 1.6], "rotation": ann_q[a],
                    "prev": f"a{s}_{i - 1}_{j}" if i else "", "next": f"a{s}_{i + 1}_{j}" if i + 1 < n else "", "num_lidar_pts": 5})
                a += 1
    for name, rows in T.items():
        with open(os.path.join(table_dir, f"{name}.json"), "w", encoding="utf-8") as f:
            json.dump(rows, f)


def benchmark_reader(num_samples: int = 34149, anns_per_sample: int = 35, work_dir: Optional[str] = None) -> dict[str, float]:
    """Seconds to load the tables and to build the frame list, and frames per second."""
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
