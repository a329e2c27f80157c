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

__all__ = ["CONVERGED", "curve", "gain", "chosen_steps", "schedule_markdown", "curve_series"]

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
            point["per_seed"] = {r.get("seed"): float(r["source"]["nds_star"]) for r in recs}  # source, for the gains
            out.setdefault(series, []).append((steps.pop(), point))
    return {k: sorted(v, key=lambda p: p[0]) for k, v in out.items()}


def gain(pa: Mapping[str, Any], pb: Mapping[str, Any]) -> Optional[tuple[float, int]]:
    """The mean source NDS* gained from point ``pa`` to ``pb`` over the seeds both have, and their count (None
    without a common seed)."""
    common = sorted(set(pa["per_seed"]) & set(pb["per_seed"]))
    if not common:
        return None
    return statistics.fmean(pb["per_seed"][s] - pa["per_seed"][s] for s in common), len(common)


def chosen_steps(points: Sequence[tuple[int, Mapping[str, Any]]]) -> tuple[Optional[int], str]:
    """The fewest steps whose doubling gains less than :data:`CONVERGED` source NDS* (on the common seeds), and a
    phrase; None while no doubling of the curve shows it."""
    for (a, pa), (b, pb) in zip(points, points[1:]):
        g = gain(pa, pb) if b == 2 * a else None
        if g is not None and g[0] < CONVERGED:
            return a, f"converged at {a} steps (doubling gains {g[0]:+.3f} source NDS*, {g[1]} common seeds)"
    if not any(b == 2 * a for (a, _), (b, _) in zip(points, points[1:])):
        return None, "no doubling of its steps run yet"
    return None, f"not converged within the steps run (up to {points[-1][0]})"


def _fmt(s: tuple[float, float, int]) -> str:
    return f"{s[0]:.3f}" + (f" ± {s[1]:.3f}" if s[2] > 1 else " (1 seed)")


def schedule_markdown(table: Mapping[str, Any]) -> str:
    """The steps-curve table of one released file, with each series' convergence ("" without two points)."""
    c = curve(table["rows"])
    if not any(len(p) > 1 for p in c.values()):
        return ""
    body, notes = [], []
    for series, points in c.items():
        prev = None
        for steps, p in points:
            g = None if prev is None or steps != 2 * prev[0] else gain(prev[1], p)
            body.append([series, str(steps), _fmt(p["source"]), _fmt(p["target"]),
                         "-" if g is None else f"{g[0]:+.3f} ({g[1]} seed{'s' if g[1] > 1 else ''})", str(p["source"][2])])
            prev = (steps, p)
        notes.append(f"- {series}: {chosen_steps(points)[1]}.")
    head = ["series", "steps", "source NDS*", "target NDS*", "source gain per doubling, common seeds", "seeds"]
    return (f"Where the schedule sits (goal: the source val gains < {CONVERGED} per doubling; mean ± sd over seeds):\n\n"
            + markdown_table(head, body) + "\n\n" + "\n".join(notes) + "\n")


def curve_series(table: Mapping[str, Any]) -> dict[str, list[tuple[float, float, float, float]]]:
    """The figure's lines: ``{"<series>, <domain>": [(steps, mean, mean - sd, mean + sd), ...]}``."""
    out = {}
    for series, points in curve(table["rows"]).items():
        for d in ("source", "target"):
            out[f"{series}, {d}"] = [(float(st), p[d][0], p[d][0] - p[d][1], p[d][0] + p[d][1]) for st, p in points]
    return out
