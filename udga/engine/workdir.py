"""Work directories: where a run writes its resolved config, logs and checkpoints."""

from __future__ import annotations

import errno
import importlib.metadata
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from udga.config import dump_yaml
from udga.utils import get_logger
from udga.utils.files import sha256_file, write_json

logger = get_logger(__name__)


def default_work_dir(config_path: str | os.PathLike) -> Path:
    """``work_dirs/<config stem>`` relative to the current directory.

    A config in a sub-folder of ``configs/`` keeps that folder, so that
    ``configs/synthetic/lyft2nusc_dg.yaml`` (-> ``work_dirs/synthetic/lyft2nusc_dg``) and
    ``configs/lyft2nusc_dg.yaml`` (-> ``work_dirs/lyft2nusc_dg``) never share a work dir.
    """
    path = Path(config_path)
    parts = path.resolve().parent.parts
    if "configs" in parts:
        sub = parts[len(parts) - 1 - parts[::-1].index("configs") + 1:]
        return Path("work_dirs").joinpath(*sub, path.stem)
    return Path("work_dirs") / path.stem


def resolve_work_dir(cfg: Any, config_path: str | os.PathLike) -> Path:
    """``cfg.train.work_dir`` when set, else :func:`default_work_dir`."""
    return Path(cfg.train.work_dir) if cfg.train.work_dir else default_work_dir(config_path)


def write_resolved_config(cfg: Any, work_dir: str | os.PathLike) -> Path:
    """Write the resolved config to ``<work_dir>/config.yaml`` (atomically) and return its path."""
    path = Path(work_dir) / "config.yaml"
    dump_yaml(cfg, path)
    logger.info("resolved config written to %s", path)
    return path


RUN_ARTEFACTS = ("latest.pt", "status.json", "log.jsonl", "metrics.json", "env.json", "config.yaml")
RUN_FOLDERS = ("tb", "eval")


def read_status(work_dir: str | os.PathLike) -> dict[str, Any] | None:
    """``status.json`` of a run (``{"step", "total_iters", "finished", "epoch"}``) or None."""
    path = Path(work_dir) / "status.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def prepare_work_dir(work_dir: str | os.PathLike, resume: bool, overwrite: bool) -> Path:
    """Check that a run may use ``work_dir`` and make it.

    - ``resume``: ``latest.pt`` must exist.
    - otherwise a folder that holds a run (finished or not) is refused unless ``overwrite``,
      which deletes the old run's artefacts first.

    Raises:
        FileExistsError / FileNotFoundError: naming the folder and what to pass.
    """
    work_dir = Path(work_dir)
    latest = work_dir / "latest.pt"
    status = read_status(work_dir)
    if resume:
        if not latest.is_file():
            raise FileNotFoundError(f"nothing to resume: {latest} not found (run without --resume to start)")
        return work_dir
    if (latest.is_file() or status is not None) and not overwrite:
        what = "a finished run" if status and status.get("finished") else "an unfinished run"
        step = f" (step {status['step']})" if status else ""
        raise FileExistsError(f"work dir {work_dir} already holds {what}{step}; pass --resume to continue it "
                              "or train.overwrite=true to start over (or set train.work_dir)")
    if overwrite:
        for name in RUN_ARTEFACTS:
            (work_dir / name).unlink(missing_ok=True)
        for old in work_dir.glob("iter_*.pt"):
            old.unlink()
        for folder in RUN_FOLDERS:
            shutil.rmtree(work_dir / folder, ignore_errors=True)
    work_dir.mkdir(parents=True, exist_ok=True)
    return work_dir


LOCK_FILE = ".lock"
_HELD: dict[Path, Any] = {}  # work dir -> the open lock file this process holds (released when it exits or dies)
# flock's errnos that mean "another process holds the lock"; any other errno means this filesystem cannot lock
# (Lustre without -o flock, NFS with nolock: ENOLCK, ENOSYS, EOPNOTSUPP, ...).
HELD_ERRNOS = frozenset({errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES})
_NO_LOCK_WARNED: set[str] = set()  # filesystems (by device id) already warned about, once per process


def pid_alive(pid: int) -> bool:
    """Whether a process with this PID exists (``kill(pid, 0)``; EPERM: it exists under another user)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _holder(handle: Any) -> str:
    """``" (PID n)"`` when the lock file names a live process, else ``""`` (a stale or empty file names no one)."""
    handle.seek(0)
    text = handle.read().strip()
    return f" (PID {text})" if text.isdigit() and pid_alive(int(text)) else ""


def _warn_cannot_lock(work_dir: Path, err: OSError) -> None:
    key = str(work_dir.stat().st_dev)
    if key not in _NO_LOCK_WARNED:
        _NO_LOCK_WARNED.add(key)
        logger.warning("the filesystem of %s cannot lock (flock: %s): a second run on this work dir is not refused",
                       work_dir, os.strerror(err.errno) if err.errno else err)


def lock_work_dir(work_dir: str | os.PathLike) -> Path:
    """Hold an OS lock on ``<work_dir>/.lock`` for the rest of this process: one run per work dir.

    ``fcntl.flock`` locks are released by the kernel when their holder exits, also on kill -9, so no stale lock
    outlives a run. The file holds the holder's PID. Taking the lock again in the same process is a no-op.
    Only EAGAIN / EWOULDBLOCK / EACCES mean "held"; a filesystem that cannot lock (another errno) is warned about
    once and the run goes on unlocked.

    Raises:
        FileExistsError: another process holds it (the message names its PID when that process is alive).
    """
    work_dir = Path(work_dir).resolve()
    if work_dir in _HELD:
        return work_dir / LOCK_FILE
    try:
        import fcntl
    except ImportError:  # not a POSIX system: no lock (logged once per run)
        logger.warning("no fcntl on this platform: %s is not locked against a second run", work_dir)
        return work_dir / LOCK_FILE
    work_dir.mkdir(parents=True, exist_ok=True)
    path = work_dir / LOCK_FILE
    handle = open(path, "a+", encoding="utf-8")  # noqa: SIM115 - kept open for the process's lifetime
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        if err.errno not in HELD_ERRNOS:
            handle.close()
            _warn_cannot_lock(work_dir, err)
            return path
        holder = _holder(handle)
        handle.close()
        raise FileExistsError(f"work dir {work_dir} is in use by another run{holder}; wait for it, or set train.work_dir") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    _HELD[work_dir] = handle
    return path


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parents[2], capture_output=True,
                             text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def _versions() -> dict[str, str]:
    versions = {"python": sys.version.split()[0]}
    for name in ("torch", "torchvision", "numpy", "scipy", "opencv-python-headless", "pyquaternion", "trimesh",
                 "tensorboard", "pyyaml", "udga"):
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return versions


def record_environment(work_dir: str | os.PathLike, argv: list[str], world_size: int = 1,
                       split_files: dict[str, str] | None = None, extra: dict[str, Any] | None = None) -> Path:
    """Write ``env.json``: git commit (and whether the tree was dirty), package versions, platform,
    command line, world size and the split files used (each copied to ``splits/`` with its SHA-256)."""
    import torch

    work_dir = Path(work_dir)
    splits = {}
    for name, src in (split_files or {}).items():
        dst = work_dir / "splits" / Path(src).name
        dst.parent.mkdir(parents=True, exist_ok=True)
        if Path(src).resolve() != dst.resolve():
            shutil.copyfile(src, dst)
        splits[name] = {"source": str(src), "copy": str(dst.relative_to(work_dir)), "sha256": sha256_file(dst)}
    status = _git("status", "--porcelain", "--untracked-files=no")
    env = {
        "git_commit": _git("rev-parse", "HEAD"), "git_dirty": bool(status) if status is not None else None,
        "packages": _versions(), "platform": platform.platform(), "hostname": socket.gethostname(),
        "cuda": torch.version.cuda if torch.cuda.is_available() else None,
        "devices": [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())],
        "argv": list(argv), "world_size": world_size, "splits": splits, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **(extra or {}),
    }
    return write_json(env, work_dir / "env.json")
