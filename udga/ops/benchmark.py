"""Benchmarks of the ops against the implementation beside them (forward + backward):
:func:`udga.ops.voxel_pool` against LSS's QuickCumsum, and :func:`udga.ops.deform_attn.deformable_attention`
(one ``grid_sample`` per level) against its plain reference.

``benchmark_voxel_pool()`` and ``benchmark_deform_attn()`` return dicts of numbers (medians in
milliseconds, peak extra memory in MiB, ratios). Peak extra memory is the highest allocator total during one
forward + backward above the total before it, read from the PyTorch profiler's memory
events (CPU allocator on CPU, CUDA caching allocator on CUDA), so both ops are measured the
same way in the same process.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from typing import Callable, Sequence

import torch

from udga.ops.deform_attn import deformable_attention, deformable_attention_reference
from udga.ops.voxel_pool import quick_cumsum_pool, voxel_pool
from udga.utils import get_logger

__all__ = ["benchmark_deform_attn", "benchmark_voxel_pool", "make_deform_inputs", "make_pool_inputs"]

logger = get_logger(__name__)

PoolFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, tuple[int, int]], torch.Tensor]


def make_pool_inputs(
    B: int = 1, N: int = 6, D: int = 112, H: int = 16, W: int = 44, C: int = 80,
    grid: tuple[int, int] = (128, 128), device: str | torch.device = "cpu", seed: int = 0,
) -> dict:
    """Random inputs at BEVDepth's size: softmax depth, context, coords with ~10% outside the grid."""
    gen = torch.Generator().manual_seed(seed)
    X, Y = grid
    depth = torch.rand(B, N, D, H, W, generator=gen).softmax(2)
    context = torch.randn(B, N, C, H, W, generator=gen)
    cx = torch.randint(-X // 20, X + X // 20, (B, N, D, H, W), generator=gen)
    cy = torch.randint(-Y // 20, Y + Y // 20, (B, N, D, H, W), generator=gen)
    coords = torch.stack([cx, cy], -1)  # [B, N, D, H, W, 2]
    return {"depth": depth.to(device), "context": context.to(device), "coords": coords.to(device), "grid": grid}


def _step(fn: Callable[..., torch.Tensor], inputs: dict, args: Sequence[str], leaves: Sequence[str]) -> Callable[[], None]:
    """One forward + backward of ``fn(*inputs[a] for a in args)``; the ``leaves`` are fresh copies that take gradients."""
    def step() -> None:
        out = fn(*(inputs[a].detach().requires_grad_(True) if a in leaves else inputs[a] for a in args))
        out.backward(torch.ones_like(out))
    return step


POOL_ARGS, POOL_LEAVES = ("depth", "context", "coords", "grid"), ("depth", "context")
DEFORM_ARGS, DEFORM_LEAVES = ("value", "shapes", "locations", "weights"), ("value", "locations", "weights")


def _compare(ours: Callable[..., torch.Tensor], theirs: Callable[..., torch.Tensor], names: tuple[str, str], inputs: dict,
             args: Sequence[str], leaves: Sequence[str], device: torch.device, repeats: int, warmup: int) -> dict:
    """``max_abs_diff`` of the two forwards, then per implementation ``<name>_ms`` (median forward + backward) and
    ``<name>_peak_mib``, and ``speedup`` (theirs / ours time) and ``memory_ratio`` (ours / theirs memory)."""
    values = [inputs[a] for a in args]
    result = {"max_abs_diff": float((ours(*values) - theirs(*values)).abs().max())}
    for name, fn in zip(names, (ours, theirs)):
        step = _step(fn, inputs, args, leaves)
        result[f"{name}_ms"] = _median_ms(step, device, repeats, warmup)
        result[f"{name}_peak_mib"] = _peak_extra_mib(step, device)
    result["speedup"] = result[f"{names[1]}_ms"] / result[f"{names[0]}_ms"]
    result["memory_ratio"] = result[f"{names[0]}_peak_mib"] / result[f"{names[1]}_peak_mib"]
    return result


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _median_ms(step: Callable[[], None], device: torch.device, repeats: int, warmup: int) -> float:
    for _ in range(warmup):
        step()
    times = []
    for _ in range(repeats):
        _sync(device)
        start = time.perf_counter()
        step()
        _sync(device)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def _peak_extra_mib(step: Callable[[], None], device: torch.device) -> float:
    """Highest allocator total above the starting total during one ``step()`` (a forward + backward), MiB."""
    activities = [torch.profiler.ProfilerActivity.CPU]
    if device.type == "cuda":
        activities.append(torch.profiler.ProfilerActivity.CUDA)
    with torch.profiler.profile(activities=activities, profile_memory=True) as prof:
        step()
        _sync(device)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "trace.json")
        prof.export_chrome_trace(path)
        with open(path, encoding="utf-8") as fh:
            trace = json.load(fh)
    want = "cuda" if device.type == "cuda" else "cpu"
    totals = []
    for event in trace.get("traceEvents", []):
        args = event.get("args", {})
        if event.get("name") != "[memory]" or "Total Allocated" not in args:
            continue
        kind = "cuda" if int(args.get("Device Type", 0)) == 1 else "cpu"
        if kind == want:
            totals.append((event["ts"], args["Total Allocated"] - args["Bytes"]))
            totals.append((event["ts"] + 1e-3, args["Total Allocated"]))
    if not totals:
        return float("nan")
    totals.sort()
    base = totals[0][1]
    return (max(t for _, t in totals) - base) / 2**20


def benchmark_voxel_pool(
    device: str | torch.device = "cpu", repeats: int = 10, warmup: int = 2, **sizes: int
) -> dict:
    """Forward + backward of voxel_pool vs QuickCumsum at BEVDepth's size (or ``sizes``).

    Returns:
        dict with ``voxel_pool_ms``, ``quick_cumsum_ms`` (medians), ``speedup``,
        ``voxel_pool_peak_mib``, ``quick_cumsum_peak_mib``, ``memory_ratio`` (ours / theirs),
        ``max_abs_diff`` (forward agreement) and the sizes used.
    """
    inputs = make_pool_inputs(device=device, **sizes)
    device = inputs["depth"].device
    result = {
        "device": str(torch.device(device)),
        "shape_BNDHWC": list(inputs["depth"].shape) + [inputs["context"].shape[2]],
        "grid": list(inputs["grid"]),
        **_compare(voxel_pool, quick_cumsum_pool, ("voxel_pool", "quick_cumsum"), inputs, POOL_ARGS, POOL_LEAVES,
                   device, repeats, warmup),
    }
    logger.info("voxel_pool benchmark: %s", result)
    return result


def make_deform_inputs(
    B: int = 6, Q: int = 2500, M: int = 8, Cd: int = 32, shapes: tuple[tuple[int, int], ...] = ((15, 25),),
    P: int = 8, device: str | torch.device = "cpu", seed: int = 0,
) -> dict:
    """Random inputs at the size of the paper-size BEVFormer's spatial cross-attention
    (configs/model/bevformer_tiny.yaml: 6 cameras x 50x50 BEV queries, 8 heads of 32 channels, one
    15x25 level of a 480x800 input at stride 32, 8 points): value ``[B, S, M, Cd]``, locations
    ``[B, Q, M, L, P, 2]`` with ~10 % outside ``[0, 1]``, softmax-ed weights ``[B, Q, M, L, P]``."""
    gen = torch.Generator().manual_seed(seed)
    S, L = sum(h * w for h, w in shapes), len(shapes)
    value = torch.randn(B, S, M, Cd, generator=gen)
    locations = torch.rand(B, Q, M, L, P, 2, generator=gen) * 1.1 - 0.05
    weights = torch.randn(B, Q, M, L * P, generator=gen).softmax(-1).view(B, Q, M, L, P)
    return {"value": value.to(device), "shapes": [tuple(s) for s in shapes], "locations": locations.to(device),
            "weights": weights.to(device)}


def benchmark_deform_attn(
    device: str | torch.device = "cpu", repeats: int = 10, warmup: int = 2, **sizes
) -> dict:
    """Forward + backward of :func:`deformable_attention` vs :func:`deformable_attention_reference` at the
    paper-size BEVFormer's spatial cross-attention (or ``sizes``, the arguments of :func:`make_deform_inputs`).

    Returns:
        dict with ``grid_sample_ms``, ``reference_ms`` (medians), ``speedup``, ``grid_sample_peak_mib``,
        ``reference_peak_mib``, ``memory_ratio`` (fast / reference), ``max_abs_diff`` (forward agreement)
        and the shape ``[B, Q, M, Cd, L, P]``.
    """
    inputs = make_deform_inputs(device=device, **sizes)
    device = inputs["value"].device
    B, Q, M, L, P, _ = inputs["locations"].shape
    result = {
        "device": str(device),
        "shape_BQMCdLP": [B, Q, M, inputs["value"].shape[-1], L, P],
        **_compare(deformable_attention, deformable_attention_reference, ("grid_sample", "reference"), inputs,
                   DEFORM_ARGS, DEFORM_LEAVES, device, repeats, warmup),
    }
    logger.info("deformable attention benchmark: %s", result)
    return result
