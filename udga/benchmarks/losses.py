"""Speed of L_ov + L_p relative to a training step (goal: they add at most 25 %).

``benchmark_dg_losses`` times forward + backward of the DG losses on inputs of a given
shape (a ring rig of ``num_cameras`` cameras with realistic overlaps, random depth
logits, random images) and, when the caller passes ``step_fn`` (one training step of the
CPU preset *without* the DG losses; the lead wires it in ``tools/benchmark.py``), times
that too and reports the overhead ratio. ``benchmark_photometric_error`` times L_p's per-pixel error
(chunked) against its one-pass reference on the synthetic DG step's pair maps. Returns plain numbers; no assertions.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Optional

import numpy as np
import torch

from udga.geometry import camera_to_ego_from_mount
from udga.losses.config import PhotometricConfig
from udga.losses.dg import DGLosses
from udga.losses.photometric import photometric_error, photometric_error_reference

__all__ = ["ring_rig", "benchmark_dg_losses", "benchmark_photometric_error"]


def ring_rig(num_cameras: int, input_hw: tuple[int, int], hfov_deg: Optional[float] = None, device: str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """Intrinsics [N, 3, 3] (input pixels) and cam2ego [N, 4, 4] of N cameras evenly spaced on a ring.

    The default field of view is 1.2x the spacing (capped at 120 degrees): neighbours overlap.
    """
    H, W = input_hw
    hfov_deg = hfov_deg if hfov_deg is not None else min(1.2 * 360.0 / num_cameras, 120.0)
    f = (W / 2) / math.tan(math.radians(hfov_deg) / 2)
    K = torch.tensor([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]], dtype=torch.float32)
    mounts = []
    for k in range(num_cameras):
        yaw = 2 * math.pi * k / num_cameras
        mounts.append(camera_to_ego_from_mount(1.0 + 0.5 * math.cos(yaw), 0.5 * math.sin(yaw), 1.6, 0.0, 0.0, yaw))
    return K.expand(num_cameras, 3, 3).to(device), torch.tensor(np.stack(mounts), dtype=torch.float32, device=device)


def _time(fn: Callable[[], None], repeats: int, warmup: int, device: torch.device) -> float:
    """Median wall time of fn() in milliseconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        t0 = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        times.append((time.perf_counter() - t0) * 1000)
    return sorted(times)[len(times) // 2]


def benchmark_dg_losses(
    losses: Optional[DGLosses] = None, batch_size: int = 1, num_cameras: int = 6, input_hw: tuple[int, int] = (256, 704),
    stride: int = 16, depth_bins: tuple[float, float, float] = (2.0, 58.0, 0.5), step_fn: Optional[Callable[[], None]] = None,
    repeats: int = 5, warmup: int = 1, device: str = "cpu", with_prev: bool = False,
) -> dict[str, float]:
    """Time forward + backward of the DG losses (and optionally a training step).

    Args:
        losses: the configured losses; default: expected L_ov (λ 1) + L_p (λ 2), temporal pairs on.
        step_fn: one training step without the DG losses; its time is the baseline.
        with_prev: also feed a previous frame (temporal pairs, prev depth).
    Returns:
        ``dg_ms`` (median ms of loss forward + backward), ``pairs`` (spatial ordered pairs),
        and with ``step_fn``: ``step_ms`` and ``overhead_frac = dg_ms / step_ms`` (goal <= 0.25).
    """
    dev = torch.device(device)
    losses = losses or DGLosses(depth_bins, overlap=True, photometric=True,  # L_p without the masks of the config
                                photometric_config=PhotometricConfig(auto_mask=False, mask_padding=False))
    B, N, (H, W) = batch_size, num_cameras, input_hw
    h, w = H // stride, W // stride
    D = round((depth_bins[1] - depth_bins[0]) / depth_bins[2])
    K, c2e = ring_rig(N, input_hw, device=device)
    geo = dict(intrinsics=K.expand(B, N, 3, 3), cam2ego=c2e.expand(B, N, 4, 4),
               img_aug=torch.eye(3, device=dev).expand(B, N, 3, 3), bev_aug=torch.eye(4, device=dev).expand(B, 4, 4))
    gen = torch.Generator(device="cpu").manual_seed(0)
    logits = torch.randn(B, N, D, h, w, generator=gen).to(dev).requires_grad_(True)
    images = torch.rand(B, N, 3, H, W, generator=gen).to(dev)
    centres = depth_bins[0] + (torch.arange(D, device=dev) + 0.5) * depth_bins[2]
    prev = None
    if with_prev:
        prev = dict(intrinsics=geo["intrinsics"], cam2ego=geo["cam2ego"], img_aug=geo["img_aug"], images=images.flip(-1),
                    cur_from_prev=torch.eye(4, device=dev).expand(B, 4, 4), valid=torch.ones(B, dtype=torch.bool, device=dev))
    stats: dict[str, float] = {}

    def run() -> None:
        depth = (logits.softmax(2) * centres[:, None, None]).sum(2)  # [B, N, h, w]
        if prev is not None:
            prev["depth"], prev["depth_logits"] = depth.detach().flip(-1), logits.detach().flip(-1)
        out = losses(depth, **geo, images=images, depth_logits=logits, prev=prev)
        stats["pairs"] = float(out["ov_pairs"])
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        logits.grad = None

    stats["dg_ms"] = _time(run, repeats, warmup, dev)
    if step_fn is not None:
        stats["step_ms"] = _time(step_fn, repeats, warmup, dev)
        stats["overhead_frac"] = stats["dg_ms"] / max(stats["step_ms"], 1e-9)
    return stats


def benchmark_photometric_error(shape: tuple[int, ...] = (2, 24, 3, 64, 160), repeats: int = 7) -> dict[str, float]:
    """Median ms of forward + backward of :func:`photometric_error` (chunked) and of its one-pass reference on
    random images ``shape`` (default: the synthetic DG step's 2 samples x 24 ordered pairs at 64x160), interleaved;
    ``identical``: the two gave the same errors and gradients to the bit."""
    gen = torch.Generator().manual_seed(0)
    x, y0 = torch.rand(shape, generator=gen), torch.rand(shape, generator=gen)

    def run(fn: Callable) -> tuple[float, torch.Tensor, torch.Tensor]:
        y = y0.clone().requires_grad_(True)
        start = time.perf_counter()
        pe = fn(x, y, 0.85)
        pe.sum().backward()
        return time.perf_counter() - start, pe.detach(), y.grad

    times: dict[str, list[float]] = {"chunked": [], "reference": []}
    identical = True
    for _ in range(repeats):
        t_c, pe_c, g_c = run(photometric_error)
        t_r, pe_r, g_r = run(photometric_error_reference)
        times["chunked"].append(t_c)
        times["reference"].append(t_r)
        identical &= bool(torch.equal(pe_c, pe_r) and torch.equal(g_c, g_r))
    med = {k: 1000 * float(np.median(v)) for k, v in times.items()}
    return {"chunked_ms": med["chunked"], "reference_ms": med["reference"], "speedup": med["reference"] / med["chunked"],
            "identical": identical, "threads": torch.get_num_threads()}
