"""Parameter counts per location (trainable / total), for docs/benchmarks.md."""

from __future__ import annotations

import copy
import dataclasses
from typing import Sequence

from torch import nn

from udga.adapters.config import LOCATIONS, AdapterConfig
from udga.adapters.freeze import setup_adaptation
from udga.adapters.inject import adapter_named_parameters, location_of

__all__ = ["parameter_table", "method_parameter_counts"]


def parameter_table(model: nn.Module, cfg: AdapterConfig) -> dict[str, dict[str, int]]:
    """``{location: {"total", "trainable", "adapter"}}`` plus ``"other"`` and ``"all"`` rows.

    A parameter belongs to the first location whose prefix starts its name
    (``cfg.location_prefixes``); the rest is ``"other"``. Call it after
    ``mark_only_adapters_trainable`` (or ``setup_adaptation``) for the trainable column.
    """
    adapter_ids = {id(p) for _, p in adapter_named_parameters(model)}
    rows: dict[str, dict[str, int]] = {loc: {"total": 0, "trainable": 0, "adapter": 0} for loc in LOCATIONS}
    rows["other"] = {"total": 0, "trainable": 0, "adapter": 0}
    for name, p in model.named_parameters():
        row = rows[location_of(name, cfg) or "other"]
        row["total"] += p.numel()
        row["trainable"] += p.numel() if p.requires_grad else 0
        row["adapter"] += p.numel() if id(p) in adapter_ids else 0
    rows["all"] = {k: sum(r[k] for r in rows.values()) for k in ("total", "trainable", "adapter")}
    return rows


def method_parameter_counts(
    model: nn.Module, cfg: AdapterConfig, variants: Sequence[tuple[str, str]]
) -> dict[str, dict[str, dict[str, int]]]:
    """:func:`parameter_table` for each ``(method, preset)`` applied to a copy of ``model``.

    ``model`` is left untouched; build it on the meta device (``with torch.device("meta")``)
    to count a large preset without allocating it. Keys are ``"method/preset"``.
    """
    out = {}
    for method, preset in variants:
        variant = dataclasses.replace(cfg, method=method, preset=preset)
        copied = copy.deepcopy(model)
        setup_adaptation(copied, variant)
        out[f"{method}/{preset}"] = parameter_table(copied, variant)
        del copied
    return out
