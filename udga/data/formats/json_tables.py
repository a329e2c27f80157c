"""JSON tables (a list of flat records, as nuScenes ships them) read block by block with orjson.

A nuScenes v1.0-trainval table is up to about 1.3 GB of JSON (sample_data: 2.6 M rows) of which a reader
keeps a small part. :func:`read_table` never holds all rows as Python objects at once: it reads
``block_bytes`` at a time, cuts the text at the last record boundary (``}`` ``,`` ``{`` between two
records), parses that piece as a list and hands it to ``convert``, which keeps what it needs. A cut that
falls inside a string or a nested value leaves a piece that is not valid JSON (an unterminated string,
an unclosed bracket), so a wrong cut can never pass silently: the table is then parsed whole instead,
with the same result.

A :data:`Selector` skips records before they are parsed (the sweeps of sample_data, the ego poses no key
frame uses: most of nuScenes' bytes), from a byte scan of each piece: it may keep more than ``convert``
needs, never less. The scan finds the records exactly or not at all (:func:`_records`): in a piece without
a backslash every ``"`` opens or closes a string, so a brace after an odd number of quotes is inside a
string and is not a record's; the records found must then be flat objects with exactly one comma and
whitespace between them and nothing else around them. Any other piece (an escaped character, a nested
object, a value that is not a record) is parsed whole, every row handed to ``convert``: a string value
(``"a}, {b"``, escaped quotes, unicode) always comes back as it is in the file.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Callable, Collection, Optional, TypeVar

import numpy as np

__all__ = ["read_table", "TableError", "BLOCK_BYTES", "Selector", "unless_false", "token_in", "orjson_module"]

T = TypeVar("T")
# (piece of records as JSON text, [R] offsets of each record's "{") -> [R] bool: the records that may be needed
Selector = Callable[[bytes, np.ndarray], np.ndarray]
BLOCK_BYTES = 8 << 20  # bytes read per block (about 20,000 sample_data rows): what a block costs in memory stays small
_BOUNDARY = re.compile(rb"\}\s*,\s*\{")
_WHITESPACE = b" \t\r\n"
_LEADING = re.compile(rb"\s*")
_FIRST_TOKEN = re.compile(rb'\{\s*"token"\s*:\s*"([^"\\]*)"')


class TableError(ValueError):
    """A table file that is not a JSON list of records; the message names the file."""


class _NoCut(Exception):
    """The block-by-block parse cannot be used for this file (an odd layout); it is parsed whole."""


def _parse(text: bytes, path: Path) -> list:
    rows = orjson_module().loads(text)
    if not isinstance(rows, list):
        raise TableError(f"table {path} must hold a JSON list of records")
    return rows


def _parse_whole(path: Path, convert: Callable[[list[dict]], T]) -> list[T]:
    try:
        rows = _parse(path.read_bytes(), path)
    except orjson_module().JSONDecodeError as err:
        raise TableError(f"table {path} is not valid JSON: {err}") from None
    return [convert(rows)]


def _last_cut(buf: bytearray) -> tuple[int, int]:
    """(index just after the last complete record's ``}``, index of the next record's ``{``) in ``buf``, or (-1, -1)."""
    pos = len(buf)
    while True:
        pos = buf.rfind(b"}", 0, pos)
        if pos < 0:
            return -1, -1
        m = _BOUNDARY.match(buf, pos)
        if m:
            return pos + 1, m.end() - 1


def _loads(text: Any) -> list:
    try:
        rows = orjson_module().loads(text)
    except orjson_module().JSONDecodeError:
        raise _NoCut() from None
    if not isinstance(rows, list):
        raise _NoCut()
    return rows


def _records(piece: bytes) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """[R] offsets of each record's ``{`` and of its ``}`` in ``piece`` (records with separators, no brackets) when
    the piece is exactly R flat JSON objects separated by single commas (module docstring), else None."""
    if b"\\" in piece:  # an escaped character: quote parity no longer tells strings apart
        return None
    arr = np.frombuffer(piece, dtype=np.uint8)
    quotes = np.flatnonzero(arr == 34)
    if quotes.size % 2:
        return None
    opens, closes = np.flatnonzero(arr == 123), np.flatnonzero(arr == 125)  # "{", "}"
    opens = opens[np.searchsorted(quotes, opens) % 2 == 0]  # outside strings: an even number of quotes before
    closes = closes[np.searchsorted(quotes, closes) % 2 == 0]
    if not (opens.size and len(opens) == len(closes) and np.all(opens < closes) and np.all(closes[:-1] < opens[1:])):
        return None
    starts, ends = np.r_[0, closes + 1], np.r_[opens, len(arr)]  # the R + 1 gaps: before, between, after the records
    lens = ends - starts
    offsets = np.r_[0, np.cumsum(lens)]
    gap = arr[np.repeat(starts - offsets[:-1], lens) + np.arange(offsets[-1])]
    commas = np.r_[0, np.cumsum(gap == 44)]
    per_gap = commas[offsets[1:]] - commas[offsets[:-1]]
    if not np.isin(gap, np.frombuffer(b" \t\r\n,", dtype=np.uint8)).all() or per_gap[0] or per_gap[-1] \
            or not np.all(per_gap[1:-1] == 1):
        return None
    return opens, closes


def _selected(piece: bytes, select: Selector) -> list:
    """The rows of ``piece`` (records with separators, no brackets) that ``select`` may keep, parsed; every row
    when the records cannot be found exactly (:func:`_records`)."""
    found = _records(piece)
    if found is None:
        return _loads(b"[" + piece + b"]")
    opens, closes = found
    keep = np.flatnonzero(select(piece, opens)).tolist()
    return _loads(b"[" + b",".join([piece[opens[i]:closes[i] + 1] for i in keep]) + b"]")


def _piece(buf: bytearray, end: int, select: Optional[Selector]) -> list:
    """The rows of ``buf[1:end]`` (``buf[0]`` is ``[`` or a separator byte; ``buf[end]`` one after a ``}``)."""
    if select is not None:
        return _selected(bytes(memoryview(buf)[1:end]), select)
    buf[0], buf[end] = ord("["), ord("]")  # separator bytes become the brackets: no copy of the piece
    with memoryview(buf) as view:
        return _loads(view[:end + 1])


def _parse_blocks(path: Path, convert: Callable[[list[dict]], T], block_bytes: int, select: Optional[Selector]) -> list[T]:
    out: list[T] = []
    with open(path, "rb") as f:
        buf = bytearray(f.read(block_bytes))
        first = _LEADING.match(buf).end()
        if buf[first:first + 1] != b"[":
            raise _NoCut()
        del buf[:first]
        while True:
            block = f.read(block_bytes)
            if not block:
                break
            buf += block
            end, rest = _last_cut(buf)
            if end > 0:
                out.append(convert(_piece(buf, end, select)))
                del buf[:rest - 1]  # keeps one separator byte before the next record
    tail = buf.rstrip(_WHITESPACE)
    if not tail.endswith(b"]"):
        raise _NoCut()
    if tail[1:-1].strip(_WHITESPACE):
        out.append(convert(_piece(tail, len(tail) - 1, select)))
    return out


def unless_false(key: str) -> Selector:
    """A :data:`Selector` that keeps the records with a ``key`` whose value is not the JSON literal ``false``
    (``convert`` then decides); records without such a key (only ``false``, or the key absent) are dropped,
    so ``convert`` must treat an absent ``key`` as false."""
    pattern = re.compile(b'"' + re.escape(key.encode()) + rb'"\s*:(?!\s*false\b)')

    def select(piece: bytes, opens: np.ndarray) -> np.ndarray:
        keep = np.zeros(len(opens), dtype=bool)
        found = np.fromiter((m.start() for m in pattern.finditer(piece)), dtype=np.int64)
        keep[np.searchsorted(opens, found, side="right") - 1] = True
        return keep
    return select


def _fixed_tokens(piece: bytes, opens: np.ndarray) -> Optional[list[bytes]]:
    """Each record's token when every record starts with the same bytes up to it (``{"token": "``, as the first
    record) and every token has the first one's length and is followed by its quote; else None."""
    if not opens.size:
        return None
    m = _FIRST_TOKEN.match(piece, int(opens[0]))
    arr = np.frombuffer(piece, dtype=np.uint8)
    if m is None:
        return None
    L, n = m.start(1) - int(opens[0]), m.end(1) - m.start(1)
    if int(opens[-1]) + L + n >= len(arr):
        return None
    win = arr[opens[:, None] + np.arange(L + n + 1)]  # [R, L + n + 1]
    tok = win[:, L:L + n]
    if not (np.all(win[:, :L] == win[0, :L]) and np.all(win[:, L + n] == ord('"'))
            and not np.isin(tok, np.frombuffer(b'"\\{}', dtype=np.uint8)).any()):
        return None
    return np.ascontiguousarray(tok).view(f"S{n}").ravel().tolist() if n else None


def token_in(tokens: Collection[str]) -> Selector:
    """A :data:`Selector` that keeps the records whose (first) ``"token"`` is one of ``tokens``; a record in which
    the byte scan does not find a plain token (no escaped characters) before any brace is kept."""
    wanted = {t.encode() for t in tokens}
    pattern = re.compile(rb'\{[^{}]*?"token"\s*:\s*"([^"\\]*)"')  # a record's first token, never past its braces

    def select(piece: bytes, opens: np.ndarray) -> np.ndarray:
        found = _fixed_tokens(piece, opens)
        if found is not None:
            return np.fromiter(map(wanted.__contains__, found), dtype=bool, count=len(found))
        matches = (pattern.match(piece, int(o)) for o in opens)  # anchored at each record's own "{"
        return np.fromiter((m is None or m.group(1) in wanted for m in matches), dtype=bool, count=len(opens))
    return select


def read_table(path: str | Path, convert: Callable[[list[dict]], T], block_bytes: int = BLOCK_BYTES,
               select: Optional[Selector] = None) -> list[T]:
    """``convert`` applied to the rows of a JSON-list table, piece by piece; one result per piece, in order.

    ``convert`` gets consecutive runs of rows (together every row, in file order) and must not keep the
    list it is given: what it returns is all that stays. It must have no side effects (a file whose
    layout cannot be cut is parsed again, whole). ``select`` (optional) skips, before parsing, records
    that ``convert`` would drop anyway (its records are a superset of what ``convert`` keeps; it is
    applied to pieces whose records are flat objects, every brace outside strings).

    Raises:
        TableError: the file is not valid JSON or not a list (its path and the parser's message).
    """
    path = Path(path)
    try:
        return _parse_blocks(path, convert, block_bytes, select)
    except _NoCut:
        return _parse_whole(path, convert)


def orjson_module():
    """orjson, imported on first use: the torch-free runtime (udga/deploy/infer_onnx.py) loads the formats package
    (its package ``__init__`` imports these readers) without reading any JSON table, and runs without orjson."""
    import orjson

    return orjson
