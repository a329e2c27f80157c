"""Speed figures of the whole system, each a function returning a dict of numbers.

- :func:`benchmark_training`: samples/s and peak memory of the engine's full training step
  (forward, the Eq. 8 loss incl. L_ov + L_p, backward, AdamW, AMP on CUDA) of a model preset
  on the detector package's contract batch (``udga.benchmarks.model.random_batch``);
- :func:`benchmark_training_isolated`: the same in a fresh process (a per-preset peak memory);
- :func:`benchmark_dg_overhead`: the L_ov + L_p share of a training step (DG losses on vs off);
- :func:`benchmark_data_loading`: samples/s of the real dataset + DataLoader by worker count;
- :func:`adapter_parameter_counts`: trainable / total parameters per location of a preset;
- :func:`machine_description` and :func:`benchmark_markdown` for ``docs/benchmarks.md``.

``tools/benchmark.py`` adds the other packages' functions (detector-only step, voxel_pool vs
QuickCumsum, evaluation, DG losses, synthetic generation). No assertions: these are measurements.
"""

from __future__ import annotations

import os
import platform
import resource
import time
from typing import Any, Callable, Optional, Sequence

import torch

from udga.adapters.report import method_parameter_counts
from udga.data.build import build_dataloader
from udga.engine.levers import apply_model_levers
from udga.engine.losses import make_detector_loss_fn
from udga.engine.optim import build_optimizer
from udga.engine.build import train_dataset
from udga.engine.schema import load_config
from udga.losses.dg import build_dg_losses
from udga.losses.objective import loss_weights
from udga.benchmarks.model import random_batch
from udga.models.build import build_detector
from udga.utils import get_logger
from udga.utils.markdown import markdown_table
from udga.utils.tensors import parameter_counts

logger = get_logger(__name__)

__all__ = ["benchmark_training", "benchmark_training_isolated", "benchmark_dg_overhead", "benchmark_data_loading",
           "adapter_parameter_counts", "machine_description", "benchmark_markdown"]


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _peak_memory_mib(device: torch.device) -> float:
    """CUDA: the allocator's peak. CPU: the peak RSS of this process image (Linux ``VmHWM``, which,
    unlike ``ru_maxrss``, does not carry the parent's peak over fork + exec)."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    try:
        with open("/proc/self/status", encoding="utf-8") as f:
            kib = next((float(ln.split()[1]) for ln in f if ln.startswith("VmHWM:")), None)
    except OSError:
        kib = None
    return (kib if kib is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024.0  # KiB -> MiB


def _reset_peak_memory(device: torch.device) -> None:
    """Start a new peak: the CUDA allocator's, or on Linux the RSS high-water mark (``clear_refs`` 5)."""
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
        return
    try:
        with open("/proc/self/clear_refs", "w", encoding="utf-8") as f:
            f.write("5")
    except OSError:
        pass  # not Linux / not allowed: the peak is the process's


def _step_runner(model: torch.nn.Module, opt: torch.optim.Optimizer, dev: torch.device,
                 amp: str) -> Callable[[Callable, dict], float]:
    """``run(loss_fn, batch) -> seconds`` of one full step: forward + loss, backward, AdamW (AMP per ``amp``)."""
    dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(amp)
    scaler = torch.amp.GradScaler("cuda", enabled=dtype is torch.float16)

    def run(loss_fn: Callable, batch: dict) -> float:
        _sync(dev)
        t0 = time.perf_counter()
        with torch.autocast(dev.type, dtype=dtype, enabled=dtype is not None):
            terms = loss_fn(model, batch)
        scaler.scale(sum(v for k, v in terms.items() if k.startswith("loss"))).backward()
        scaler.step(opt)
        scaler.update()
        opt.zero_grad(set_to_none=True)
        _sync(dev)
        return time.perf_counter() - t0
    return run


def _setup(cfg: Any, dev: torch.device, batch_size: int) -> tuple[torch.nn.Module, torch.optim.Optimizer, dict]:
    """The detector of ``cfg`` (train mode, with the ``train`` speed levers), its AdamW (``optim.fused``) and a
    contract batch of ``batch_size`` on ``dev``."""
    model = apply_model_levers(build_detector(cfg.model, cfg.data.input_size).to(dev).train(), cfg.train)  # as the trainer does
    opt = build_optimizer(model, cfg.optim.lr, cfg.optim.weight_decay, fused=cfg.optim.fused)
    return model, opt, random_batch(cfg.model, cfg.data.input_size, batch_size, device=dev)


def _loss_fn(cfg: Any, loss_cfg: Any) -> Callable:
    dg = build_dg_losses(loss_cfg, depth_bins=tuple(cfg.model.depth_bins))
    return make_detector_loss_fn(dg, loss_weights(loss_cfg), cfg.data.img_mean, cfg.data.img_std)


def _median(values: Sequence[float]) -> float:
    return float(sorted(values)[len(values) // 2])


def benchmark_training(cfg: Any, device: str = "cpu", steps: int = 5, warmup: int = 2,
                       batch_size: Optional[int] = None) -> dict[str, Any]:
    """The engine's training step for ``cfg`` (model, loss and optim sections) on a contract batch.

    Returns ``samples_per_s``, ``step_ms`` (median), ``peak_mem_mib`` (CUDA: allocator peak;
    CPU: peak RSS since the start, where Linux allows resetting it, else of the process: see
    :func:`benchmark_training_isolated`), ``baseline_mem_mib`` (the same before the model is built), ``params_m``, ``amp`` and the batch shape.
    """
    dev = torch.device(device)
    B = batch_size or cfg.data.batch_size
    _reset_peak_memory(dev)
    baseline = _peak_memory_mib(dev)
    model, opt, batch = _setup(cfg, dev, B)
    amp = cfg.train.amp if dev.type == "cuda" else "off"
    run, loss_fn = _step_runner(model, opt, dev, amp), _loss_fn(cfg, cfg.loss)
    times = [run(loss_fn, batch) for _ in range(warmup + steps)][warmup:]
    step = _median(times)
    return {"samples_per_s": B / step, "step_ms": 1000 * step, "peak_mem_mib": _peak_memory_mib(dev),
            "baseline_mem_mib": baseline, "params_m": parameter_counts(model)["total"] / 1e6, "amp": amp,
            "batch_size": B, "input": list(cfg.data.input_size), "cameras": cfg.model.num_cameras, "device": str(dev)}


def _isolated_training(config: str, overrides: list[str], kwargs: dict) -> dict[str, Any]:
    return benchmark_training(load_config(config, overrides), **kwargs)


def benchmark_training_isolated(config: str | os.PathLike, overrides: Sequence[str] = (), **kwargs: Any) -> dict[str, Any]:
    """:func:`benchmark_training` of ``load_config(config, overrides)`` in a fresh (spawned) process,
    so that ``peak_mem_mib`` is this preset's alone, not the peak of everything run before."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_isolated_training, str(config), list(overrides), dict(kwargs)).result()


DG_OVERHEAD_TARGET = 0.25  # issue 6: L_ov + L_p may add at most 25 % to a training step


def benchmark_dg_overhead(cfg: Any, device: str = "cpu", repeats: int = 5, warmup: int = 1,
                          batch_size: Optional[int] = None) -> dict[str, Any]:
    """The cost of L_ov + L_p in a training step: the SAME model, optimizer and batch of ``cfg``,
    steps with ``cfg.loss`` (λ_ov / λ_p as configured, at least one > 0) and with λ_ov = λ_p = 0,
    interleaved (order alternating per repeat); medians of ``repeats`` each.

    Returns ``step_ms_dg_on``, ``step_ms_dg_off``, ``dg_overhead_frac`` (on / off - 1),
    ``target_frac`` and ``meets_target`` (overhead <= target), ``repeats``.
    """
    from dataclasses import replace

    if cfg.loss.overlap_weight <= 0 and cfg.loss.photometric_weight <= 0:
        raise ValueError("benchmark_dg_overhead: loss.overlap_weight and loss.photometric_weight are both 0; "
                         "set at least one > 0 (the DG step)")
    dev = torch.device(device)
    model, opt, batch = _setup(cfg, dev, batch_size or cfg.data.batch_size)
    run = _step_runner(model, opt, dev, cfg.train.amp if dev.type == "cuda" else "off")
    fns = {"on": _loss_fn(cfg, cfg.loss),
           "off": _loss_fn(cfg, replace(cfg.loss, overlap_weight=0.0, photometric_weight=0.0))}
    times: dict[str, list[float]] = {"on": [], "off": []}
    for i in range(warmup + repeats):
        for key in (("on", "off") if i % 2 == 0 else ("off", "on")):
            t = run(fns[key], batch)
            if i >= warmup:
                times[key].append(t)
    on, off = _median(times["on"]), _median(times["off"])
    frac = on / off - 1.0
    return {"step_ms_dg_on": 1000 * on, "step_ms_dg_off": 1000 * off, "dg_overhead_frac": frac,
            "target_frac": DG_OVERHEAD_TARGET, "meets_target": bool(frac <= DG_OVERHEAD_TARGET), "repeats": repeats}


def benchmark_data_loading(cfg: Any, workers: Sequence[int] = (0, 1, 2), batches: int = 30) -> dict[str, float]:
    """Samples/s of the configured training dataset through a DataLoader, per worker count.

    Workers are persistent (they survive the epoch wrap-around) and the first batch of each
    worker is not counted, so worker start-up is amortised out of the figure.
    """
    dataset = train_dataset(cfg)
    out = {}
    for nw in workers:
        loader = build_dataloader(dataset, cfg.data.batch_size, nw, shuffle=True, drop_last=True, persistent_workers=nw > 0)
        it, n = iter(loader), 0

        def next_batch():
            nonlocal it
            try:
                return next(it)
            except StopIteration:
                it = iter(loader)  # persistent workers: no new start-up
                return next(it)
        for _ in range(max(1, nw)):
            next_batch()  # worker start-up (one batch per worker) is not counted
        t0 = time.perf_counter()
        for _ in range(batches):
            next_batch()
            n += cfg.data.batch_size
        out[f"workers_{nw}"] = n / (time.perf_counter() - t0)
        del it, loader
    return out


def adapter_parameter_counts(cfg: Any, variants: Sequence[tuple[str, str, int]] = (
        ("adapter", "udga", 4), ("adapter", "udga", 8), ("ssf", "udga", 4))) -> dict[str, dict[str, dict[str, int]]]:
    """Trainable / total parameters per location (``udga.adapters.report.parameter_table``) of the
    detector of ``cfg.model`` (for ``data.input_size``) built on the meta device (nothing allocated), for each
    ``(method, preset, reduction)``; keys ``"method/preset/r<reduction>"``."""
    from dataclasses import replace

    with torch.device("meta"):
        model = build_detector(cfg.model, cfg.data.input_size)
    out = {}
    for method, preset, reduction in variants:
        counts = method_parameter_counts(model, replace(cfg.adapters, reduction=reduction), [(method, preset)])
        out[f"{method}/{preset}/r{reduction}"] = counts[f"{method}/{preset}"]
    return out


def machine_description(device: str = "cpu") -> dict[str, Any]:
    """CPU model, cores, memory, GPU, torch and the date: the header of a benchmark table."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem = float("nan")
    cuda = device.startswith("cuda") and torch.cuda.is_available()
    gpu = torch.cuda.get_device_name(0) if cuda else None
    gpu_mem = round(torch.cuda.get_device_properties(0).total_memory / 2**30, 1) if cuda else None
    return {"cpu": cpu, "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "memory_gib": round(mem, 1), "gpu": gpu, "gpu_memory_gib": gpu_mem, "cuda": torch.version.cuda if cuda else None,
            "torch": torch.__version__, "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "threads": torch.get_num_threads(),
            # other work on the machine distorts every timing: the 1-minute load when the table was made
            "load_avg_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None}


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def benchmark_markdown(rows: Sequence[tuple[str, str, Any]], machine: dict[str, Any], title: str) -> str:
    """Rows ``(benchmark, metric, value)`` as a markdown section with the machine description."""
    head = [f"## {title}", "", "Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items() if v is not None), ""]
    table = markdown_table(["benchmark", "metric", "value"], [(b, m, _fmt(v)) for b, m, v in rows])
    return "\n".join(head + [table]) + "\n"
