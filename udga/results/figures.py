"""The results tables' figures, drawn with OpenCV: the paper's Fig. 1 (source vs target NDS*) and Fig. 5
(target NDS* vs trainable parameters) per main table, and the budget curves (target NDS* and depth AbsRel
against the training budget, with intervals) per budget table. ``tools/make_results.py render`` writes them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from udga.drawing.charts import draw_curves, draw_heatmap, draw_scatter
from udga.results.report import DT, ORACLE, aggregate, curve_points
from udga.results.rigmatrix import matrix
from udga.results.schedule import curve_series

__all__ = ["write_plots"]


def write_plots(tables: Sequence[Mapping[str, Any]], out_dir: str | os.PathLike) -> list[Path]:
    """Per main table: source vs target NDS* (the paper's Fig. 1) and target NDS* vs trainable
    parameters (Fig. 5); per budget table: target NDS* and target depth AbsRel against the budget; per rig
    matrix: the NDS* heatmap; PNGs in ``out_dir``; returns the files."""
    import cv2

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for t in tables:
        if t.get("kind") == "budget" and t["rows"]:
            files += _write_budget_plots(t, out_dir)
        if t.get("kind") == "rigmatrix" and t["rows"]:
            files.append(_write_heatmap(t, out_dir))
        if t["table"].startswith("released_") and any(len(v) > 1 for v in curve_series(t).values()):
            files.append(_write_steps_curve(t, out_dir))
        if t.get("kind") != "main" or not t["rows"]:
            continue
        groups = [g for g in aggregate(t["rows"]) if "source" in g and "target" in g]
        fig1 = [(g["row"], g["source"]["nds_star"][0], g["target"]["nds_star"][0]) for g in groups]
        fig5 = [(g["row"], float(g["params"]), g["target"]["nds_star"][0]) for g in groups
                if g["params"] and g["row"] not in (DT, ORACLE)]
        for name, pts, xl, log_x in (("fig1_source_vs_target", fig1, "source NDS*", False),
                                     ("fig5_params_vs_target", fig5, "trainable parameters (log)", True)):
            if not pts:
                continue
            path = out_dir / f"{t['table']}_{name}.png"
            img = draw_scatter(pts, xl, "target NDS*", f"{t.get('title', t['table'])}"[:70], log_x=log_x)
            if not cv2.imwrite(str(path), img):
                raise OSError(f"could not write {path}")
            files.append(path)
    return files


def _write_budget_plots(table: Mapping[str, Any], out_dir: Path) -> list[Path]:
    import cv2

    groups, files = aggregate(table["rows"]), []
    for metric, label in (("nds_star", "target NDS*"), ("depth_abs_rel", "target depth AbsRel")):
        series = curve_points(groups, "target", metric)
        if not series:
            continue
        path = out_dir / f"{table['table']}_fig_budget_{metric}.png"  # *_fig*: the links render --check expects
        img = draw_curves(series, "training budget (x the main table's frames, log2)", f"{label} [95% interval]",
                          f"{table.get('title', table['table'])}"[:70])
        if not cv2.imwrite(str(path), img):
            raise OSError(f"could not write {path}")
        files.append(path)
    return files


def _write_heatmap(table: Mapping[str, Any], out_dir: Path) -> Path:
    """The rig matrix's target NDS* per model (and train rig) and test rig."""
    import cv2

    m = matrix(table["rows"])
    rigs = list(dict.fromkeys(r["rig"] for r in table["rows"]))
    keys = sorted(m)
    values = [[m[k][rig]["nds"] if rig in m[k] else float("nan") for rig in rigs] for k in keys]
    img = draw_heatmap(values, [f"{model} ({train})"[:48] for train, model in keys], rigs,
                       f"{table.get('title', table['table'])}: target NDS*"[:90])
    path = out_dir / f"{table['table']}_fig_heatmap.png"
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    return path


def _write_steps_curve(table: Mapping[str, Any], out_dir: Path) -> Path:
    """NDS* against optimizer steps, source and target, per series of the steps curve (mean ± sd over seeds), and
    the points as ``<png stem>.json`` beside it."""
    import json

    import cv2

    series = curve_series(table)
    path = out_dir / f"{table['table']}_fig_steps.png"
    # the task part of the table's title ("...: synthetic lyft -> nusc (cpu_tiny, ...)"), short enough to fit
    task = str(table.get("title", table["table"])).split(": ", 1)[-1].split(" (")[0]
    img = draw_curves(series, "optimizer steps (log2)", "NDS* [mean ± sd over seeds]", f"The steps curve: {task}",
                      x_format="{:g}")
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    path.with_suffix(".json").write_text(json.dumps({"table": table["table"], "series": series}, indent=1) + "\n")
    return path
