"""The results files (``results/synthetic/<table>.json``) as the reproduction writes them: a run's
row, a row not run yet with the command that makes it, and docs/results.md rendered from them.

``tools/make_results.py`` (``add``, ``pending``, ``render``) and :mod:`udga.experiments.reproduce`
call these; the row itself is :func:`udga.results.report.run_record`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional, Sequence

from udga.results.claims import claims_markdown
from udga.results.figures import write_plots
from udga.results.release import read_manifest
from udga.results.report import load_tables, releases_markdown, render_markdown, run_record
from udga.results.store import add_record
from udga.results.rigmatrix import rigmatrix_markdown
from udga.results.store import read_results_file, write_results_file
from udga.results.truth import truth_markdown
from udga.utils import get_logger

__all__ = ["add_run", "add_pending", "render_results"]

logger = get_logger(__name__)
TABLE_META = ("kind", "task", "title", "note", "paper")  # what a results file takes from the row added with them


def add_run(file: str | os.PathLike, row: str, run: str | os.PathLike, *, metrics: Optional[str | os.PathLike] = None,
            no_adapters: Optional[str | os.PathLike] = None, wall: Optional[float] = None,
            domains: Sequence[str] = ("source", "target"), series: Optional[str] = None, x: Optional[float] = None,
            **table: Any) -> dict[str, Any]:
    """Add (or replace, by row and seed) the evaluated run ``run`` as ``row`` of the results file ``file``.

    ``metrics``: the folder of its ``metrics_<domain>.json`` (default: the run's own evaluation);
    ``no_adapters``: the folder of its ``--no-adapters`` evaluation (the source column without adapters);
    ``series`` and ``x``: a point of a curve table (kind ``budget``), given together; ``table``: the
    file's ``kind``, ``task``, ``title``, ``note`` and ``paper`` (the paper's numbers beside the table,
    :func:`udga.results.report.paper_column`). Returns the record.
    """
    unknown = set(table) - set(TABLE_META)
    if unknown:
        raise TypeError(f"add_run: unknown table fields {sorted(unknown)} (known: {list(TABLE_META)})")
    if (series is None) != (x is None):
        raise ValueError("add_run: series and x go together (a point of a curve table)")
    rec = run_record(row, run, None if metrics is None else str(metrics),
                     None if no_adapters is None else str(no_adapters), wall, domains)
    if series is not None:
        rec.update(series=series, x=x)
    add_record(file, rec, {k: v for k, v in table.items() if v})
    logger.info("%s: row '%s' seed %s added", file, row, rec["seed"])
    return rec


def add_pending(file: str | os.PathLike, row: str, command: str) -> None:
    """List ``row`` in ``file`` as not run yet, with the ``command`` that makes it (unless it has a record)."""
    path = Path(file)
    data = read_results_file(path) if path.is_file() else {"table": path.stem, "rows": [], "pending": []}
    if row not in {r["row"] for r in data["rows"]}:
        data["pending"] = [p for p in data.get("pending", []) if p["row"] != row] + [{"row": row, "command": command}]
    write_results_file(path, data)


def render_results(results: str | os.PathLike, md: str | os.PathLike, img: str | os.PathLike,
                   check: bool = False) -> tuple[bool, str]:
    """Write ``md`` (docs/results.md) and the figures in ``img`` from the results files of ``results``
    (with ``results/notes.md`` as the header and ``results/checkpoints/manifest.json``'s releases).
    ``check``: compare with ``md`` instead of writing. Returns (up to date or written, a message)."""
    tables = load_tables(results)
    notes = Path(results) / "notes.md"
    header = notes.read_text(encoding="utf-8") if notes.is_file() else "# Results\n"
    img_dir, md_dir = Path(img), Path(md).resolve().parent
    pngs = sorted(img_dir.glob("*_fig*.png")) if check else sorted(write_plots(tables, img_dir))
    links = [str(Path(p).resolve().relative_to(md_dir)) if Path(p).resolve().is_relative_to(md_dir) else str(p) for p in pngs]
    qual = sorted(img_dir.glob("qualitative*.png"))
    links += [str(p.resolve().relative_to(md_dir)) for p in qual if p.resolve().is_relative_to(md_dir)]
    rel_dir = Path(results) / "checkpoints"
    plain = [t for t in tables if t.get("kind") != "rigmatrix"]  # the rig matrix has its own section
    text = render_markdown(plain, header, links, releases_markdown(read_manifest(rel_dir), rel_dir.as_posix()),
                           claims_markdown(tables) + rigmatrix_markdown(tables) + truth_markdown(Path(results) / "truth"))
    if check:
        old = Path(md).read_text(encoding="utf-8") if Path(md).is_file() else ""
        if old != text:
            return False, f"{md} is stale: regenerate with python tools/make_results.py render"
        return True, f"{md} matches {results}/*.json"
    Path(md).write_text(text, encoding="utf-8")
    return True, f"[results] wrote {md} ({len(tables)} tables) and {len(pngs)} plots in {img_dir}"
