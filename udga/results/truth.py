"""The truth test's tables of docs/results.md: ``results/synthetic/truth/<name>.json`` (``tools/depth_truth.py
--json``, made by ``scripts/truth_tables.sh``) -> one markdown table per file: per domain, augmentation and logit
encoding (rows), each term's margin (the smallest hypothesis / truth ratio minus 1: above 0 when the true depth is
the strict minimum) and the hypothesis that came closest; a summary table of every file first."""

from __future__ import annotations

import json
import os
from pathlib import Path

from udga.utils.markdown import markdown_table

__all__ = ["truth_markdown"]

TERM_ORDER = ("ov", "ov_spatial", "ov_temporal", "p", "p_spatial", "p_temporal")


def _table(rows: list[dict]) -> str:
    terms = [t for t in TERM_ORDER if any(r["term"] == t for r in rows)]
    keys: list[tuple] = []
    cells: dict[tuple, dict[str, str]] = {}
    for r in rows:
        key = (r["domain"], "on" if r["augment"] else "off", r["encoding"])
        if key not in cells:
            keys.append(key)
            cells[key] = {}
        cells[key][r["term"]] = f"{r['margin']:+.3f} ({r['worst']})"
    body = [[*key, *(cells[key].get(t, "-") for t in terms)] for key in keys]
    return markdown_table(["domain", "augmentation", "encoding", *(f"L_{t}" for t in terms)], body)


def _summary(named: list[tuple[str, list[dict]]]) -> str:
    """One line per file: per term the smallest margin over its rows, how many rows have the truth as the strict
    minimum, and (newer files) the mean fraction of pixels the term's masks keep at the truth."""
    terms = [t for t in TERM_ORDER if any(r["term"] == t for _, rows in named for r in rows)]
    body = []
    for name, rows in named:
        cells = []
        for t in terms:
            mine = [r for r in rows if r["term"] == t]
            if not mine:
                cells.append("-")
                continue
            kept = [r["kept"] for r in mine if r.get("kept") is not None]
            share = f", kept {sum(kept) / len(kept):.2f}" if kept else ""
            cells.append(f"{min(r['margin'] for r in mine):+.3f} ({sum(r['margin'] > 0 for r in mine)}/{len(mine)}{share})")
        body.append([f"`{name}`", *cells])
    return markdown_table(["file", *(f"L_{t}" for t in terms)], body)


def truth_markdown(folder: str | os.PathLike, title: str = "## L_ov's truth test: margins on the rendered true depth") -> str:
    """The section (empty when ``folder`` has no ``*.json``): one table per file, in name order."""
    files = sorted(Path(folder).glob("*.json"))
    if not files:
        return ""
    parts = [f"{title}\n", "Made by `bash scripts/truth_tables.sh` (`tools/depth_truth.py`, `udga.engine.depth_truth`): the "
             "trainer's loss function on real batches of the demo world with its rendered true depth "
             "(`make_synthetic.py --save-depth`), 6 frames per row. A cell is the margin, the smallest "
             "hypothesis / truth ratio minus 1 over x0.6, x0.8, x0.9, x1.1, x1.25, x1.6, flat 10 / 20 / 30 m and a "
             "random scale per camera (above 0: the truth is the strict minimum), and the hypothesis that came "
             "closest. No training and no seed: the numbers are deterministic for a world and a commit.\n"]
    named = [(f.stem, json.loads(f.read_text(encoding="utf-8"))) for f in files]
    parts.append("Summary: per file and term, the smallest margin over its rows, (rows where the truth is the strict "
                 "minimum / rows, and the mean fraction of pixels its masks keep at the truth where recorded).\n")
    parts.append(_summary(named) + "\n")
    for (name, rows), f in zip(named, files):
        parts.append(f"### `{name}`\n")
        parts.append(f"Source file: `results/synthetic/truth/{f.name}`.\n")
        parts.append(_table(rows) + "\n")
    return "\n".join(parts)
