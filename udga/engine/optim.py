"""AdamW over the trainable parameters and the warm-up + step/cosine learning-rate schedule."""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn

__all__ = ["build_optimizer", "build_scheduler", "lr_factor"]


def build_optimizer(model: nn.Module, lr: float, weight_decay: float, betas: tuple[float, float] = (0.9, 0.999),
                    fused: bool = False) -> torch.optim.AdamW:
    """AdamW over ``requires_grad`` parameters only; no weight decay on biases and 1-D (norm) weights.

    ``fused`` (``optim.fused``): torch's fused AdamW kernel (CUDA, and CPU in recent torch); the
    same update as the default ``foreach`` implementation up to rounding.

    Raises:
        ValueError: when the model has no trainable parameter, or ``fused`` on parameters (device or
            dtype) that torch has no fused kernel for.
    """
    decay, no_decay = [], []
    for name, param in model.named_parameters():
        if not param.requires_grad:
            continue
        (no_decay if param.ndim <= 1 or name.endswith(".bias") else decay).append(param)
    if not decay and not no_decay:
        raise ValueError("the model has no trainable parameter (did adapter injection freeze everything?)")
    groups = [g for g in ({"params": decay, "weight_decay": weight_decay},
                          {"params": no_decay, "weight_decay": 0.0}) if g["params"]]
    if not fused:
        return torch.optim.AdamW(groups, lr=lr, betas=tuple(betas))
    kinds = ", ".join(sorted({f"{p.device.type} {p.dtype}" for p in decay + no_decay}))
    supported = _fused_devices()
    if any(p.device.type not in supported or not p.is_floating_point() for p in decay + no_decay):
        raise ValueError(f"optim.fused=true: no fused AdamW for parameters on {kinds} (torch has fused kernels on "
                         f"{', '.join(sorted(supported))}, floating point only); set optim.fused=false")
    try:
        return torch.optim.AdamW(groups, lr=lr, betas=tuple(betas), fused=True)
    except RuntimeError as err:  # torch's own check of what it has fused kernels for
        raise ValueError(f"optim.fused=true: no fused AdamW for parameters on {kinds} ({err}); set optim.fused=false") from err


def _fused_devices() -> set[str]:
    """Device types with torch's fused AdamW kernels (its own list where this torch exposes it)."""
    try:
        from torch.utils._foreach_utils import _get_fused_kernels_supported_devices
    except ImportError:  # a torch that moved the list: CUDA and CPU have had the kernels since torch 2.4
        return {"cuda", "cpu"}
    return set(_get_fused_kernels_supported_devices())


def lr_factor(it: int, total: int, schedule: str, warmup_iters: int, warmup_ratio: float, min_lr_ratio: float,
              milestones: Sequence[float], gamma: float) -> float:
    """Learning-rate multiplier at optimizer step ``it`` (0-based) of ``total``.

    Linear warm-up from ``warmup_ratio`` to 1 over ``warmup_iters``; then ``constant``,
    ``step`` (times ``gamma`` at each milestone, a fraction of ``total``) or ``cosine``
    (down to ``min_lr_ratio`` at ``total``).
    """
    if warmup_iters > 0 and it < warmup_iters:
        return warmup_ratio + (1.0 - warmup_ratio) * it / warmup_iters
    if schedule == "constant":
        return 1.0
    if schedule == "step":
        return gamma ** sum(1 for m in milestones if it >= m * total)
    if schedule == "cosine":
        span = max(1, total - warmup_iters)
        t = min(1.0, max(0.0, (it - warmup_iters) / span))
        return min_lr_ratio + (1.0 - min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * t))
    raise ValueError(f"unknown schedule {schedule!r} (step, cosine or constant)")


class _Factor:
    """The LambdaLR multiplier as an object, so its settings (plain data) go into the scheduler state."""

    def __init__(self, **kwargs) -> None:
        self.kwargs = kwargs

    def __call__(self, it: int) -> float:
        return lr_factor(it, **self.kwargs)


def build_scheduler(optimizer: torch.optim.Optimizer, total_iters: int, schedule: str, warmup_iters: int,
                    warmup_ratio: float, min_lr_ratio: float, milestones: Sequence[float],
                    gamma: float) -> torch.optim.lr_scheduler.LambdaLR:
    """A per-iteration ``LambdaLR`` implementing :func:`lr_factor` (call ``step()`` once per optimizer step)."""
    fn = _Factor(total=total_iters, schedule=schedule, warmup_iters=warmup_iters, warmup_ratio=warmup_ratio,
                 min_lr_ratio=min_lr_ratio, milestones=list(milestones), gamma=gamma)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, fn)
