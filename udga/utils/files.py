"""Files every layer writes or checks: strict JSON written atomically, a file's SHA-256, a lock for a file that
several processes update."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Iterator

__all__ = ["write_json", "write_text_atomic", "sha256_file", "locked"]


def _plain(obj: Any) -> Any:
    """``obj`` as strict-JSON data: NumPy scalars and arrays become Python numbers and lists, paths
    strings, tuples lists, and non-finite floats (NaN, inf) ``None`` (JSON has no NaN)."""
    if hasattr(obj, "tolist") and type(obj).__module__ == "numpy":  # np.float32(1.0), np.int64(3), arrays
        obj = obj.tolist()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(obj: Any, path: str | os.PathLike) -> Path:
    """Write ``obj`` as indented strict JSON (NaN and inf become null), atomically (a reader never sees
    half a file), creating the folder; returns the path. Raises TypeError naming what is not JSON data."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        text = json.dumps(_plain(obj), indent=2, allow_nan=False)
    except TypeError as err:
        raise TypeError(f"write_json({path}): {err}") from None
    return write_text_atomic(path, text + "\n")


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file beside it and a rename, so that a reader never
    sees half a file; creates the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes (read ``chunk`` bytes at a time)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


@contextlib.contextmanager
def locked(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on ``.<name>.lock`` (created beside ``path``) for the ``with`` block, waiting for any
    other holder: two processes that read, change and write the same file (two stages adding records to one results
    file) then take turns instead of losing each other's change. The operating system drops the lock when its
    process ends, so a crash leaves no stale lock."""
    lock = Path(path).with_name(f".{Path(path).name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+b") as handle:
        if os.name == "nt":
            import msvcrt

            handle.seek(0)
            # LK_LOCK retries for 10 s, then raises OSError naming nothing: say which file
            try:
                msvcrt.locking(handle.fileno(), msvcrt.LK_LOCK, 1)
            except OSError as err:
                raise OSError(f"could not lock {lock}: another process holds it ({err})") from None
        else:
            import fcntl

            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            if os.name == "nt":
                handle.seek(0)
                msvcrt.locking(handle.fileno(), msvcrt.LK_UNLCK, 1)
            else:
                fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
