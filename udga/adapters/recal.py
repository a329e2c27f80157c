"""Label-free BatchNorm recalibration of a frozen base on target frames (AdaBN, Li et al. 2016).

A BatchNorm's running statistics are rig statistics: on a source rig whose cameras share their
intrinsics, the camera vector's BatchNorm learns a near-zero variance for them, and a target
rig's values arrive thousands of standard deviations out. :func:`recalibrate_batchnorm`
re-estimates the running mean and variance of every BatchNorm of the base (not of the adapter
branches) as the plain average over unlabelled target batches, and changes nothing else.

The source statistics are kept on the model (:data:`SOURCE_ATTR`), so the base is still
recognised as the same base (:func:`udga.adapters.checkpoint.base_fingerprint` reads them), and
removing the recalibration (loading the base alone, ``tools/eval.py --no-adapters``) restores the
source model bit for bit. Recalibrated statistics travel in an adapter checkpoint
(``bn_statistics``) or, without adapters, in a statistics-only file (:data:`FORMAT`, written and
read by :func:`udga.adapters.checkpoint.bnstats_state_dict` / ``load_bnstats_state_dict``).
"""

from __future__ import annotations

import re
from typing import Any, Callable, Iterable, Optional

import torch
from torch import nn

from udga.adapters.freeze import _FROZEN_FLAG, _adapter_branch_modules, set_frozen_bn_eval
from udga.utils import get_logger

__all__ = ["FORMAT", "SOURCE_ATTR", "base_batchnorms", "bn_statistics", "load_bn_statistics", "recalibrate_batchnorm",
           "source_statistics", "install_statistics"]

log = get_logger(__name__)

FORMAT = "udga-bnstats-v1"
SOURCE_ATTR = "_udga_source_bn"  # plain dict attribute of the root module: {name: tensor} of the base's own statistics
_BUFFERS = ("running_mean", "running_var", "num_batches_tracked")
BASE_LAYER = re.compile(r"(^|\.)base_layer(?=\.|$)")  # the wrapper's part of a module name (udga.adapters.wrapper)


def base_batchnorms(model: nn.Module) -> list[tuple[str, nn.modules.batchnorm._BatchNorm]]:
    """The BatchNorms of the base (outside adapter branches), by wrapper-free name (the same before and after injection)."""
    skip = _adapter_branch_modules(model)
    return [(BASE_LAYER.sub("", n).lstrip("."), m) for n, m in model.named_modules()
            if isinstance(m, nn.modules.batchnorm._BatchNorm) and id(m) not in skip and m.track_running_stats]


def bn_statistics(model: nn.Module) -> dict[str, torch.Tensor]:
    """``{"<bn>.running_mean" | ".running_var" | ".num_batches_tracked": tensor}`` of the base's BatchNorms (CPU copies)."""
    return {f"{name}.{b}": getattr(bn, b).detach().to("cpu").clone() for name, bn in base_batchnorms(model) for b in _BUFFERS}


def source_statistics(model: nn.Module) -> Optional[dict[str, torch.Tensor]]:
    """The base's own (source) statistics when the model was recalibrated, else None."""
    return getattr(model, SOURCE_ATTR, None)


def load_bn_statistics(model: nn.Module, stats: dict[str, torch.Tensor]) -> None:
    """Copy ``stats`` (:func:`bn_statistics` names) into the base's BatchNorms; every name must match."""
    own = {f"{name}.{b}": getattr(bn, b) for name, bn in base_batchnorms(model) for b in _BUFFERS}
    missing, unexpected = sorted(set(own) - set(stats)), sorted(set(stats) - set(own))
    if missing or unexpected:
        raise ValueError(f"BatchNorm statistics do not fit the model: missing {missing[:4]}, unexpected {unexpected[:4]}")
    with torch.no_grad():
        for key, dst in own.items():
            src = stats[key]
            if src.shape != dst.shape:
                raise ValueError(f"BatchNorm statistic {key!r}: shape {tuple(src.shape)} != the model's {tuple(dst.shape)}")
            dst.copy_(src.to(device=dst.device, dtype=dst.dtype))


def _keep_source(model: nn.Module) -> None:
    if source_statistics(model) is None:
        setattr(model, SOURCE_ATTR, bn_statistics(model))


@torch.no_grad()
def recalibrate_batchnorm(model: nn.Module, batches: Iterable[Any], forward: Callable[[nn.Module, Any], Any]) -> int:
    """Replace the base's BatchNorm running statistics by their plain average over ``batches``.

    ``forward(model, batch)`` runs the model on one batch (no labels are read). Everything else is
    untouched: parameters, adapter branches (kept in eval mode), and the model's training mode.
    Returns the number of batches used; zero batches is an error (the statistics would be empty).
    """
    bns = base_batchnorms(model)
    _keep_source(model)
    was_training = model.training
    saved = [(bn, bn.momentum) for _, bn in bns]
    frozen = [bn for _, bn in bns if getattr(bn, _FROZEN_FLAG, False)]  # their pre-hook would switch training off
    model.eval()
    for _, bn in bns:
        bn.reset_running_stats()
        bn.momentum = None  # cumulative moving average: every batch weighs the same
        bn.training = True
    for bn in frozen:
        setattr(bn, _FROZEN_FLAG, False)
    count = 0
    try:
        for batch in batches:
            forward(model, batch)
            count += 1
    finally:
        for bn in frozen:
            setattr(bn, _FROZEN_FLAG, True)
        for bn, momentum in saved:
            bn.momentum = momentum
        model.train(was_training)
        set_frozen_bn_eval(model)
    if count == 0:
        raise ValueError("recalibrate_batchnorm: no batches (give at least one unlabelled target frame)")
    log.info("recalibrated %d BatchNorms of the base on %d batches", len(bns), count)
    return count


def install_statistics(model: nn.Module, stats: dict[str, torch.Tensor]) -> None:
    """Load recalibrated ``stats``, keeping the model's current statistics as its source ones."""
    _keep_source(model)
    load_bn_statistics(model, stats)
