"""Where the schedule sits: the steps curve of the strongest DT and the released recipe (:data:`udga.results.rows.CURVE`)
at 720, 1440 and 2880 optimizer steps, source and target NDS*, from a ``released_<task>`` file.

A schedule is **converged** at a step count when doubling it gains less than :data:`CONVERGED` source val NDS*; the
campaign's steps are chosen on the source val this way (the target val is reported, never read to choose).
"""

from __future__ import annotations

import statistics
from typing import Any, Mapping, Optional, Sequence

from udga.results.rows import CURVE
from udga.utils.markdown import markdown_table

__all__ = ["CONVERGED", "curve", "chosen_steps", "schedule_markdown", "curve_series"]

CONVERGED = 0.005  # source val NDS* gained per doubling of the steps below which a schedule has converged


def _stats(values: Sequence[float]) -> tuple[float, float, int]:
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0, len(values)


def curve(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[tuple[int, dict[str, tuple[float, float, int]]]]]:
    """``{series: [(steps, {"source": (mean, sd, seeds), "target": ...}), ...]}`` by steps, for the rows of
    :data:`CURVE` that the records hold (each row's records must share one step count)."""
    out: dict[str, list] = {}
    for series, members in CURVE:
        for row in members:
            recs = [r for r in rows if r["row"] == row.label]
            steps = {r.get("steps") for r in recs}
            if not recs or len(steps) != 1 or None in steps:
                continue
            point = {d: _stats([float(r[d]["nds_star"]) for r in recs]) for d in ("source", "target")}
            out.setdefault(series, []).append((steps.pop(), point))
    return {k: sorted(v, key=lambda p: p[0]) for k, v in out.items()}


def chosen_steps(points: Sequence[tuple[int, Mapping[str, tuple[float, float, int]]]]) -> tuple[Optional[int], str]:
    """The fewest steps whose doubling gains less than :data:`CONVERGED` source NDS*, and a phrase; None while no
    doubling of the curve shows it."""
    for (a, pa), (b, pb) in zip(points, points[1:]):
        if b == 2 * a and pb["source"][0] - pa["source"][0] < CONVERGED:
            return a, f"converged at {a} steps (doubling gains {pb['source'][0] - pa['source'][0]:+.3f} source NDS*)"
    if not any(b == 2 * a for (a, _), (b, _) in zip(points, points[1:])):
        return None, "no doubling of its steps run yet"
    return None, f"not converged within the steps run (up to {points[-1][0]})"


def _fmt(s: tuple[float, float, int]) -> str:
    return f"{s[0]:.3f} ± {s[1]:.3f}"


def schedule_markdown(table: Mapping[str, Any]) -> str:
    """The steps-curve table of one released file, with each series' convergence ("" without two points)."""
    c = curve(table["rows"])
    if not any(len(p) > 1 for p in c.values()):
        return ""
    body, notes = [], []
    for series, points in c.items():
        prev = None
        for steps, p in points:
            gain = "-" if prev is None or steps != 2 * prev[0] else f"{p['source'][0] - prev[1]['source'][0]:+.3f}"
            body.append([series, str(steps), _fmt(p["source"]), _fmt(p["target"]), gain, str(p["source"][2])])
            prev = (steps, p)
        notes.append(f"- {series}: {chosen_steps(points)[1]}.")
    head = ["series", "steps", "source NDS*", "target NDS*", "source gain per doubling", "seeds"]
    return (f"Where the schedule sits (goal: the source val gains < {CONVERGED} per doubling; mean ± sd over seeds):\n\n"
            + markdown_table(head, body) + "\n\n" + "\n".join(notes) + "\n")


def curve_series(table: Mapping[str, Any]) -> dict[str, list[tuple[float, float, float, float]]]:
    """The figure's lines: ``{"<series>, <domain>": [(steps, mean, mean - sd, mean + sd), ...]}``."""
    out = {}
    for series, points in curve(table["rows"]).items():
        for d in ("source", "target"):
            out[f"{series}, {d}"] = [(float(s), p[d][0], p[d][0] - p[d][1], p[d][0] + p[d][1]) for s, p in points]
    return out
