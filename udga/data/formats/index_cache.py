"""The on-disk cache of a reader's frame index: one ``.npz`` file per table folder, in a cache folder.

Dataset folders are often read-only, so the cache lives in its own folder (``data.index_cache``; by
default ``$UDGA_INDEX_CACHE``, else ``$XDG_CACHE_HOME/udga/index``, else ``~/.cache/udga/index``). An
entry is named after the table folder's absolute path and holds its *key*: that path, the index format
and the size and modification time (ns) of every table file. An entry is used only when its key equals
the tables' key now; a stale one (a table changed, added or removed, or an older index format: what a regenerated or
updated dataset gives, so it is said at info level) or a corrupt one (truncated, a bad zip CRC, a missing field: a
warning) is rebuilt, never trusted.
Entries are written to a temporary file beside them and renamed, so no reader ever sees half a file, and
two processes writing the same entry at once leave one whole file. A cache folder that cannot be written
logs a warning and the index is still built.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from udga.data.formats.json_tables import orjson_module
from udga.utils import get_logger

__all__ = ["CACHE_ENV", "OFF", "cache_folder", "table_key", "entry_path", "load_entry", "store_entry"]

_LOG = get_logger(__name__)
CACHE_ENV = "UDGA_INDEX_CACHE"  # the default cache folder when data.index_cache is empty (tests set it)
OFF = "off"  # data.index_cache value that turns the cache off
_KEY = "__key__"
_CORRUPT = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile)  # what a damaged file raises on reading


def cache_folder(setting: str = "") -> Optional[Path]:
    """The cache folder of a ``data.index_cache`` value: ``off`` -> None (no cache); empty -> ``$UDGA_INDEX_CACHE``,
    else ``$XDG_CACHE_HOME/udga/index``, else ``~/.cache/udga/index``; anything else is the folder itself."""
    if setting == OFF:
        return None
    if setting:
        return Path(setting).expanduser()
    env = os.environ.get(CACHE_ENV, "")
    if env == OFF:
        return None
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "udga" / "index"


def table_key(table_dir: Path, tables: Sequence[str], fmt: int) -> dict[str, Any]:
    """The key of ``table_dir``'s index: its absolute path, the index format ``fmt`` and, per table name,
    ``[size, mtime_ns]`` of ``<name>.json`` (None where the file does not exist)."""
    stats: dict[str, Optional[list[int]]] = {}
    for name in tables:
        try:
            st = os.stat(table_dir / f"{name}.json")
            stats[name] = [st.st_size, st.st_mtime_ns]
        except FileNotFoundError:
            stats[name] = None
    return {"table_dir": str(Path(table_dir).resolve()), "format": fmt, "tables": stats}


def entry_path(folder: Path, table_dir: Path) -> Path:
    """The cache file of ``table_dir`` in ``folder``: a hash of its absolute path, and its version folder's name."""
    resolved = str(Path(table_dir).resolve())
    return folder / f"{Path(resolved).name}-{hashlib.sha256(resolved.encode()).hexdigest()[:20]}.npz"


def _changed(old: Any, new: Mapping[str, Any]) -> str:
    if not isinstance(old, dict) or old.get("format") != new["format"]:
        return f"index format {old.get('format') if isinstance(old, dict) else '?'} -> {new['format']}"
    tables = old.get("tables") if isinstance(old.get("tables"), dict) else {}
    names = sorted(n for n in set(tables) | set(new["tables"]) if tables.get(n) != new["tables"].get(n))
    return f"changed: {', '.join(f'{n}.json' for n in names) or old.get('table_dir')}"


def load_entry(folder: Optional[Path], table_dir: Path, key: Mapping[str, Any]) -> Optional[dict[str, np.ndarray]]:
    """The arrays of ``table_dir``'s cache entry when its key equals ``key``; None when there is none (or no
    cache), and None with an info line when it is stale or a warning when it is corrupt (the caller rebuilds it)."""
    if folder is None:
        return None
    path = entry_path(folder, table_dir)
    if not path.is_file():
        _LOG.info("frame index of %s: no cache entry in %s, building it", table_dir, folder)
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            stored = orjson_module().loads(z[_KEY].tobytes())
            if stored != dict(key):
                _LOG.info("frame index cache %s is stale (%s): rebuilding it", path, _changed(stored, key))
                return None
            return {name: z[name] for name in z.files if name != _KEY}
    except _CORRUPT as err:
        _LOG.warning("frame index cache %s is corrupt (%s: %s): rebuilding it", path, type(err).__name__, err)
        return None


def store_entry(folder: Optional[Path], table_dir: Path, key: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Optional[Path]:
    """Write ``arrays`` with ``key`` as ``table_dir``'s cache entry, atomically; returns its path (None without a
    cache, or with a warning when the folder cannot be written)."""
    if folder is None:
        return None
    path = entry_path(folder, table_dir)
    tmp: Optional[str] = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **{_KEY: np.frombuffer(orjson_module().dumps(dict(key)), dtype=np.uint8)}, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as err:
        _LOG.warning("frame index cache: cannot write %s (%s); going on without the cache", path, err)
        return None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    _LOG.info("frame index of %s cached in %s", table_dir, path)
    return path
