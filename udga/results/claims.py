"""The claims section of docs/results.md: the paper's DG and adaptation claims read in three recipes side by side,
the paper's text, the authors' released code, and ours (udga's truth-minimal L_ov), from the ``released`` stage's
files (``results/synthetic/released_<task>.json``; :mod:`udga.experiments.released`).

A claim compares a recipe's DG row with a reference row (:mod:`udga.results.rows`) on one metric and domain, over
the seeds both rows have (:func:`udga.results.verdicts.compare`). The verdict reads the two-level interval
(seeds and scenes resampled); the scene-only interval and its verdict stay beside it, so a reader sees which
verdicts the two-level rule changes.

**Equal steps.** A claim compares rows trained for the same number of optimizer steps: of its reference rows, the
one trained as many steps as the recipe's row. When none is, the cell is refused. The explicitly named budget
claims (:attr:`Claim.budget`) compare different steps, and say so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

from udga.results.report import aggregate, depth_ratio_means
from udga.results.rows import (ADAPT_ROWS, DG_CANDIDATES, DG_OV_TRUTH, DG_PAPER, DG_RELEASED, DG_ROBUST, DG_SCALED, DT, DT_FOCAL,
                               DG_HEIGHT, DG_RELEASED_2880, DT_FOCAL_SCALED, DT_FOCAL_SCALED_LONG, DT_LONG, DT_STRONGEST_2880,
                               HEIGHT_AUG, HEIGHT_AUG_GROUND,
                               MAPS_ALL, MAPS_ALL_NO_FOCAL, MAPS_GROUND, MAPS_INVF,
                               MAPS_PLUCKER, NO_FOCAL, NO_LD, NO_OV, NO_YAW_LONG, ORACLE, OURS, OV_EXPECTED, Row, row_named)
from udga.results.schedule import schedule_markdown
from udga.results.verdicts import MIN_SEEDS, OLD_MIN_SEEDS, Comparison, compare, gap_comparison, old_verdict, verdict
from udga.utils.markdown import markdown_table

__all__ = ["BEST_CLAIM", "CLAIMS", "GAP_GOALS", "best_dg", "LEVERS", "RATIO_ROWS", "RECIPES", "Claim", "claim_rows", "claims_markdown",
           "lever_rows", "ratio_goal_rows"]


@dataclass(frozen=True)
class Claim:
    """One claim, read for each recipe column it applies to."""

    text: str  # the claim as the table states it
    refs: tuple[Row, ...]  # the rows it is compared with: the one trained as many steps as the recipe's row is read
    metric: str = "nds_star"  # a metric with stored bootstrap draws
    domain: str = "target"  # source or target val
    higher: bool = True  # higher is better
    recipes: Optional[tuple[str, ...]] = None  # the recipe columns it applies to (None: all)
    budget: bool = False  # a named budget claim: compares refs[0] whatever its steps, and says so


RECIPES = (  # column, the recipe's DG row
    ("paper text", DG_PAPER), ("released code", DG_RELEASED), ("paper text + truth-minimal L_ov", DG_ROBUST))
RELEASED_ONLY = ("released code",)
CLAIMS = (
    Claim("DG beats DT at equal steps (target NDS*)", (DT, DT_LONG)),
    Claim("DG beats the strongest DT at equal steps: DT + focal + scaled camera vector (target NDS*)",
          (DT_FOCAL_SCALED, DT_FOCAL_SCALED_LONG)),
    Claim("L_ov adds to the released recipe: against λ_ov = 0 (target NDS*)", (NO_OV,), recipes=RELEASED_ONLY),
    Claim("DG's target depth beats DT's at equal steps (AbsRel)", (DT, DT_LONG), "depth_abs_rel", higher=False),
    Claim("DG keeps the source at equal steps (source NDS* against DT's)", (DT, DT_LONG), domain="source"),
    Claim("budget: DG beats DT trained half the steps (target NDS*)", (DT,), recipes=RELEASED_ONLY, budget=True),
    Claim("budget: DG beats DT + focal + scaled camera vector trained half the steps (target NDS*)",
          (DT_FOCAL_SCALED,), recipes=RELEASED_ONLY, budget=True),
)
GAP_GOALS = (50.0, 90.0)  # % of the gap UDGA 5 % closes: the released-recipe issue's goal, the rig-geometry issue's
UDGA, ADAPTER = ADAPT_ROWS["udga_5pct"], ADAPT_ROWS["adapter_5pct"]
RATIO_GOAL = 0.10  # the depth goal: per camera, target / source median depth ratio within 10 % of 1
RATIO_ROWS = (DT, DT_FOCAL, DT_FOCAL_SCALED, DT_FOCAL_SCALED_LONG, DG_RELEASED, NO_OV, DG_SCALED, DG_OV_TRUTH,
              MAPS_GROUND, MAPS_INVF, MAPS_PLUCKER, MAPS_ALL, MAPS_ALL_NO_FOCAL, HEIGHT_AUG, HEIGHT_AUG_GROUND,
              DG_HEIGHT, OURS)  # rows the goal is read on
LEVERS = (  # lever, the row with it, the row without it (the released stage's rows)
    ("L_ov (the chosen λ_ov against 0)", DG_RELEASED, NO_OV),
    ("LiDAR depth L_d", DG_RELEASED, NO_LD),
    ("focal normalisation", DG_RELEASED, NO_FOCAL),
    ("the logits form of L_ov (against the paper text's)", DG_RELEASED, OV_EXPECTED),
    ("yaw copies (against the row without them, at equal steps)", DG_RELEASED, NO_YAW_LONG),
    ("the scaled camera vector, in the released recipe", DG_SCALED, DG_RELEASED),
    ("the truth-minimal L_ov, in place of the logits form", DG_OV_TRUTH, DG_RELEASED),
    ("focal normalisation, in DT", DT_FOCAL, DT),
    ("the scaled camera vector, in DT + focal", DT_FOCAL_SCALED, DT_FOCAL),
    ("the ground-depth map, in the strongest DT", MAPS_GROUND, DT_FOCAL_SCALED_LONG),
    ("the inverse-focal map, in the strongest DT", MAPS_INVF, DT_FOCAL_SCALED_LONG),
    ("the Plücker map, in the strongest DT", MAPS_PLUCKER, DT_FOCAL_SCALED_LONG),
    ("all three geometry maps, in the strongest DT", MAPS_ALL, DT_FOCAL_SCALED_LONG),
    ("focal normalisation, in the strongest DT + all three maps", MAPS_ALL, MAPS_ALL_NO_FOCAL),
    ("the camera-height augmentation, in the strongest DT", HEIGHT_AUG, DT_FOCAL_SCALED_LONG),
    ("the ground-depth map, in the strongest DT with the height augmentation", HEIGHT_AUG_GROUND, HEIGHT_AUG),
    ("the camera-height augmentation, in the released recipe + scaled camera vector", DG_HEIGHT, DG_SCALED),
    ("ours (scaled camera vector, the chosen maps and L_ov form) against the released recipe", OURS, DG_RELEASED),
    ("the chosen maps and L_ov form, in the released recipe + scaled camera vector", OURS, DG_SCALED),
    # the steps curve's far point: does the DG - strongest DT ordering hold at twice the tables' steps?
    ("the released recipe against the strongest DT, 2880 steps each", DG_RELEASED_2880, DT_STRONGEST_2880),
)
LEVER_METRICS = (("target NDS*", "nds_star", "target", True), ("source NDS*", "nds_star", "source", True),
                 ("target depth AbsRel", "depth_abs_rel", "target", False))
HEAD = ["steps (row / ref)", "verdict", "mean ± sd", "two-level 95 %", "seed t 95 %", "scene-only 95 %", "per seed",
        "old rule"]


def _check_rows(rows: Sequence[Row]) -> None:
    """Every row a claim, recipe, ratio goal or lever names is one the released stage trains.

    Raises:
        ValueError: at import, naming the row that no stage defines (it would read as "not run" forever).
    """
    for row in rows:
        if row_named(row.label) != row:
            raise ValueError(f"claims: the row '{row.label}' differs from the released stage's row of that label")


_check_rows([*(r for _, r in RECIPES), *(r for c in CLAIMS for r in c.refs), *RATIO_ROWS,
             *(r for lever in LEVERS for r in lever[1:])])


def _steps(steps: Sequence[Optional[int]]) -> str:
    return " / ".join("?" if s is None else str(s) for s in steps)


def _interval(ci: Optional[Sequence[float]], digits: int = 3) -> str:
    return "-" if ci is None else f"[{ci[0]:+.{digits}f}, {ci[1]:+.{digits}f}]"


def comparison_cells(c: Comparison, higher: bool, digits: int = 3, word: Optional[str] = None,
                     old: Optional[str] = None) -> list[str]:
    """The :data:`HEAD` cells of a comparison; ``word`` and ``old``: the two-level and scene-only verdicts when they
    are not the difference's own (a goal's)."""
    n = len(c.seeds)
    word = word or ("no paired draws" if c.two_level is None else verdict(*c.two_level, higher, n))
    fmt = f"{{:+.{digits}f}}"
    return [_steps(c.steps), f"{word} ({n} seed{'s' if n != 1 else ''})",
            f"{fmt.format(c.point)} ± {c.sd:.{digits}f}", _interval(c.two_level, digits), _interval(c.t_interval, digits),
            _interval(c.scene, digits),
            ", ".join(fmt.format(v) for v in c.per_seed), old or old_verdict(c, higher)]


def goal_word(ci: Optional[Sequence[float]], goal: float, seeds: int, min_seeds: int = MIN_SEEDS) -> str:
    """Whether the interval ``ci`` of a Closed Gap lies above ``goal`` ("reached"), below it, or spans it."""
    if ci is None:
        return "-"
    word = "reached" if ci[0] > goal else "not reached" if ci[1] < goal else "not resolved"
    return word if seeds >= min_seeds else f"indication: {word}"


def _pick_ref(rows: Sequence[Mapping[str, Any]], row: str, claim: Claim) -> tuple[Optional[Comparison], str]:
    """The comparison of ``row`` with the claim's reference at equal steps (or its budget reference), and a reason
    when there is none ("not run", "refused: ...")."""
    found = [(ref, compare(rows, row, ref.label, claim.metric, claim.domain)) for ref in claim.refs]
    found = [(ref, c) for ref, c in found if c is not None]
    if not found:
        return None, "not run"
    if claim.budget:
        return found[0][1], ""
    for _, c in found:
        if c.steps[0] is not None and c.steps[0] == c.steps[1]:
            return c, ""
    steps = "; ".join(f"{ref.label} {_steps(c.steps)}" for ref, c in found)
    return None, f"refused: no reference at equal steps ({steps})"


def _claim_row(rows: Sequence[Mapping[str, Any]], claim: Claim, recipe: str, dg: Row) -> list[str]:
    c, why = _pick_ref(rows, dg.label, claim)
    if c is None:
        return [claim.text, recipe, why, *["-"] * (len(HEAD) - 1)]
    return [claim.text, recipe, *comparison_cells(c, claim.higher)]


def _gap_rows(rows: Sequence[Mapping[str, Any]], recipe: str, dg: Row) -> list[list[str]]:
    """The Closed Gap goals and UDGA against Adapter, on the DG base the source val chose (``dg``'s adaptation rows;
    none when another base was chosen)."""
    udga, adapter = UDGA.label(dg.label), ADAPTER.label(dg.label)
    if not any(r["row"] == udga for r in rows):
        return []
    out = []
    gap = gap_comparison(rows, udga, DT.label, ORACLE.label)
    for goal in GAP_GOALS:
        claim = f"UDGA 5 % on that DG closes >= {goal:g} % of the gap (Closed Gap, %)"
        if gap is None or gap.two_level is None:
            out.append([claim, recipe, "not run" if gap is None else "no paired draws", *["-"] * (len(HEAD) - 1)])
            continue
        n = len(gap.seeds)
        out.append([claim, recipe, *comparison_cells(gap, True, 1, goal_word(gap.two_level, goal, n),
                                                     goal_word(gap.scene, goal, n, OLD_MIN_SEEDS))])
    c = compare(rows, udga, adapter, "nds_star", "target")
    out.append(["UDGA 5 % beats Adapter 5 % on that DG (target NDS*)", recipe, *equal_steps_cells(c, True)])
    return out


def equal_steps_cells(c: Optional[Comparison], higher: bool) -> list[str]:
    """The :data:`HEAD` cells of a comparison of two rows that must have trained equal steps: refused (the first
    cell says why) when they did not or their steps are unknown."""
    if c is None:
        return ["not run", *["-"] * (len(HEAD) - 1)]
    if c.steps[0] is None or c.steps[0] != c.steps[1]:
        return [f"refused: steps differ ({_steps(c.steps)})", *["-"] * (len(HEAD) - 1)]
    return comparison_cells(c, higher)


def claim_rows(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """The claims table of one released file: per claim, per recipe column it applies to (the recipes the file
    trained), the cells of :data:`HEAD`; then the adaptation claims on the chosen base."""
    present = {r["row"] for r in rows}
    recipes = [(col, dg) for col, dg in RECIPES if dg.label in present]
    body = [_claim_row(rows, claim, col, dg) for claim in CLAIMS for col, dg in recipes
            if claim.recipes is None or col in claim.recipes]
    best = best_dg(rows)
    if best is not None:
        body.append(_claim_row(rows, BEST_CLAIM, f"best DG: {best.label}", best))
    for col, dg in recipes:
        body += _gap_rows(rows, col, dg)
    if best is not None and best not in [dg for _, dg in recipes]:  # the adaptation on the best DG base
        body += _gap_rows(rows, f"best DG: {best.label}", best)
    return body


BEST_CLAIM = Claim("the best DG (chosen on the source val) beats the strongest DT at equal steps (target NDS*)",
                   (DT_FOCAL_SCALED, DT_FOCAL_SCALED_LONG))


def best_dg(rows: Sequence[Mapping[str, Any]]) -> Optional[Row]:
    """The DG row of :data:`DG_CANDIDATES` with the highest mean source-val NDS* over the released recipe's seeds,
    among the candidates trained for all of them (the earlier on a tie); None without the released recipe or another
    candidate. The stage adapts the same row (:func:`udga.experiments.released.best_base`); no target value is read."""
    seeds_of = {r.label: {x.get("seed") for x in rows if x["row"] == r.label} for r in DG_CANDIDATES}
    seeds = seeds_of[DG_RELEASED.label]
    present = [r for r in DG_CANDIDATES if seeds and seeds <= seeds_of[r.label]]
    if len(present) < 2:
        return None
    score = {r.label: sum(float(x["source"]["nds_star"]) for x in rows if x["row"] == r.label and x.get("seed") in seeds)
             for r in present}
    return max(present, key=lambda r: score[r.label])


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
    """Per lever of :data:`LEVERS` whose rows both have records, per :data:`LEVER_METRICS`: the cells of (with −
    without) ("reproduced": the lever helps); refused when the two rows trained different steps."""
    present = {r["row"] for r in rows}
    out = []
    for lever, with_, without in LEVERS:
        if with_.label not in present or without.label not in present:
            continue
        out += [[lever, name, *equal_steps_cells(compare(rows, with_.label, without.label, metric, domain), higher)]
                for name, metric, domain, higher in LEVER_METRICS]
    return out


def _core(word: str) -> str:
    """A verdict without its seeds and its "indication" prefix."""
    return word.split(" (")[0].removeprefix("indication: ")


def changed_verdicts(body: Sequence[Sequence[str]]) -> list[str]:
    """The rows of a claims or levers table whose two-level verdict differs from the old rule's (read without the
    "indication" prefix): "claim (recipe): old -> new"."""
    return [f"{cells[0]} ({cells[1]}): {cells[-1]} -> {cells[3]}" for cells in body
            if cells[-1] not in ("-", "") and _core(cells[-1]) != _core(cells[3])]


PROTOCOL = (
    "Made from the `released` stage's files (`python tools/reproduce.py released --seeds 0 1 2 3 4`). Each row compares "
    "a recipe's DG row with a reference row, over the seeds both have, at equal optimizer steps: of the claim's "
    "reference rows, the one trained as many steps as the DG row (the released recipe's yaw copies double an epoch, "
    "so its 1440 steps meet DT trained 20 epochs). A claim without a reference at equal steps is refused; the "
    "`budget:` claims compare different steps on purpose. Columns:\n\n"
    "- **verdict**: from the two-level paired 95 % interval. Each bootstrap draw resamples the seeds with replacement, "
    "then uses each drawn seed's own scene resample (paired across rows). Reproduced: the interval excludes the "
    f"reverse ordering; reversed: it excludes the claimed one. Fewer than {MIN_SEEDS} seeds give an indication only. "
    "A percentile bootstrap over n seeds shrinks their spread by sqrt((n - 1) / n) and has few distinct resamples at "
    "small n, so with 3 to 5 seeds the interval is narrower than a t-interval: read a verdict whose seeds disagree "
    "(the per-seed column) as weaker.\n"
    "- **seed t 95 %**: the Student-t interval of the per-seed values' mean, for reference (wider at few seeds).\n"
    "- **mean ± sd**: the difference of the seed means, and the sd of the per-seed differences.\n"
    "- **scene-only 95 %**: the old rule's interval (the seeds fixed, their scenes pooled). It does not hold the "
    "seed-to-seed spread.\n"
    f"- **old rule**: the scene-only verdict ({OLD_MIN_SEEDS} seeds; \"2 of 3 agree\" where a seed contradicts it).\n"
    "- The Closed Gap rows read UDGA 5 % on the DG base that the source val split chose (the other bases are not "
    "adapted); their values are % of the gap, and their mean is the gap of the seed-mean NDS*.\n")


def _task_section(t: Mapping[str, Any]) -> list[str]:
    rows, task = t["rows"], t.get("task", t["table"])
    tag = t["table"].removeprefix(f"released_{task}").lstrip("_")
    parts = [f"### {task}" + (f" (the second machine's rows, {tag}: they pair only with each other)" if tag else "") + "\n"]
    for title, first, body in (("claim", "recipe", claim_rows(rows)), ("lever", "metric", lever_rows(rows))):
        if not body:
            continue
        if title == "lever":
            parts.append("Each lever on its own (the row with it minus the row without it, at equal steps; reproduced: "
                         "the lever helps):\n")
        parts.append(markdown_table([title, first, *HEAD], body) + "\n")
        changed = changed_verdicts(body)
        parts.append(f"Verdicts that the two-level rule changes ({title}s):" + (
            " none.\n" if not changed else "\n\n" + "\n".join(f"- {c}" for c in changed) + "\n"))
    curve = schedule_markdown(t)
    if curve:
        parts.append(curve)
    ratios = ratio_goal_rows(rows)
    if ratios:
        parts.append(f"Depth scale across the rigs (goal: every camera's target / source median depth ratio within "
                     f"{RATIO_GOAL:.0%} of 1):\n")
        parts.append(markdown_table(["row", "cameras' range", f"within {RATIO_GOAL:.0%}", "seeds"], ratios) + "\n")
    return parts


def claims_markdown(tables: Sequence[Mapping[str, Any]]) -> str:
    """The claims section of docs/results.md: per ``released_<task>`` file its claims, levers and depth-ratio goal
    ("" when there is none)."""
    released = [t for t in tables if t["table"].startswith("released_")]
    if not released:
        return ""
    parts = ["## The paper's claims in three recipes: paper text, released code, paper text + truth-minimal L_ov\n", PROTOCOL]
    for t in released:
        parts += _task_section(t)
    return "\n".join(parts) + "\n"
