"""Injecting adapters / SSF into any ``nn.Module`` by location, module type and name pattern.

The detector is never imported: a *location* (backbone, depthnet, bev_encoder, head) is a
list of module-name prefixes (``AdapterConfig.location_prefixes``), and inside it modules
are picked by class name (any class in the module's MRO), fnmatch patterns on the name
relative to the prefix, exclusions and, for convolutions, the kernel size.

Adapter parameters are always found by visiting the wrapper modules (``isinstance``), never
by matching parameter-name strings.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
from fnmatch import fnmatchcase
from typing import Iterator

from torch import nn

from udga.adapters.config import (
    ADAPTER_PRESETS,
    LOCATIONS,
    AdapterConfig,
    AdapterTargets,
    LocationPrefixes,
    LocationTargets,
    SSFTargets,
)
from udga.adapters.layer import AdapterLayer, match_device_dtype, build_adapter_branch
from udga.adapters.ssf import SSFLayer
from udga.adapters.wrapper import WrappedModule
from udga.utils import get_logger

__all__ = [
    "inject_adapters",
    "resolve_targets",
    "wrapper_modules",
    "adapter_named_parameters",
    "adapter_config_of",
    "location_of",
    "CONFIG_ATTR",
]

log = get_logger(__name__)

CONFIG_ATTR = "udga_adapter_config"  # attribute of the root model holding the injected AdapterConfig
WRAPPER_TYPES = (WrappedModule,)


def wrapper_modules(model: nn.Module) -> Iterator[tuple[str, nn.Module]]:
    """``(name, wrapper)`` for every AdapterLayer / SSFLayer in ``model``."""
    for name, module in model.named_modules():
        if isinstance(module, WRAPPER_TYPES):
            yield name, module


def adapter_named_parameters(model: nn.Module) -> Iterator[tuple[str, nn.Parameter]]:
    """The parameters that belong to adapters (the branch of AdapterLayer, γ/β of SSFLayer)."""
    for name, wrapper in wrapper_modules(model):
        if isinstance(wrapper, AdapterLayer):
            yield from wrapper.adapter.named_parameters(prefix=f"{name}.adapter")
        else:
            yield from wrapper.named_parameters(prefix=name, recurse=False)


def adapter_config_of(model: nn.Module) -> AdapterConfig | None:
    """The config ``inject_adapters`` used on ``model`` (None when nothing was injected)."""
    return getattr(model, CONFIG_ATTR, None)


def location_of(name: str, cfg: AdapterConfig) -> str | None:
    """The location whose prefix starts module/parameter ``name`` (first match), else None."""
    for loc in LOCATIONS:
        if any(name.startswith(p) for p in getattr(cfg.location_prefixes, loc)):
            return loc
    return None


def _type_ok(module: nn.Module, spec: LocationTargets) -> bool:
    if not any(cls.__name__ in spec.types for cls in type(module).__mro__):
        return False
    kernel = getattr(module, "kernel_size", None)
    if spec.kernel_sizes and kernel is not None:
        ks = tuple(kernel) if isinstance(kernel, (tuple, list)) else (kernel,)
        return all(k in spec.kernel_sizes for k in ks)
    return True


def _location_modules(model: nn.Module, loc: str, prefixes: list[str]) -> dict[str, tuple[str, nn.Module]]:
    """Full name -> (name relative to its prefix, module) of the modules under ``loc``'s prefixes."""
    found: dict[str, tuple[str, nn.Module]] = {}
    for name, module in model.named_modules():
        for p in prefixes:
            if name.startswith(p) and name != p:
                found[name] = (name[len(p):], module)
                break
    if not found:
        top = [n for n, _ in model.named_children()]
        close = difflib.get_close_matches(prefixes[0].rstrip("."), top, n=5, cutoff=0.3) if prefixes else []
        raise ValueError(
            f"adapters: location {loc!r}: no module name starts with any of {prefixes}; "
            f"closest top-level modules: {close or top[:10]} (set adapters.location_prefixes.{loc})"
        )
    return found


def _match_pattern(loc: str, pattern: str, spec: LocationTargets, modules: dict[str, tuple[str, nn.Module]]) -> list[str]:
    hits = [
        full
        for full, (rel, module) in modules.items()
        if fnmatchcase(rel, pattern) and not any(fnmatchcase(rel, ex) for ex in spec.exclude) and _type_ok(module, spec)
    ]
    if not hits:
        names = [rel for rel, _ in modules.values()]
        typed = [rel for rel, m in modules.values() if _type_ok(m, spec)]
        nearby = difflib.get_close_matches(pattern.replace("*", ""), typed or names, n=8, cutoff=0.2) or (typed or names)[:8]
        raise ValueError(
            f"adapters: location {loc!r}: target pattern {pattern!r} (types {spec.types}, kernel_sizes "
            f"{spec.kernel_sizes or 'any'}, exclude {spec.exclude}) matches no module; nearby module names: {nearby}"
        )
    return hits


def resolve_targets(model: nn.Module, cfg: AdapterConfig) -> dict[str, str]:
    """Full module name -> location for every module the config wraps (sorted by name).

    Raises ValueError for an unknown location, a prefix or pattern that matches nothing
    (listing nearby names), or targets nested inside one another.
    """
    specs = cfg.adapter_targets if cfg.method == "adapter" else cfg.ssf_targets
    field_name = "adapter_targets" if cfg.method == "adapter" else "ssf_targets"
    chosen: dict[str, str] = {}
    for loc in cfg.targets:
        spec: LocationTargets = getattr(specs, loc)
        modules = _location_modules(model, loc, getattr(cfg.location_prefixes, loc))
        if not spec.patterns:
            raise ValueError(f"adapters.{field_name}.{loc}.patterns is empty: nothing to wrap in {loc!r}")
        for pattern in spec.patterns:
            for full in _match_pattern(loc, pattern, spec, modules):
                chosen.setdefault(full, loc)
    names = sorted(chosen)
    for a, b in zip(names, names[1:]):
        if b.startswith(a + "."):
            raise ValueError(f"adapters: overlapping targets: {a!r} contains {b!r}; narrow the patterns or types")
    return {n: chosen[n] for n in names}


def _build_wrapper(name: str, block: nn.Module, cfg: AdapterConfig) -> nn.Module:
    if cfg.method == "ssf":
        ssf = SSFLayer(block, name)
        ssf.training = block.training  # not .train(): that would recurse into the block
        return ssf
    down, up, mult = ADAPTER_PRESETS[cfg.preset]
    branch = build_adapter_branch(
        name,
        block,
        reduction=cfg.reduction,
        multiplier=cfg.hidden_multiplier or mult,
        r=cfg.r,
        down=cfg.project_down or down,
        up=cfg.project_up or up,
        kernel_size=cfg.kernel_size,
        activation=cfg.activation,
        skip=cfg.skip,
        linear_norm=cfg.linear_norm,
    )
    branch = match_device_dtype(branch, block)
    branch.train(block.training)
    wrapper = AdapterLayer(block, branch, name)
    wrapper.training = block.training  # not .train(): that would recurse into the block
    return wrapper


def inject_adapters(model: nn.Module, cfg: AdapterConfig) -> list[str]:
    """Wrap the targeted modules of ``model`` in place; returns the wrapped module names.

    ``method`` full_ft injects nothing (returns ``[]``). Injecting into a model that
    already holds adapters is an error. The config is kept on the model (``CONFIG_ATTR``)
    for :func:`udga.adapters.checkpoint.adapter_state_dict`.
    """
    if cfg.method == "full_ft":
        log.info("adapters: method %s, nothing injected", cfg.method)
        return []
    if not cfg.targets:
        raise ValueError(f"adapters.targets is empty: method {cfg.method} needs at least one location of {list(LOCATIONS)}")
    existing = next(wrapper_modules(model), None)
    if existing is not None or adapter_config_of(model) is not None:
        where = existing[0] if existing else "<config attribute>"
        raise ValueError(f"adapters: the model already holds injected adapters (at {where!r}); inject once per model")
    targets = resolve_targets(model, cfg)
    for name in targets:
        parent_name, _, child = name.rpartition(".")
        parent = model.get_submodule(parent_name) if parent_name else model
        block = getattr(parent, child)
        setattr(parent, child, _build_wrapper(name, block, cfg))
    setattr(model, CONFIG_ATTR, copy.deepcopy(cfg))
    per_loc = {loc: sum(1 for v in targets.values() if v == loc) for loc in cfg.targets}
    log.info("adapters: injected %d %s modules (preset %s): %s", len(targets), cfg.method, cfg.preset, per_loc)
    return list(targets)


def config_to_dict(cfg: AdapterConfig) -> dict:
    """A plain (YAML/JSON-safe) copy of ``cfg``."""
    return dataclasses.asdict(cfg)


def config_from_dict(tree: dict) -> AdapterConfig:
    """Inverse of :func:`config_to_dict` (nested LocationTargets rebuilt)."""
    tree = dict(tree)
    for key, cls in (("adapter_targets", AdapterTargets), ("ssf_targets", SSFTargets)):
        if key in tree:
            tree[key] = cls(**{loc: LocationTargets(**spec) for loc, spec in tree[key].items()})
    if "location_prefixes" in tree:
        tree["location_prefixes"] = LocationPrefixes(**tree["location_prefixes"])
    return AdapterConfig(**tree)
