"""Adapter-only checkpoints and merging.

An adapter checkpoint is a dict (``torch.save``-able, loadable with ``weights_only=True``)::

    {"format": "udga-adapters-v1",
     "config": AdapterConfig as a plain dict,
     "tensors": {wrapper-relative name: tensor},   # adapter parameters and buffers only
     "base_sha256": hex or None,                    # SHA-256 of the base checkpoint file
     "base_fingerprint": hex,                       # SHA-256 of the frozen base tensors
     "rig_fingerprint": dict}                       # optional: the target rig (udga.adapters.bank)

A base recalibrated on the target (``udga.adapters.recal``) adds ``"bn_statistics"``: its
BatchNorm statistics, installed on load; the base's own statistics stay the fingerprinted ones.
Without adapters, the statistics travel alone in a ``udga-bnstats-v1`` file checked against the
base in the same way (:func:`bnstats_state_dict`, :func:`load_bnstats_state_dict`).

Loading checks the base twice: the file hash (when both sides name a file) and the
fingerprint of the model's own non-adapter tensors (always), so a wrong base is caught even
when no file is at hand. ``ignore_base_mismatch=True`` turns both into a warning.

Merging: SSF is affine after a linear op, so :func:`merge_and_unload` folds it exactly into
that op and removes the wrapper. The LEDA bottleneck has a BatchNorm, a non-linearity and
its own strided resampling in a parallel branch, so it cannot be folded into the block;
:func:`merged_checkpoint` instead gives one plain checkpoint of the whole injected model
(base + adapters + config) that :func:`load_merged_checkpoint` loads into a fresh model.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from torch import nn

from udga.adapters.config import AdapterConfig
from udga.adapters.inject import CONFIG_ATTR, adapter_config_of, config_from_dict, config_to_dict, inject_adapters, wrapper_modules
from udga.adapters.layer import AdapterLayer
from udga.adapters.recal import FORMAT as BNSTATS_FORMAT  # the statistics-only files written here
from udga.adapters.recal import BASE_LAYER, bn_statistics, install_statistics, source_statistics
from udga.adapters.ssf import SSFLayer, fold_ssf
from udga.utils import get_logger
from udga.utils.files import sha256_file

__all__ = [
    "FORMAT",
    "base_fingerprint",
    "adapter_state_dict",
    "load_adapter_state_dict",
    "save_adapter_checkpoint",
    "load_adapter_checkpoint",
    "merge_and_unload",
    "merged_checkpoint",
    "load_merged_checkpoint",
    "BaseMismatchError",
    "check_base",
    "bnstats_state_dict",
    "load_bnstats_state_dict",
]

log = get_logger(__name__)

FORMAT = "udga-adapters-v1"
MERGED_FORMAT = "udga-merged-v1"


class BaseMismatchError(ValueError):
    """The adapter checkpoint was trained on a different base model."""


def _adapter_tensor_names(model: nn.Module) -> dict[str, torch.Tensor]:
    out: dict[str, torch.Tensor] = {}
    for name, wrapper in wrapper_modules(model):
        if isinstance(wrapper, AdapterLayer):
            out.update(wrapper.adapter.state_dict(prefix=f"{name}.adapter."))
        else:
            out[f"{name}.scale"] = wrapper.scale
            out[f"{name}.shift"] = wrapper.shift
    return out


def _learned_base_state(model: nn.Module) -> dict[str, torch.Tensor]:
    """Parameters and BatchNorm running statistics outside the adapters, by wrapper-free name.

    Other buffers (frustum grids, bin centres, ...) are left out: they follow from the model
    config (e.g. the input size), not from training, and may differ between runs on one base.
    """
    skip = set(_adapter_tensor_names(model))
    state = {k: v for k, v in model.named_parameters() if k not in skip}
    for name, module in model.named_modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            for buf in ("running_mean", "running_var"):
                key = f"{name}.{buf}" if name else buf
                if getattr(module, buf, None) is not None and key not in skip:
                    state[key] = getattr(module, buf)
    state = {BASE_LAYER.sub("", k).lstrip("."): v for k, v in state.items()}
    source = source_statistics(model)  # a recalibrated base is still the same base: fingerprint its own statistics
    if source is not None:
        state.update({k: v for k, v in source.items() if k in state})
    return state


def base_fingerprint(model: nn.Module) -> str:
    """SHA-256 over the model's learned base state (see :func:`_learned_base_state`).

    The same for the plain model and for the model after injection; changes when any base
    weight or BatchNorm statistic changes.
    """
    digest = hashlib.sha256()
    state = _learned_base_state(model)
    for key in sorted(state):
        t = state[key].detach().to("cpu").contiguous().reshape(-1)
        digest.update(f"{key}|{t.dtype}|{tuple(state[key].shape)}|".encode())
        digest.update(t.view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def adapter_state_dict(model: nn.Module, base_checkpoint: str | os.PathLike | None = None,
                       rig_fingerprint: Optional[Mapping[str, Any]] = None) -> dict[str, Any]:
    """The adapter-only checkpoint of an injected ``model`` (see the module docstring).

    ``base_checkpoint``: the file the frozen base was loaded from (its SHA-256 is stored).
    ``rig_fingerprint``: the target rig's calibration (``RigFingerprint.to_dict()`` of
    :mod:`udga.adapters.bank`), stored for the adapter bank.
    """
    cfg = adapter_config_of(model)
    if cfg is None or next(wrapper_modules(model), None) is None:
        raise ValueError("adapter_state_dict: the model holds no adapters (method full_ft: save the whole model)")
    out = {
        "format": FORMAT,
        "config": config_to_dict(cfg),
        "tensors": {k: v.detach().to("cpu").clone() for k, v in _adapter_tensor_names(model).items()},
        "base_sha256": sha256_file(base_checkpoint) if base_checkpoint is not None else None,
        "base_fingerprint": base_fingerprint(model),
    }
    if source_statistics(model) is not None:  # recalibrated on the target (udga.adapters.recal): the statistics travel along
        out["bn_statistics"] = bn_statistics(model)
    if rig_fingerprint is not None:
        out["rig_fingerprint"] = dict(rig_fingerprint)
    return out


def check_base(state: dict, model: nn.Module, base_checkpoint: str | os.PathLike | None, ignore: bool) -> None:
    problems = []
    if base_checkpoint is not None:
        if state.get("base_sha256") is None:
            log.warning("adapter checkpoint stores no base file hash; cannot check %s", base_checkpoint)
        else:
            got = sha256_file(base_checkpoint)
            if got != state["base_sha256"]:
                problems.append(f"base file {base_checkpoint} has SHA-256 {got[:16]}..., the adapters were trained on {state['base_sha256'][:16]}...")
    got_fp = base_fingerprint(model)
    if got_fp != state.get("base_fingerprint"):
        problems.append(f"the model's base weights have fingerprint {got_fp[:16]}..., the adapters were trained on {str(state.get('base_fingerprint'))[:16]}...")
    if not problems:
        return
    message = "adapter checkpoint was trained on a different base model: " + "; ".join(problems)
    if not ignore:
        raise BaseMismatchError(message + " (pass ignore_base_mismatch=True / --ignore-base-mismatch to load anyway)")
    log.warning("%s; loading anyway (ignore_base_mismatch)", message)


def load_adapter_state_dict(
    model: nn.Module,
    state: dict[str, Any],
    base_checkpoint: str | os.PathLike | None = None,
    ignore_base_mismatch: bool = False,
) -> list[str]:
    """Load an adapter checkpoint into ``model``; returns the wrapped module names.

    A plain model is injected first with the stored config; an injected model must have
    been injected with the same config. The base is checked before anything changes.
    """
    if state.get("format") != FORMAT:
        raise ValueError(f"not an adapter checkpoint (format {state.get('format')!r}, expected {FORMAT!r})")
    stored = config_from_dict(state["config"])
    current = adapter_config_of(model)
    if current is not None and config_to_dict(current) != config_to_dict(stored):
        diff = sorted(k for k, v in config_to_dict(stored).items() if config_to_dict(current).get(k) != v)
        raise ValueError(f"adapter checkpoint config differs from the model's injected adapters in {diff}")
    check_base(state, model, base_checkpoint, ignore_base_mismatch)
    if current is None:
        inject_adapters(model, stored)
    own = _adapter_tensor_names(model)
    missing, unexpected = sorted(set(own) - set(state["tensors"])), sorted(set(state["tensors"]) - set(own))
    if missing or unexpected:
        raise ValueError(f"adapter checkpoint does not fit the model: missing {missing[:5]}, unexpected {unexpected[:5]}")
    for key, dst in own.items():
        src = state["tensors"][key]
        if src.shape != dst.shape:
            raise ValueError(f"adapter tensor {key!r}: checkpoint shape {tuple(src.shape)} != model {tuple(dst.shape)}")
        with torch.no_grad():
            dst.copy_(src.to(device=dst.device, dtype=dst.dtype))
    if "bn_statistics" in state:
        install_statistics(model, state["bn_statistics"])
    return [n for n, _ in wrapper_modules(model)]


def _atomic_save(obj: Any, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)
    return path


def save_adapter_checkpoint(model: nn.Module, path: str | os.PathLike, base_checkpoint: str | os.PathLike | None = None,
                            rig_fingerprint: Optional[Mapping[str, Any]] = None) -> Path:
    """Write :func:`adapter_state_dict` to ``path`` atomically (tmp file + rename)."""
    out = _atomic_save(adapter_state_dict(model, base_checkpoint, rig_fingerprint), path)
    log.info("adapters: saved adapter checkpoint %s (%.2f MB)", out, out.stat().st_size / 1e6)
    return out


def load_adapter_checkpoint(
    model: nn.Module,
    path: str | os.PathLike,
    base_checkpoint: str | os.PathLike | None = None,
    ignore_base_mismatch: bool = False,
) -> list[str]:
    """Read an adapter checkpoint file and :func:`load_adapter_state_dict` it."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"adapter checkpoint not found: {path}")
    state = torch.load(path, map_location="cpu", weights_only=True)
    return load_adapter_state_dict(model, state, base_checkpoint, ignore_base_mismatch)


def merge_and_unload(model: nn.Module) -> list[str]:
    """Fold every SSF wrapper into its op in place (exact) and remove it; returns the names.

    Raises ValueError when the model holds bottleneck adapters (not foldable; use
    :func:`merged_checkpoint`).
    """
    wrappers = list(wrapper_modules(model))
    blocked = [n for n, w in wrappers if isinstance(w, AdapterLayer)]
    if blocked:
        raise ValueError(
            f"cannot fold bottleneck adapters into their blocks (BN + non-linearity in a parallel branch), e.g. "
            f"{blocked[0]!r}; use merged_checkpoint(model) for one plain checkpoint of the injected model"
        )
    for name, wrapper in wrappers:
        if not isinstance(wrapper, SSFLayer):
            raise TypeError(f"unexpected wrapper type {type(wrapper).__name__} at {name!r}")
        parent_name, _, child = name.rpartition(".")
        parent = model.get_submodule(parent_name) if parent_name else model
        setattr(parent, child, fold_ssf(wrapper))
    if hasattr(model, CONFIG_ATTR):
        delattr(model, CONFIG_ATTR)
    return [n for n, _ in wrappers]


def merged_checkpoint(model: nn.Module) -> dict[str, Any]:
    """One plain checkpoint of the injected model: its full state dict plus the adapter config."""
    cfg = adapter_config_of(model)
    if cfg is None:
        raise ValueError("merged_checkpoint: the model holds no adapters")
    state = {k: v.detach().to("cpu").clone() for k, v in model.state_dict().items()}
    return {"format": MERGED_FORMAT, "config": config_to_dict(cfg), "state_dict": state}


def load_merged_checkpoint(model: nn.Module, ckpt: dict[str, Any]) -> list[str]:
    """Inject ``ckpt``'s config into the plain ``model`` and load its full state (strict)."""
    if ckpt.get("format") != MERGED_FORMAT:
        raise ValueError(f"not a merged adapter checkpoint (format {ckpt.get('format')!r}, expected {MERGED_FORMAT!r})")
    cfg: AdapterConfig = config_from_dict(ckpt["config"])
    names = inject_adapters(model, cfg)
    model.load_state_dict(ckpt["state_dict"], strict=True)
    return names


def bnstats_state_dict(model: nn.Module, base_checkpoint: str | os.PathLike | None = None, frames: int = 0) -> dict[str, Any]:
    """A statistics-only checkpoint of a recalibrated model (no adapters): the statistics, the base's
    file hash and fingerprint (of its source statistics) and the number of frames used."""
    if source_statistics(model) is None:
        raise ValueError("bnstats_state_dict: the model was not recalibrated (call recalibrate_batchnorm first)")
    return {"format": BNSTATS_FORMAT, "statistics": bn_statistics(model), "frames": int(frames),
            "base_sha256": sha256_file(base_checkpoint) if base_checkpoint is not None else None,
            "base_fingerprint": base_fingerprint(model)}


def load_bnstats_state_dict(model: nn.Module, state: dict[str, Any], base_checkpoint: str | os.PathLike | None = None,
                            ignore_base_mismatch: bool = False) -> None:
    """Check the base (as adapter checkpoints do) and load recalibrated statistics into ``model``."""
    if state.get("format") != BNSTATS_FORMAT:
        raise ValueError(f"not a BatchNorm statistics file (format {state.get('format')!r}, expected {BNSTATS_FORMAT!r})")
    check_base(state, model, base_checkpoint, ignore_base_mismatch)
    install_statistics(model, state["statistics"])
