"""The claims table of docs/results.md: the paper's DG and adaptation claims read in three recipes side by side,
the paper's text, the authors' released code, and ours (udga's truth-minimal L_ov), from the ``released`` stage's
files (``results/synthetic/released_<task>.json``; :mod:`udga.experiments.released`).

A claim compares two rows of one file on one metric and domain, over the seeds both rows have, with the paired 95 %
scene-bootstrap interval of the difference of their seed means (:func:`udga.results.report.paired_difference`).
Its verdict follows the protocol of docs/results.md: **reproduced** when the interval excludes the reverse ordering,
**reversed** when it excludes the claimed one, **not resolved** otherwise; with fewer than 3 seeds a verdict is an
**indication** only. The scene bootstrap pools the seeds' scenes, so its interval does not hold the seed-to-seed
spread: a verdict that some seed's own difference contradicts names how many seeds agree with it ("2 of 3 agree").
The adaptation claim reads the Closed Gap of "UDGA 5% on <base>" against a threshold.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from udga.results.report import aggregate, closed_gap_intervals, closed_gaps, depth_ratio_means, paired_difference
from udga.results.rows import (DG_PAPER, DG_RELEASED, DG_ROBUST, DT, DT_FOCAL, DT_FOCAL_SCALED, DT_LONG, NO_FOCAL, NO_LD,
                               NO_YAW, ORACLE, OV_EXPECTED, Row, row_named)
from udga.utils.markdown import markdown_table

__all__ = ["CLAIMS", "LEVERS", "RATIO_ROWS", "RECIPES", "claim_cell", "claims_markdown", "gap_cell", "lever_rows",
           "ratio_goal_rows", "seed_differences", "verdict"]

RECIPES = (  # column, the recipe's DG row
    ("paper text", DG_PAPER), ("released code", DG_RELEASED), ("ours (truth-minimal L_ov)", DG_ROBUST))
CLAIMS = (  # claim, metric, domain, higher is better, the row it is compared with, the recipe columns it applies to
    ("DG beats DT on the target (NDS*)", "nds_star", "target", True, DT, None),
    ("DG beats DT trained as many steps, on the target (NDS*)", "nds_star", "target", True, DT_LONG, ("released code",)),
    ("DG beats DT + focal with the scaled camera vector, on the target (NDS*)", "nds_star", "target", True,
     DT_FOCAL_SCALED, ("released code",)),  # the strongest DT of the released stage
    ("DG's target depth beats DT's (AbsRel)", "depth_abs_rel", "target", False, DT, None),
    ("DG keeps the source (NDS* against DT's)", "nds_star", "source", True, DT, None),
)
GAP_GOAL = 50.0  # % of the gap UDGA 5 % closes: the released-recipe issue's goal (the paper's tables: >= 75 %)
MIN_SEEDS = 3  # seeds a verdict needs; fewer give an indication
RATIO_GOAL = 0.10  # the released-recipe issue's depth goal: per camera, target / source median depth ratio within 10 % of 1
RATIO_ROWS = (DT, DT_FOCAL, DT_FOCAL_SCALED, DG_RELEASED)  # rows the goal is read on
LEVERS = (  # lever, the row with it, the row without it (the released stage's rows)
    ("LiDAR depth L_d", DG_RELEASED, NO_LD),
    ("focal normalisation", DG_RELEASED, NO_FOCAL),
    ("the logits form of L_ov (against the paper text's)", DG_RELEASED, OV_EXPECTED),
    ("yaw copies", DG_RELEASED, NO_YAW),
    ("focal normalisation, in DT", DT_FOCAL, DT),
    ("the scaled camera vector, in DT + focal", DT_FOCAL_SCALED, DT_FOCAL),
)


def _check_rows(rows: Sequence[Row]) -> None:
    """Every row a claim, recipe, ratio goal or lever names is one the released stage trains.

    Raises:
        ValueError: at import, naming the row that no stage defines (it would read as "not run" forever).
    """
    for row in rows:
        if row_named(row.label) != row:
            raise ValueError(f"claims: the row '{row.label}' differs from the released stage's row of that label")


_check_rows([*(r for _, r in RECIPES), *(c[4] for c in CLAIMS), *RATIO_ROWS, *(r for lever in LEVERS for r in lever[1:])])
LEVER_METRICS = (("target NDS*", "nds_star", "target", True), ("source NDS*", "nds_star", "source", True),
                 ("target depth AbsRel", "depth_abs_rel", "target", False))


def verdict(lo: float, hi: float, higher_is_better: bool, seeds: int) -> str:
    """The protocol's word for a difference (row - ref) whose paired interval is [lo, hi]."""
    good, bad = (lo > 0, hi < 0) if higher_is_better else (hi < 0, lo > 0)
    word = "reproduced" if good else "reversed" if bad else "not resolved"
    return word if seeds >= MIN_SEEDS else f"indication: {word}"


def _seeds(n: int) -> str:
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _common(rows: Sequence[Mapping[str, Any]], names: Sequence[str]) -> list[dict[str, Any]]:
    """The :func:`aggregate` groups of ``names`` over the seeds all of them have (empty when one is missing)."""
    seeds = None
    for name in names:
        have = {r.get("seed") for r in rows if r["row"] == name}
        seeds = have if seeds is None else seeds & have
    if not seeds:
        return []
    groups = {g["row"]: g for g in aggregate([r for r in rows if r["row"] in names and r.get("seed") in seeds])}
    return [groups[n] for n in names]


def claim_cell(rows: Sequence[Mapping[str, Any]], row: str, ref: str, metric: str, domain: str,
               higher_is_better: bool) -> str:
    """One cell: the verdict, the difference of seed means and its interval, the seeds (or why there is none).

    A "reproduced" or "reversed" cell that some seed's own difference contradicts says how many seeds agree with
    its direction ("3 seeds, 2 of 3 agree"): the scene bootstrap pools the seeds' scenes, so its interval does not
    hold the seed-to-seed spread."""
    pair = _common(rows, (row, ref))
    if not pair:
        return "not run"
    diff = paired_difference(pair[0], pair[1], domain, metric)
    n = len(pair[0]["seeds"])
    if diff is None:
        return f"no paired draws ({_seeds(n)})"
    d, lo, hi = diff
    word = verdict(lo, hi, higher_is_better, n)
    seeds = _seeds(n)
    if word.endswith(("reproduced", "reversed")):
        sign = 1.0 if word.endswith("reproduced") == higher_is_better else -1.0  # the verdict's direction of row - ref
        agree = sum(sign * v > 0 for v in seed_differences(rows, row, ref, metric, domain, pair[0]["seeds"]))
        seeds += f", {agree} of {n} agree" if agree < n else ""
    return f"{word}: {d:+.3f} [{lo:+.3f}, {hi:+.3f}] ({seeds})"


def seed_differences(rows: Sequence[Mapping[str, Any]], row: str, ref: str, metric: str, domain: str,
                     seeds: Sequence[int]) -> list[float]:
    """Per seed of ``seeds`` (each held by both rows), ``row``'s ``domain`` ``metric`` minus ``ref``'s."""
    value = {(r["row"], r.get("seed")): float(r[domain][metric]) for r in rows if r["row"] in (row, ref)}
    return [value[(row, s)] - value[(ref, s)] for s in seeds]


def gap_cell(rows: Sequence[Mapping[str, Any]], base: str) -> str:
    """The Closed Gap of "UDGA 5% on <base>" with its interval against :data:`GAP_GOAL` (or why there is none)."""
    udga = f"UDGA 5% on {base}"
    groups = _common(rows, (DT.label, ORACLE.label, udga))
    if not groups:
        adapted = any(r["row"].startswith("UDGA 5% on ") for r in rows)
        return "not run (the source val chose another base)" if adapted and not any(r["row"] == udga for r in rows) \
            else "not run"
    gap, ci = closed_gaps(groups)[udga], closed_gap_intervals(groups)[udga]
    n = len(groups[2]["seeds"])
    if gap is None or ci is None:
        return f"no paired draws ({_seeds(n)})"
    word = "reached" if ci[0] > GAP_GOAL else "not reached" if ci[1] < GAP_GOAL else "not resolved"
    word = word if n >= MIN_SEEDS else f"indication: {word}"
    return f"{word}: {gap:+.1f} % [{ci[0]:+.1f}, {ci[1]:+.1f}] ({_seeds(n)})"


def ratio_goal_rows(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Per row of :data:`RATIO_ROWS` that has depth ratios: its cameras' range of the seed-mean target / source median
    depth ratio, whether every camera is within :data:`RATIO_GOAL` of 1 (read at the two decimals shown), and its
    seeds."""
    out = []
    labels = {r.label for r in RATIO_ROWS}
    for row, per_cam, n in depth_ratio_means(aggregate([r for r in rows if r["row"] in labels])):
        lo, hi = round(min(per_cam.values()), 2), round(max(per_cam.values()), 2)  # as shown, so the verdict agrees
        met = "yes" if round(abs(lo - 1), 2) <= RATIO_GOAL and round(abs(hi - 1), 2) <= RATIO_GOAL else "no"
        out.append([row, f"{lo:.2f} to {hi:.2f}", met if n >= MIN_SEEDS else f"indication: {met}", str(n)])
    return out


def lever_rows(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Per lever of :data:`LEVERS` whose without-row has a record: the paired cells of (with − without) per
    :data:`LEVER_METRICS` ("reproduced": the lever helps, its interval excludes the reverse)."""
    present = {r["row"] for r in rows}
    return [[lever, *(claim_cell(rows, with_.label, without.label, metric, domain, higher)
                      for _, metric, domain, higher in LEVER_METRICS)]
            for lever, with_, without in LEVERS if without.label in present and with_.label in present]


def _task_table(table: Mapping[str, Any]) -> str:
    rows = table["rows"]
    present = {r["row"] for r in rows}
    recipes = [(col, dg.label) for col, dg in RECIPES if dg.label in present] or [(c, dg.label) for c, dg in RECIPES]
    body: list[list[str]] = []
    for claim, metric, domain, higher, ref, columns in CLAIMS:
        body.append([claim, *(claim_cell(rows, dg, ref.label, metric, domain, higher) if columns is None or col in columns
                              else "-" for col, dg in recipes)])
    body.append([f"UDGA 5 % on that DG closes >= {GAP_GOAL:g} % of the gap (Closed Gap)",
                 *(gap_cell(rows, dg) for _, dg in recipes)])
    return markdown_table(["claim", *(c for c, _ in recipes)], body)


def claims_markdown(tables: Sequence[Mapping[str, Any]]) -> str:
    """The claims section of docs/results.md: one table per ``released_<task>`` file ("" when there is none)."""
    released = [t for t in tables if t["table"].startswith("released_")]
    if not released:
        return ""
    parts = ["## The paper's claims in three recipes: paper text, released code, ours\n",
             "Made from the `released` stage's files (`python tools/reproduce.py released --seeds 0 1 2`). Each cell: "
             "the verdict, the difference of seed means (the recipe's DG row minus Direct Transfer, minus DT trained as "
             "many steps as the released recipe, whose yaw copies double an epoch, or minus DT + focal with the scaled "
             "camera vector, the strongest DT of the stage) and its paired 95 % "
             "scene-bootstrap interval, over the seeds both rows have. Reproduced: the interval excludes the reverse "
             f"ordering; fewer than {MIN_SEEDS} seeds give an indication only. The interval pools the seeds' scenes and "
             "does not hold the seed-to-seed spread, so a verdict that some seed's own difference contradicts says how "
             "many seeds agree with it (\"2 of 3 agree\"). The adaptation row reads the Closed Gap "
             "of UDGA 5 % on the DG base the source val split chose (the other bases are not adapted).\n"]
    for t in released:
        task = t.get("task", t["table"])
        tag = t["table"].removeprefix(f"released_{task}").lstrip("_")
        parts.append(f"### {task}" + (f" (the second machine's rows, {tag}: they pair only with each other)" if tag else "") + "\n")
        parts.append(_task_table(t) + "\n")
        ratios = ratio_goal_rows(t["rows"])
        if ratios:
            parts.append(f"Depth scale across the rigs (goal: every camera's target / source median depth ratio within "
                         f"{RATIO_GOAL:.0%} of 1):\n")
            parts.append(markdown_table(["row", "cameras' range", f"within {RATIO_GOAL:.0%}", "seeds"], ratios) + "\n")
        levers = lever_rows(t["rows"])
        if levers:
            parts.append("Each lever on its own (the row with it minus the row without it, paired over the seeds both "
                         "have; reproduced: the lever helps):\n")
            parts.append(markdown_table(["lever", *(name for name, *_ in LEVER_METRICS)], levers) + "\n")
    return "\n".join(parts) + "\n"

