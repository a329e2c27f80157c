"""Samples/s of one DataLoader worker at native resolution (issue 26): 6 JPEGs of 1600x900 per sample (12 with
the previous key frame) with its LiDAR depth maps, into the bevdepth_r50 input (256x704) with its augmentation.

:func:`worker_throughput` runs the training set of a config through a DataLoader with **one** worker (batch 1,
OpenCV single-threaded, as each of many workers would run) and reports:

- ``wall_samples_per_s``: samples over the wall time (the worker's start-up and first sample not counted);
- ``cpu_samples_per_s``: samples over the worker's CPU seconds (``RUSAGE_CHILDREN``; start-up included): what a
  worker on a core of its own would give, much less sensitive to other work on the machine than the wall time.

:func:`loader_throughput_rows` does so with temporal pairs (``data.load_prev``) and reduced JPEG decoding
(``data.reduced_decode``) each off and on. The goal: >= 4 samples/s per worker with temporal pairs (13 workers then
feed the 50 samples/s of the R50 step on one H100).
"""

from __future__ import annotations

import resource
import time
from pathlib import Path
from typing import Any, Sequence

import cv2
import torch
from torch.utils.data import RandomSampler

from udga.config.overrides import quote
from udga.data.build import build_dataloader
from udga.engine.build import train_dataset
from udga.engine.schema import load_config

__all__ = ["children_cpu_s", "worker_throughput", "loader_throughput_rows", "GOAL_SAMPLES_PER_WORKER", "CASES"]

GOAL_SAMPLES_PER_WORKER = 4.0  # with temporal pairs: 13 workers x 4 > 50 samples/s
CASES = ((False, False), (True, False), (False, True), (True, True))  # (load_prev, reduced_decode)


def children_cpu_s() -> float:
    """CPU seconds (user + system) of this process's reaped children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def worker_throughput(cfg: Any, samples: int = 24, seed: int = 0) -> dict[str, float]:
    """Wall and CPU samples/s of one DataLoader worker over ``samples`` samples of ``cfg``'s training set (drawn
    with replacement, so any set size works)."""
    dataset = train_dataset(cfg)
    gen = torch.Generator()
    gen.manual_seed(seed)
    sampler = RandomSampler(dataset, replacement=True, num_samples=samples + 1, generator=gen)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # inherited by the forked worker
    try:
        cpu0 = children_cpu_s()
        loader = build_dataloader(dataset, 1, 1, seed=seed, sampler=sampler)
        it = iter(loader)
        next(it)  # start-up and the first sample
        t0 = time.perf_counter()
        n = sum(1 for _ in it)
        wall = time.perf_counter() - t0
        del it, loader  # the worker exits and is reaped: its CPU time is in RUSAGE_CHILDREN
        cpu = children_cpu_s() - cpu0
    finally:
        cv2.setNumThreads(threads)
    frames = getattr(dataset, "frames", None) or getattr(getattr(dataset, "dataset", None), "frames", [])
    return {"wall_samples_per_s": n / wall, "cpu_samples_per_s": (n + 1) / cpu if cpu > 0 else float("nan"),
            "samples": float(n), "cameras": float(len(frames[0].cameras)) if frames else float("nan")}


def loader_throughput_rows(preset: Path, root: Path, samples: int = 24,
                           cases: Sequence[tuple[bool, bool]] = CASES) -> list[tuple[str, str, Any]]:
    """:func:`worker_throughput` of ``preset`` (bevdepth_r50) over the nuScenes-format ``root`` per (load_prev,
    reduced_decode), and the goal row."""
    rows: list[tuple[str, str, Any]] = []
    best = 0.0
    for prev, reduced in cases:
        cfg = load_config(preset, [f"data.source.root={quote(str(root))}", "data.source.format=nuscenes",
                                   f"data.load_prev={str(prev).lower()}", f"data.reduced_decode={str(reduced).lower()}",
                                   "data.index_cache=off"])
        r = worker_throughput(cfg, samples)
        label = (f"one loader worker, {int(r['cameras'])} x 1600x900 JPEGs -> 256x704 (bevdepth_r50 augmentation), batch 1, "
                 f"load_prev {'on' if prev else 'off'}, reduced_decode {'on' if reduced else 'off'}")
        rows += [(label, k, r[k]) for k in ("wall_samples_per_s", "cpu_samples_per_s")]
        if prev:
            best = max(best, r["cpu_samples_per_s"])
    goal = "loader goal (per worker, temporal pairs on)"
    return rows + [(goal, "target_samples_per_s", GOAL_SAMPLES_PER_WORKER), (goal, "best_cpu_samples_per_s", best),
                   (goal, "meets_target", bool(best >= GOAL_SAMPLES_PER_WORKER))]
