"""Freezing the base model around the adapters, frozen BatchNorm, parameter counts, lr hint.

``mark_only_adapters_trainable`` sets ``requires_grad`` on adapter parameters only and
marks every BatchNorm outside the adapter branches as frozen. A frozen BatchNorm gets a
forward pre-hook that switches it to eval mode before each of its forwards, so its running
statistics never move even when the training loop calls ``model.train()`` every epoch
(:func:`set_frozen_bn_eval` does the same explicitly).
"""

from __future__ import annotations

from typing import Any

from torch import nn

from udga.adapters.config import AdapterConfig
from udga.adapters.inject import adapter_named_parameters, inject_adapters, wrapper_modules
from udga.adapters.layer import AdapterLayer
from udga.utils import get_logger
from udga.utils.tensors import parameter_counts

__all__ = [
    "mark_only_adapters_trainable",
    "set_frozen_bn_eval",
    "frozen_batchnorms",
    "trainable_parameters",
    "adapter_counts",
    "setup_adaptation",
    "lr_scale",
]

log = get_logger(__name__)

_FROZEN_FLAG = "_udga_frozen_bn"
_HOOKED_ATTR = "_udga_frozen_bn_hooked"  # a plain bool, so the model stays deep-copyable and picklable


def _frozen_bn_pre_hook(module: nn.Module, args: Any) -> None:
    if getattr(module, _FROZEN_FLAG, False) and module.training:
        module.training = False  # use the running statistics and do not update them


def _adapter_branch_modules(model: nn.Module) -> set[int]:
    ids: set[int] = set()
    for _, wrapper in wrapper_modules(model):
        if isinstance(wrapper, AdapterLayer):
            ids.update(id(m) for m in wrapper.adapter.modules())
    return ids


def frozen_batchnorms(model: nn.Module) -> list[str]:
    """Names of the BatchNorm modules marked frozen."""
    return [n for n, m in model.named_modules() if getattr(m, _FROZEN_FLAG, False)]


def set_frozen_bn_eval(model: nn.Module) -> int:
    """Put every frozen BatchNorm in eval mode now; returns how many."""
    count = 0
    for _, module in model.named_modules():
        if getattr(module, _FROZEN_FLAG, False):
            module.training = False
            count += 1
    return count


def mark_only_adapters_trainable(model: nn.Module) -> dict[str, int | float]:
    """Freeze everything but the adapters (incl. BatchNorm statistics of frozen parts).

    Returns :func:`adapter_counts` of the result and logs it. Raises ValueError when
    ``model`` holds no adapters.
    """
    if next(wrapper_modules(model), None) is None:
        raise ValueError("mark_only_adapters_trainable: the model holds no adapters; call inject_adapters first")
    for p in model.parameters():
        p.requires_grad_(False)
    for _, p in adapter_named_parameters(model):
        p.requires_grad_(True)
    in_branch = _adapter_branch_modules(model)
    for _, module in model.named_modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm) and id(module) not in in_branch:
            setattr(module, _FROZEN_FLAG, True)
            if not getattr(module, _HOOKED_ATTR, False):
                module.register_forward_pre_hook(_frozen_bn_pre_hook)
                setattr(module, _HOOKED_ATTR, True)
    set_frozen_bn_eval(model)
    counts = adapter_counts(model)
    log.info(
        "adapters: trainable %d / total %d parameters (%.1f%%); %d frozen BatchNorms kept in eval mode",
        counts["trainable"], counts["total"], 100.0 * counts["trainable_fraction"], len(frozen_batchnorms(model)),
    )
    return counts


def trainable_parameters(model: nn.Module) -> list[nn.Parameter]:
    """The parameters with ``requires_grad`` (build the optimiser from these only)."""
    return [p for p in model.parameters() if p.requires_grad]


def adapter_counts(model: nn.Module) -> dict[str, int | float]:
    """:func:`udga.utils.tensors.parameter_counts` (``total``, ``trainable``) with the ``adapter``
    parameter count and the ``trainable_fraction``."""
    counts: dict[str, int | float] = dict(parameter_counts(model))
    counts["adapter"] = sum(p.numel() for _, p in adapter_named_parameters(model))
    counts["trainable_fraction"] = counts["trainable"] / max(counts["total"], 1)
    return counts


def setup_adaptation(model: nn.Module, cfg: AdapterConfig) -> list[str]:
    """Apply ``cfg.method`` to ``model``: inject and freeze (adapter, ssf) or train everything.

    Returns the wrapped module names (``[]`` for full_ft) and logs the counts.
    """
    names = inject_adapters(model, cfg)
    if cfg.method in ("adapter", "ssf"):
        mark_only_adapters_trainable(model)
    else:
        for p in model.parameters():
            p.requires_grad_(True)
        counts = adapter_counts(model)
        log.info("adapters: method %s, all %d parameters trainable", cfg.method, counts["total"])
    return names


def lr_scale(cfg: AdapterConfig, num_trainable: int) -> float:
    """Multiplier for the base learning rate: ``(lr_reference_params / num_trainable) ** p``.

    ``p`` is 0 (none), 0.5 (inverse_sqrt) or 1 (inverse): fewer trainable parameters, a
    larger step, the trend of the paper's per-method grid search.
    """
    if num_trainable <= 0:
        raise ValueError(f"lr_scale: num_trainable must be > 0, got {num_trainable}")
    power = {"none": 0.0, "inverse_sqrt": 0.5, "inverse": 1.0}[cfg.lr_scaling]
    return float((cfg.lr_reference_params / num_trainable) ** power)
