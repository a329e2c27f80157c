"""The results files on disk: ``results/synthetic/<table>.json`` read and written in one place.

A record's scene-bootstrap draws (1,000 per metric and domain, 4 decimals: ``udga.results.report.read_metrics``)
are most of a results file. As JSON numbers, one per line, they made each main table about 4 MB; here each list is
stored as one string, ``"i4z:" + base64(zlib(int32 little-endian))`` of the draws times 10^4 (a missing draw:
-2^31). Reading gives the same floats back exactly: a stored draw is ``round(v, 4)``, the double nearest a
4-decimal number, and ``k / 10^4`` of its integer ``k`` is that same double. Files with plain lists (older ones,
or written by an older process) read as they are; the next write packs them.
"""

from __future__ import annotations

import base64
import json
import os
import zlib
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from udga.utils.files import locked, write_text_atomic

__all__ = ["pack_draws", "unpack_draws", "read_results_file", "write_results_file", "add_record"]

PREFIX = "i4z:"
_MISSING = np.iinfo(np.int32).min
_SCALE = 10_000


def pack_draws(values: Sequence[Optional[float]]) -> str:
    """Draws with 4 decimals (None: a draw without a value) -> one string."""
    k = np.array([_MISSING if v is None else round(float(v) * _SCALE) for v in values], dtype=np.int64)
    if np.any((k != _MISSING) & (np.abs(k) >= 2 ** 31 - 1)):
        raise ValueError(f"pack_draws: a draw beyond +-{(2 ** 31 - 1) / _SCALE:g} does not fit the int32 code")
    return PREFIX + base64.b64encode(zlib.compress(k.astype("<i4").tobytes(), 9)).decode("ascii")


def unpack_draws(packed: str | Sequence[Optional[float]]) -> list[Optional[float]]:
    """:func:`pack_draws`'s string (or a plain list, returned as a list) -> the draws."""
    if not isinstance(packed, str):
        return list(packed)
    if not packed.startswith(PREFIX):
        raise ValueError(f"bootstrap draws stored as an unknown string (expected the prefix {PREFIX!r}): {packed[:20]!r}")
    k = np.frombuffer(zlib.decompress(base64.b64decode(packed[len(PREFIX):])), dtype="<i4")
    return [None if int(x) == _MISSING else int(x) / _SCALE for x in k]


def _map_draws(data: dict[str, Any], fn) -> dict[str, Any]:
    """``data`` with every record's ``<domain>["draws"][metric]`` replaced by ``fn`` of it (a new dict)."""
    rows = []
    for rec in data.get("rows", []):
        rec = dict(rec)
        for key, value in rec.items():
            if isinstance(value, dict) and isinstance(value.get("draws"), dict):
                rec[key] = {**value, "draws": {m: fn(d) for m, d in value["draws"].items()}}
        rows.append(rec)
    return {**data, "rows": rows}


def read_results_file(path: str | os.PathLike) -> dict[str, Any]:
    """A results file with its draws as lists of floats."""
    return _map_draws(json.loads(Path(path).read_text(encoding="utf-8")), unpack_draws)


def write_results_file(path: str | os.PathLike, data: dict[str, Any]) -> None:
    """Write ``data`` (draws as lists or packed) with its draws packed, sorted keys, one space of indent, atomically."""
    packed = _map_draws(data, lambda d: pack_draws(unpack_draws(d)))
    write_text_atomic(path, json.dumps(packed, indent=1, sort_keys=True) + "\n")


def add_record(path: str | os.PathLike, record: Mapping[str, Any], table: Optional[Mapping[str, Any]] = None) -> dict:
    """Insert ``record`` into the results file ``path`` (replacing the same row and seed);
    ``table`` gives ``kind``, ``task``, ``title`` when the file is new."""
    path = Path(path)
    # two stages may add to one file at once (the rig matrix of two tasks): the read and the write take turns
    with locked(path):
        data = read_results_file(path) if path.is_file() else {"table": path.stem, "rows": [], "pending": []}
        for key, value in (table or {}).items():
            data[key] = value
        data["rows"] = [r for r in data["rows"] if (r["row"], r.get("seed")) != (record["row"], record.get("seed"))]
        data["rows"].append(dict(record))
        data["pending"] = [p for p in data.get("pending", []) if p["row"] not in {r["row"] for r in data["rows"]}]
        write_results_file(path, data)
    return data
