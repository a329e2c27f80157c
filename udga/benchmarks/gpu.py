"""The GPU figures of ``tools/benchmark.py --device cuda`` (its ``gpu`` row group; what
``scripts/gpu_check.sh`` runs). Measurements only, no assertions.

- :func:`lever_rows`: the bevdepth_r50 Eq. 8 step (L_ov + L_p, as the other training rows) at
  256x704, 6 cameras, batch 8, with the speed levers added one at a time: fp32 -> + AMP bf16 ->
  + channels_last -> + fused AdamW -> + torch.compile of the backbone. Each row has its
  speed-up over the row before it (what that lever brought) and over fp32.
- :func:`batch_rows`: the same step with AMP bf16 at batch 1, 4 and 8 (samples/s, peak memory).
- :func:`goal_rows`: the best samples/s against the goal (50 samples/s on one H100; the paper's
  anchor is about 10.4 samples/s on an A100).
- :func:`loader_rows`: the training DataLoader over nuScenes-sized (1600x900) JPEGs of a
  synthetic root at the bevdepth_r50 input, 16 workers, pinned memory and persistent workers on / off.
- :func:`decode_rows`: JPEG decoding of the same files on the CPU (the loader's OpenCV path and
  ``torchvision.io.decode_jpeg``) against ``torchvision.io.decode_jpeg`` on the GPU.

The step rows run in this process, one configuration after the other: on CUDA the allocator's
peak is reset for each, so ``peak_mem_mib`` is each configuration's own.
"""

from __future__ import annotations

import gc
import statistics
import time
import warnings
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from udga.config.overrides import quote
from udga.data.build import build_dataloader
from udga.data.synthetic import generate
from udga.benchmarks.training import benchmark_training
from udga.engine.build import train_dataset
from udga.engine.schema import load_config
from udga.engine.trainer import move_to_device
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["LEVERS", "GOAL_SAMPLES_PER_S", "PAPER_A100_SAMPLES_PER_S", "lever_rows", "lever_label", "batch_rows",
           "batch_label", "step_speeds", "goal_rows", "loader_rows", "decode_rows", "benchmark_jpeg_decode",
           "benchmark_loader_levers", "synthetic_root"]

Row = tuple[str, str, Any]
GOAL_SAMPLES_PER_S = 50.0  # issue 16: the bevdepth_r50 step on one H100
PAPER_A100_SAMPLES_PER_S = 10.4  # the paper's anchor on an A100
# cumulative: each lever's overrides hold every lever above it
LEVERS: list[tuple[str, list[str]]] = [
    ("fp32 (amp off)", ["train.amp=off"]),
    ("+ amp bf16", ["train.amp=bf16"]),
    ("+ channels_last", ["train.amp=bf16", "train.channels_last=true"]),
    ("+ fused AdamW", ["train.amp=bf16", "train.channels_last=true", "optim.fused=true"]),
    ("+ compile backbone (inductor)", ["train.amp=bf16", "train.channels_last=true", "optim.fused=true",
                                       "train.compile_backbone=inductor"]),
]
STEP_KEYS = ["samples_per_s", "step_ms", "peak_mem_mib"]


def _free(device: str) -> None:
    gc.collect()
    if device.startswith("cuda"):
        torch.cuda.empty_cache()


def _step(preset: Path, overrides: Sequence[str], device: str, batch: int, steps: int, warmup: int) -> dict[str, Any]:
    """:func:`udga.benchmarks.training.benchmark_training` of ``preset`` + ``overrides``; an error becomes ``{"error": ...}``."""
    cfg = load_config(preset, list(overrides))  # a bad key is a bug here, not a row
    _free(device)
    try:
        return benchmark_training(cfg, device, steps=steps, warmup=warmup, batch_size=batch)
    except (RuntimeError, ValueError, ImportError) as err:  # e.g. inductor without a compiler, out of memory: a row, not a crash
        logger.warning("benchmark %s %s failed: %s", preset.name, list(overrides), err)
        return {"error": f"{type(err).__name__}: {str(err).splitlines()[0][:300] if str(err) else ''}"}
    finally:
        _free(device)


def lever_label(name: str, batch: int) -> str:
    return f"lever {name} (bevdepth_r50 256x704, 6 cams, batch {batch}, Eq. 8 step)"


def lever_rows(preset: Path, dg: Sequence[str], device: str, levers: Sequence[tuple[str, list[str]]] = LEVERS,
               batch: int = 8, steps: int = 5, warmup: int = 2, previous: Optional[float] = None,
               fp32: Optional[float] = None) -> tuple[list[Row], dict[str, dict]]:
    """Rows of each lever of ``levers`` (cumulative, see :data:`LEVERS`) and the results by lever name.

    ``previous`` / ``fp32``: samples/s of the row before the first of ``levers`` and of fp32, when
    measured earlier (the compile lever runs last, after the data rows).
    """
    rows: list[Row] = []
    results: dict[str, dict] = {}
    for name, overrides in levers:
        r = _step(preset, [*dg, *overrides], device, batch, steps, warmup)
        results[name] = r
        label = lever_label(name, batch)
        if "error" in r:
            rows.append((label, "error", r["error"]))
            continue
        rows += [(label, k, r[k]) for k in STEP_KEYS]
        sps = r["samples_per_s"]
        fp32 = sps if fp32 is None and name.startswith("fp32") else fp32
        if previous:
            rows.append((label, "speedup_vs_previous", sps / previous))
        if fp32 and not name.startswith("fp32"):
            rows.append((label, "speedup_vs_fp32", sps / fp32))
        previous = sps
    return rows, results


def batch_label(batch: int) -> str:
    return f"train bevdepth_r50 (256x704, 6 cams, batch {batch}, amp bf16), Eq. 8 step"


def batch_rows(preset: Path, dg: Sequence[str], device: str, batches: Sequence[int] = (1, 4, 8), steps: int = 5,
               warmup: int = 2, known: Optional[dict[int, dict]] = None) -> list[Row]:
    """The AMP bf16 step at each batch size (``known``: results already measured, by batch size)."""
    rows: list[Row] = []
    for b in batches:
        r = (known or {}).get(b) or _step(preset, [*dg, "train.amp=bf16"], device, b, steps, warmup)
        rows += [(batch_label(b), "error", r["error"])] if "error" in r else [(batch_label(b), k, r[k]) for k in STEP_KEYS]
    return rows


def step_speeds(rows: Sequence[Row]) -> dict[str, float]:
    """``samples_per_s`` of every bevdepth_r50 step row (levers and batch sizes), by row label."""
    return {b: float(v) for b, m, v in rows
            if m == "samples_per_s" and (b.startswith("lever ") or b.startswith("train bevdepth_r50 (256x704"))}


def goal_rows(rows: Sequence[Row]) -> list[Row]:
    """The best samples/s among the step ``rows`` against :data:`GOAL_SAMPLES_PER_S`."""
    measured = step_speeds(rows)
    label = "bevdepth_r50 step goal (one H100; paper: ~10.4 on an A100)"
    if not measured:
        return [(label, "error", "no step was measured")]
    best = max(measured, key=measured.get)
    return [(label, "target_samples_per_s", GOAL_SAMPLES_PER_S), (label, "best_samples_per_s", measured[best]),
            (label, "best_row", best), (label, "paper_a100_samples_per_s", PAPER_A100_SAMPLES_PER_S),
            (label, "meets_target", bool(measured[best] >= GOAL_SAMPLES_PER_S))]


def synthetic_root(out: str | Path, scenes: int = 16, frames: int = 3, workers: int = 16) -> Path:
    """A synthetic ``nusc`` root at nuScenes' 1600x900 under ``out``; returns the root."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    summary = generate(str(out), ["nusc"], scenes=scenes, frames=frames, seed=0, width=1600, height=900, workers=max(1, min(workers, cores, scenes)))
    return Path(summary["roots"]["nusc"])


def benchmark_loader_levers(cfg: Any, device: str, workers: int = 16, epochs: int = 2, batches_per_epoch: int = 0,
                            combos: Sequence[tuple[bool, bool]] = ((False, False), (True, False), (False, True),
                                                                   (True, True))) -> dict[str, float]:
    """Samples/s of the training set of ``cfg`` through a DataLoader of ``workers`` workers, each batch
    moved to ``device`` (non-blocking, as the trainer does), over ``epochs`` passes (worker start-up
    included), for each ``(pin_memory, persistent_workers)``; pinning is skipped off CUDA.
    ``batches_per_epoch``: repeat the set (each sample still decoded) to at least this many batches."""
    from torch.utils.data import ConcatDataset

    dataset = train_dataset(cfg)
    dev, bs = torch.device(device), cfg.data.batch_size
    repeat = max(1, -(-batches_per_epoch * bs // len(dataset)))
    dataset = ConcatDataset([dataset] * repeat) if repeat > 1 else dataset
    out: dict[str, float] = {}
    for pin, persistent in combos:
        if (pin and dev.type != "cuda") or (persistent and workers == 0):
            continue
        loader = build_dataloader(dataset, bs, workers, shuffle=True, drop_last=True, pin_memory=pin,
                                  persistent_workers=persistent)
        n, t0 = 0, time.perf_counter()
        for _ in range(epochs):
            for batch in loader:
                move_to_device(batch, dev)
                n += bs
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        out[f"pin_{'on' if pin else 'off'}_persistent_{'on' if persistent else 'off'}"] = n / (time.perf_counter() - t0)
        del loader
    return out


def loader_rows(preset: Path, root: Path, device: str, workers: int = 16, quick: bool = False) -> list[Row]:
    """:func:`benchmark_loader_levers` of the bevdepth_r50 input (its augmentation, batch 8) over ``root``."""
    cfg = load_config(preset, [f"data.source.root={quote(str(root))}", "data.source.format=nuscenes"])
    r = benchmark_loader_levers(cfg, device, workers=workers, epochs=2, batches_per_epoch=0 if quick else 2 * workers)
    label = (f"data loading samples/s (bevdepth_r50 input 256x704 from 1600x900 JPEGs, batch {cfg.data.batch_size}, "
             f"{workers} workers, 2 epochs, to {device})")
    return [(label, k, v) for k, v in r.items()]


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def benchmark_jpeg_decode(paths: Sequence[str | Path], device: str = "cpu", repeats: int = 3) -> dict[str, Any]:
    """Images/s decoding ``paths`` to RGB: the loader's OpenCV path (one process), ``torchvision.io.decode_jpeg``
    on the CPU, and (``device`` CUDA) ``torchvision.io.decode_jpeg`` of the whole list on the GPU at once.
    (torchvision 0.29 marks its image decoding deprecated in favour of TorchCodec; the warning is silenced here.)"""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return _jpeg_decode(paths, device, repeats)


def _jpeg_decode(paths: Sequence[str | Path], device: str, repeats: int) -> dict[str, Any]:
    import cv2
    from torchvision.io import decode_jpeg, read_file

    datas = [read_file(str(p)) for p in paths]
    buffers = [d.numpy() for d in datas]

    def opencv() -> None:
        for buf in buffers:
            cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    first = decode_jpeg(datas[0])
    n = len(datas)
    out: dict[str, Any] = {"images": n, "width": int(first.shape[2]), "height": int(first.shape[1]),
                           "mean_file_kib": float(np.mean([d.numel() for d in datas]) / 1024),
                           "cpu_opencv_images_per_s": n / _median_s(opencv, repeats),
                           "cpu_torchvision_images_per_s": n / _median_s(lambda: [decode_jpeg(d) for d in datas], repeats)}
    dev = torch.device(device)
    if dev.type == "cuda":
        def gpu() -> list[torch.Tensor]:
            imgs = decode_jpeg(datas, device=dev)
            torch.cuda.synchronize(dev)
            return imgs
        gpu()  # nvJPEG initialisation is not counted
        out["gpu_images_per_s"] = n / _median_s(gpu, repeats)
        out["gpu_speedup_vs_opencv"] = out["gpu_images_per_s"] / out["cpu_opencv_images_per_s"]
        out["gpu_vs_cpu_mean_abs_diff"] = float((gpu()[0].cpu().float() - first.float()).abs().mean())
    return out


def decode_rows(root: Path, device: str, max_images: int = 96, repeats: int = 3) -> list[Row]:
    """:func:`benchmark_jpeg_decode` of the first ``max_images`` camera JPEGs under ``root/samples``."""
    paths = sorted((root / "samples").glob("CAM_*/*.jpg"))[:max_images]
    if not paths:
        return [("JPEG decode", "error", f"no JPEG under {root / 'samples'}")]
    r = benchmark_jpeg_decode(paths, device, repeats)
    label = f"JPEG decode ({r['width']}x{r['height']}, {r['images']} images, {r['mean_file_kib']:.0f} KiB each)"
    return [(label, k, v) for k, v in r.items() if k.endswith("_per_s") or k.startswith("gpu_")]
