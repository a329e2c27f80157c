"""Atomic checkpoints that hold only tensors and plain data (``torch.load(weights_only=True)``).

A checkpoint is one ``dict``: ``model`` (state dict), ``optimizer``, ``scheduler``,
``scaler``, ``ema`` (each a state dict or None), ``step`` (optimizer steps done), ``epoch``,
``batches_in_epoch`` (micro-batches of ``epoch`` already consumed), ``rng`` (Python, NumPy,
torch CPU and CUDA generator states), ``config`` (the resolved config tree), ``finished``
and ``meta``. It is written to a temporary file in the same folder and renamed over the
target with :func:`os.replace`, so a kill at any moment leaves either the old or the new
file, never a torn one; the folder is then fsynced (:func:`fsync_folder`), so that the rename itself survives a
power loss.
"""

from __future__ import annotations

import errno
import os
import random
import shutil
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from torch import nn

from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = [
    "CheckpointError",
    "save_checkpoint",
    "load_checkpoint",
    "load_model_state",
    "keep_copy",
    "capture_rng_state",
    "restore_rng_state",
    "unwrap_model",
    "fsync_folder",
]

# A folder that cannot be fsynced here: the platform or filesystem does not support it (skipped quietly).
_NO_FOLDER_FSYNC = frozenset({errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBADF})


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or does not fit the model."""


def unwrap_model(model: nn.Module) -> nn.Module:
    """The module inside a DistributedDataParallel wrapper (or the module itself)."""
    return model.module if hasattr(model, "module") and isinstance(model.module, nn.Module) else model


def capture_rng_state() -> dict[str, Any]:
    """Every random generator's state as tensors and plain data."""
    np_state = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": {"key": torch.from_numpy(np_state[1].astype(np.int64)), "pos": int(np_state[2]),
                  "has_gauss": int(np_state[3]), "cached": float(np_state[4])},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }
    return state


def restore_rng_state(state: Mapping[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    npd = state["numpy"]
    np.random.set_state(("MT19937", npd["key"].numpy().astype(np.uint32), npd["pos"], npd["has_gauss"], npd["cached"]))
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        cuda = list(state["cuda"])[: torch.cuda.device_count()]
        torch.cuda.set_rng_state_all(cuda)


def fsync_folder(folder: str | os.PathLike) -> bool:
    """fsync the directory ``folder`` (POSIX: open it ``O_RDONLY``, fsync the descriptor) so that a rename into it
    is on disk. Returns False, doing nothing, on Windows (directories cannot be opened there) and where the open or
    the fsync fails with EINVAL / ENOTSUP / EOPNOTSUPP / EBADF (a filesystem that does not sync directories);
    any other error is raised."""
    if os.name == "nt":
        return False
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as err:
        if err.errno in _NO_FOLDER_FSYNC:
            return False
        raise
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno in _NO_FOLDER_FSYNC:
            return False
        raise
    finally:
        os.close(fd)
    return True


def save_checkpoint(state: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Write ``state`` to ``path`` atomically (temporary file in the same folder, fsynced, ``os.replace``, the
    folder fsynced)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.{os.getpid()}")
    for stale in path.parent.glob(f".{path.name}.tmp.*"):  # left by a process killed while writing
        if stale != tmp:
            stale.unlink(missing_ok=True)
    try:
        with open(tmp, "wb") as handle:
            torch.save(dict(state), handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        fsync_folder(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def keep_copy(latest: str | os.PathLike, step: int, keep: int) -> Path | None:
    """Keep ``iter_<step>.pt`` beside ``latest`` (a hard link where possible) and prune to ``keep`` copies."""
    latest = Path(latest)
    if keep <= 0:
        return None
    copy = latest.with_name(f"iter_{step:07d}.pt")
    tmp = copy.with_name(f".{copy.name}.tmp")
    if tmp.exists():
        tmp.unlink()
    try:
        os.link(latest, tmp)
    except OSError:
        shutil.copyfile(latest, tmp)
    os.replace(tmp, copy)
    kept = sorted(latest.parent.glob("iter_*.pt"))
    for old in kept[:-keep]:
        old.unlink()
    fsync_folder(latest.parent)
    return copy


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True``; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many types for a bad file; re-raised with the path
        raise CheckpointError(f"cannot read checkpoint {path}: {type(err).__name__}: {err}") from err
    if not isinstance(obj, dict):
        raise CheckpointError(f"checkpoint {path} holds a {type(obj).__name__}, expected a dict")
    return obj


def _model_state_of(ckpt: Mapping[str, Any], path: str) -> Mapping[str, torch.Tensor]:
    if "model" in ckpt and isinstance(ckpt["model"], Mapping):
        return ckpt["model"]
    if ckpt and all(isinstance(v, torch.Tensor) for v in ckpt.values()):
        return ckpt  # a bare state dict
    raise CheckpointError(f"checkpoint {path} has no 'model' state dict (keys: {sorted(ckpt)[:10]})")


def load_model_state(model: nn.Module, ckpt: Mapping[str, Any], path: str = "<checkpoint>", strict: bool = True,
                     ignore_missing: tuple[str, ...] = ()) -> None:
    """Load ``ckpt['model']`` into ``model``; a mismatch lists every bad key and shape.

    Args:
        model: the module (a DDP wrapper is unwrapped).
        ckpt: a checkpoint dict (or a bare state dict).
        path: the file, for messages.
        strict: fail on missing/unexpected keys as well as on shape mismatches.
        ignore_missing: substrings of parameter names allowed to be missing (e.g. adapters).
    Raises:
        CheckpointError: naming the missing, unexpected and shape-mismatched keys.
    """
    target = unwrap_model(model)
    state = _model_state_of(ckpt, path)
    own = target.state_dict()
    shape_bad = [f"{k}: checkpoint {tuple(v.shape)} vs model {tuple(own[k].shape)}"
                 for k, v in state.items() if k in own and tuple(v.shape) != tuple(own[k].shape)]
    missing = [k for k in own if k not in state and not any(s in k for s in ignore_missing)]
    unexpected = [k for k in state if k not in own]
    problems = shape_bad + ([f"missing in checkpoint: {k}" for k in missing] if strict else []) \
        + ([f"not in model: {k}" for k in unexpected] if strict else [])
    if problems:
        shown = "\n  ".join(problems[:40]) + (f"\n  ... and {len(problems) - 40} more" if len(problems) > 40 else "")
        raise CheckpointError(f"checkpoint {path} does not fit the model (incompatible config?):\n  {shown}")
    target.load_state_dict(state, strict=False)
