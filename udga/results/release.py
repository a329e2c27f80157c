"""Released (shipped) checkpoints: a finished run's weights, small enough to commit, with the
provenance needed to trust them.

A release file ``<name>.pt`` is a checkpoint dict (``torch.load(weights_only=True)``) with
``model`` (the weights the run evaluated: its EMA when it kept one), ``config`` (the resolved
config tree), ``env`` (the run's ``env.json``: commit, command line, parameter counts) and
``release`` (name, source run, step, command). No optimizer, scheduler or RNG state: a release
is for evaluation and as an adaptation base, not for resuming.

``manifest.json`` beside the files lists each one with its SHA-256, size, command and commit;
:func:`verify_release` checks a file against it (a Git LFS pointer, a truncated download or a
hand-edited file is refused with the name of the file), and :func:`unpack_release` turns a release
into a run directory (``env.json``, ``config.yaml``) that ``tools/make_results.py add`` reads like
the run that made it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping, Optional

from udga.engine.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from udga.engine.schema import config_from_dict
from udga.engine.workdir import read_status, write_resolved_config
from udga.utils import get_logger
from udga.utils.files import sha256_file, write_json

logger = get_logger(__name__)

__all__ = ["MANIFEST", "export_release", "verify_release", "unpack_release", "read_manifest"]

MANIFEST = "manifest.json"


def read_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    """``<folder>/manifest.json`` (``{"files": {name: entry}}``); an empty manifest when absent."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return {"files": {}}
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("files"), dict):
        raise ValueError(f"{path} is not a release manifest (expected {{'files': {{...}}}})")
    return data


def export_release(run_dir: str | os.PathLike, out_dir: str | os.PathLike, name: str, command: str) -> dict[str, Any]:
    """Write ``<out_dir>/<name>.pt`` from the finished run in ``run_dir`` and list it in the manifest.

    Args:
        run_dir: a training run's work dir (``latest.pt`` of a finished run, ``env.json``).
        out_dir: the release folder (made when missing).
        name: the release name, e.g. ``lyft2nusc_dg``.
        command: the command that made the run (recorded, shown in docs/results.md).
    Returns:
        The manifest entry: ``file``, ``sha256``, ``bytes``, ``step``, ``commit``, ``command``, ``run``.
    Raises:
        CheckpointError: the run is not finished or holds adapters only.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    status = read_status(run_dir) or {}
    if not status.get("finished"):
        raise CheckpointError(f"{run_dir} holds no finished run (status.json); only finished runs are released")
    ckpt = load_checkpoint(run_dir / "latest.pt")
    ema = ckpt.get("ema")
    model = ema["module"] if isinstance(ema, Mapping) and "module" in ema else ckpt.get("model")
    if not isinstance(model, Mapping) or "base_sha256" in model:
        raise CheckpointError(f"{run_dir / 'latest.pt'} holds no whole-model state dict (an adapter run?)")
    env = json.loads((run_dir / "env.json").read_text(encoding="utf-8"))
    release = {"name": name, "run": str(run_dir), "step": ckpt.get("step"), "command": command}
    out_dir.mkdir(parents=True, exist_ok=True)
    path = save_checkpoint({"model": dict(model), "config": ckpt.get("config"), "env": env, "release": release},
                           out_dir / f"{name}.pt")
    entry = {"file": path.name, "sha256": sha256_file(path), "bytes": path.stat().st_size, "step": ckpt.get("step"),
             "commit": env.get("git_commit"), "git_dirty": env.get("git_dirty"), "command": command, "run": str(run_dir),
             "seed": ((ckpt.get("config") or {}).get("train") or {}).get("seed")}
    manifest = read_manifest(out_dir)
    manifest["files"][name] = entry
    write_json(manifest, out_dir / MANIFEST)
    logger.info("released %s (%.1f MB, sha256 %s) from %s", path, entry["bytes"] / 1e6, entry["sha256"][:12], run_dir)
    return entry


def verify_release(path: str | os.PathLike, manifest_dir: Optional[str | os.PathLike] = None) -> dict[str, Any]:
    """Check ``path`` against the manifest of its folder (or ``manifest_dir``); returns its entry.

    Raises:
        FileNotFoundError: the file or its manifest entry is missing.
        CheckpointError: the SHA-256 differs (corrupt file, Git LFS pointer, another run's file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"released checkpoint not found: {path}")
    folder = Path(manifest_dir) if manifest_dir is not None else path.parent
    entries = {e["file"]: e for e in read_manifest(folder)["files"].values()}
    if path.name not in entries:
        raise FileNotFoundError(f"{path.name} is not listed in {folder / MANIFEST}")
    entry = entries[path.name]
    digest = sha256_file(path)
    if digest != entry["sha256"]:
        raise CheckpointError(f"{path}: SHA-256 {digest[:16]}... differs from {folder / MANIFEST} "
                              f"({entry['sha256'][:16]}...): the file is corrupt, a Git LFS pointer or another run's")
    return entry


def unpack_release(path: str | os.PathLike, run_dir: str | os.PathLike) -> Path:
    """Verify ``path`` and write ``<run_dir>/env.json`` and ``config.yaml`` from it (plus
    ``released_from``: the file and its SHA-256), so that the run directory describes the model."""
    entry = verify_release(path)
    ckpt = load_checkpoint(path)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    env = dict(ckpt.get("env") or {})
    env["released_from"] = {"file": str(path), "sha256": entry["sha256"], "run": entry.get("run")}
    write_json(env, run_dir / "env.json")
    if ckpt.get("config"):
        write_resolved_config(config_from_dict(ckpt["config"], origin=str(path)), run_dir)
    return run_dir
