"""The latency protocol of docs/benchmarks.md (``tools/benchmark.py --latency``): one frame at a time (batch 1),
the network and the post-processing timed apart, median and p90 over >= 50 frames after a warm-up, with the
device and the thread count in every row.

- **network**: images (and, for PyTorch eager, the calibration) in, the CenterPoint head's maps out. PyTorch
  eager is the detector as trained and evaluated (``model(batch)``: the lift-splat geometry computed per frame,
  the sparse ``voxel_pool``); ``eager_static`` is the same weights as the exported graph in PyTorch
  (:class:`udga.models.static_lift.StaticBEVDepth`: the geometry precomputed); ``onnxruntime`` runs the file of
  :func:`udga.deploy.export.export_detector` (CPU, or CUDA with ``onnxruntime-gpu``).
- **post**: the head's decoding, top-k, score threshold, circle NMS and the boxes back in the ego frame
  (``BEVDepthDetector.predict`` / :meth:`udga.deploy.onnx_detector.OnnxDetector.decode`).
- **total**: both, timed around the pair (so its median is not the sum of the medians).

The backends are interleaved frame by frame (one frame of each per round), so a change of the machine's load
during the run hits every backend alike.

The detector is the preset's, randomly initialised (seed 0; latency does not depend on the weights, the number
of boxes reaching NMS does a little) on the ring rig of :func:`udga.benchmarks.model.random_batch`, one fixed frame.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import torch

from udga.benchmarks.model import random_batch
from udga.deploy.export import export_detector
from udga.deploy.runtime import Runtime
from udga.deploy.onnx_detector import OnnxDetector, import_onnxruntime, input_images
from udga.engine.schema import load_config
from udga.models.build import build_detector
from udga.models.static_lift import StaticBEVDepth, maps_by_task
from udga.utils import get_logger

log = get_logger(__name__)

__all__ = ["BACKENDS", "LatencyCase", "Backend", "percentiles", "time_frame", "time_rounds", "build_case", "measure",
           "latency_rows", "latency_goal_rows"]

BACKENDS = ("eager", "eager_static", "onnxruntime", "runtime")  # runtime: udga.deploy.runtime, no torch
METRICS = ("network", "post", "total")


@dataclass
class LatencyCase:
    """One preset ready to time: its config, the eval-mode detector, the frame, and the exported file."""

    preset: str
    cfg: Any
    model: torch.nn.Module
    batch: dict[str, Any]
    onnx: Optional[Path] = None


def percentiles(values: Sequence[float]) -> tuple[float, float]:
    """(median, p90) of ``values`` (p90: linear interpolation between the order statistics)."""
    if not values:
        raise ValueError("percentiles of no values")
    ordered = sorted(values)
    pos = 0.9 * (len(ordered) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return statistics.median(ordered), ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


@dataclass
class Backend:
    """One backend ready to time: the network call, the post-processing of its output, its synchronisation."""

    network: Callable[[], Any]
    post: Callable[[Any], Any]
    device: torch.device
    sync: Callable[[], None] = lambda: None


def time_frame(backend: Backend) -> tuple[float, float, float]:
    """Milliseconds (network, post, total) of one frame."""
    t0 = time.perf_counter()
    maps = backend.network()
    backend.sync()
    t1 = time.perf_counter()
    backend.post(maps)
    backend.sync()
    t2 = time.perf_counter()
    return 1000.0 * (t1 - t0), 1000.0 * (t2 - t1), 1000.0 * (t2 - t0)


def time_rounds(backends: dict[str, Backend], frames: int, warmup: int) -> dict[str, dict[str, list[float]]]:
    """Per backend the milliseconds of network / post / total of each frame. The backends are interleaved, one
    frame each per round, so a change of the machine's load hits all of them alike; ``warmup`` rounds are dropped."""
    out = {name: {m: [] for m in METRICS} for name in backends}
    for i in range(warmup + frames):
        for name, backend in backends.items():
            times = time_frame(backend)
            if i >= warmup:
                for metric, value in zip(METRICS, times):
                    out[name][metric].append(value)
    return out


def build_case(preset: str, config: str | Path, overrides: Sequence[str] = (), device: str = "cpu",
               onnx_path: Optional[Path] = None) -> LatencyCase:
    """The preset's detector (seed 0, eval mode) on ``device`` and its frame; with ``onnx_path``, also its ONNX
    file there (exported on the CPU for the frame's rig)."""
    cfg = load_config(config, overrides)
    torch.manual_seed(0)
    model = build_detector(cfg.model, cfg.data.input_size).eval()
    batch = random_batch(cfg.model, cfg.data.input_size, 1)
    case = LatencyCase(preset, cfg, model, batch)
    if onnx_path is not None:
        names = [f"cam{n}" for n in range(batch["imgs"].shape[1])]
        export_detector(model, batch, cfg, names, onnx_path, {"benchmark": f"latency {preset}, random weights (seed 0)"})
        case.onnx = Path(onnx_path)
    case.model = model.to(device)
    case.batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
    return case


def _sync(device: torch.device) -> Callable[[], None]:
    return (lambda: torch.cuda.synchronize(device)) if device.type == "cuda" else (lambda: None)


def _backend(case: LatencyCase, backend: str, threads: int) -> Backend:
    """``backend`` (:data:`BACKENDS`) on ``case``: the timed network call, the post-processing of its output,
    and where the network runs."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown latency backend {backend!r}; available: {', '.join(BACKENDS)}")
    model, batch = case.model, case.batch
    device = batch["imgs"].device
    if backend == "eager":
        return Backend(lambda: model(batch), lambda preds: model.predict(batch, preds), device, _sync(device))
    if backend == "eager_static":
        graph = StaticBEVDepth(model, batch).eval()

        def post_static(maps: Sequence[torch.Tensor]) -> Any:
            return model.predict(batch, {"task_outputs": maps_by_task(graph.names, maps)})
        return Backend(lambda: graph(batch["imgs"]), post_static, device, _sync(device))
    if backend == "runtime":  # the torch-free runtime: the same file, numpy decoding (CPU)
        if case.onnx is None:
            raise ValueError(f"latency {case.preset}: the runtime backend needs the exported file (build_case onnx_path)")
        deploy = Runtime(case.onnx, threads=threads)
        pixels = input_images(batch["imgs"].cpu(), case.cfg.data.img_mean, case.cfg.data.img_std)
        return Backend(lambda: deploy.network(pixels), lambda maps: [deploy.decode(maps)], torch.device("cpu"))
    runtime = _runtime(case, device, threads)
    imgs = runtime.check_batch({k: v.cpu() if isinstance(v, torch.Tensor) else v for k, v in batch.items()})
    cuda = "CUDAExecutionProvider" in runtime.session.get_providers()
    return Backend(lambda: runtime.network(imgs), runtime.decode, torch.device("cuda" if cuda else "cpu"))


@torch.no_grad()
def measure(case: LatencyCase, backends: Sequence[str], frames: int = 50, warmup: int = 5,
            threads: Optional[int] = None) -> dict[str, dict[str, Any]]:
    """Time ``backends`` (:data:`BACKENDS`) on ``case``, interleaved (:func:`time_rounds`): per backend
    ``{<metric>_ms: (median, p90)}`` for network, post and total, plus ``device``, ``threads``, ``frames``,
    ``warmup`` and ``boxes`` (after the score threshold)."""
    threads = int(threads or torch.get_num_threads())
    torch.set_num_threads(threads)
    ready = {name: _backend(case, name, threads) for name in backends}
    times = time_rounds(ready, frames, warmup)
    results = {}
    for name, backend in ready.items():
        dets = backend.post(backend.network())
        r: dict[str, Any] = {f"{m}_ms": percentiles(times[name][m]) for m in METRICS}
        r.update(device=str(backend.device), threads=threads, frames=frames, warmup=warmup,
                 boxes=int(sum(int((d["scores"] >= case.cfg.model.head.score_threshold).sum()) for d in dets)))
        results[name] = r
    return results


def _runtime(case: LatencyCase, device: torch.device, threads: int) -> OnnxDetector:
    """ONNX Runtime on the case's file: CPU, or CUDA when ``device`` is and onnxruntime-gpu provides it."""
    if case.onnx is None:
        raise ValueError(f"latency {case.preset}: the onnxruntime backend needs the exported file (build_case onnx_path)")
    providers = ["CPUExecutionProvider"]
    if device.type == "cuda":
        if "CUDAExecutionProvider" not in import_onnxruntime().get_available_providers():
            raise RuntimeError("ONNX Runtime has no CUDAExecutionProvider here (pip install onnxruntime-gpu)")
        providers = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    return OnnxDetector(case.onnx, threads=threads, providers=providers)


def case_label(case: LatencyCase, backend: str, result: dict[str, Any]) -> str:
    """The row name: preset, input, cameras, batch, backend, device, threads, frames after warm-up."""
    H, W = case.cfg.data.input_size
    return (f"latency {case.preset} ({H}x{W}, {case.cfg.model.num_cameras} cams, batch 1), {backend} on "
            f"{result['device']}, {result['threads']} threads, {result['frames']} frames after {result['warmup']} warm-up, interleaved")


def latency_rows(case: LatencyCase, backends: Sequence[str], frames: int = 50, warmup: int = 5,
                 threads: Optional[int] = None) -> tuple[list[tuple[str, str, Any]], dict[str, dict[str, Any]]]:
    """The rows of ``backends`` on ``case`` (median and p90 of network / post / total, ms; the boxes) and the
    results by backend (:func:`measure`)."""
    log.info("latency %s: %s interleaved, %d frames after %d warm-up", case.preset, ", ".join(backends), frames, warmup)
    results = measure(case, backends, frames, warmup, threads)
    rows: list[tuple[str, str, Any]] = []
    for backend, r in results.items():
        name = case_label(case, backend, r)
        for m in METRICS:
            rows += [(name, f"{m}_ms_median", r[f"{m}_ms"][0]), (name, f"{m}_ms_p90", r[f"{m}_ms"][1])]
        rows.append((name, "boxes", r["boxes"]))
    return rows, results


def latency_goal_rows(case: LatencyCase, results: dict[str, dict[str, Any]], fast: str = "onnxruntime",
              slow: str = "eager") -> list[tuple[str, str, Any]]:
    """The goal of docs/benchmarks.md: ``fast``'s median total <= ``slow``'s at batch 1 (ratio and verdict)."""
    if fast not in results or slow not in results:
        return []
    a, b = results[fast]["total_ms"][0], results[slow]["total_ms"][0]
    name = f"latency goal {case.preset} on {results[fast]['device']}: {fast} total <= {slow} total (median, batch 1)"
    return [(name, f"{fast}_over_{slow}", a / b), (name, "meets_goal", bool(a <= b))]
