"""The ``released`` stage: the authors' released recipe (github SAITPublic/UDGA, branch master) beside the paper's
text on the synthetic tasks, every seed, then few-label adaptation on the DG recipe the source val split chooses.

Its order on each task:

1. :func:`released_weight`: the released recipe's one free weight, λ_ov of the logits form, chosen on the **source**
   val split among :data:`RELSELECT` (first seed; ``relselect_<task>.json``);
2. the rows of every seed: DT, Oracle, DG (paper text), DG with the robust L_ov, DG (released recipe) at the chosen
   λ_ov;
3. :func:`source_choice` among :func:`dg_candidates` (source val NDS* over the seeds), then UDGA 5 % and
   Adapter 5 % on the chosen base;
4. the remaining rows of :data:`udga.results.rows.RELEASED` for every seed: DT at the released recipe's number of
   steps, DT + focal depth (and with the scaled camera vector, also at those steps), the released recipe with each of
   its levers removed. They come last because the goals (DG beats DT, UDGA's Closed Gap) need only the rows before
   them.

The rows themselves (run folder, label, config, overrides) are :mod:`udga.results.rows`, which the claims read too.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from udga.engine.schema import load_config
from udga.experiments.plan import Plan
from udga.experiments.steps import StepError, wall
from udga.results.claims import best_dg
from udga.results.files import add_run
from udga.results.rows import (ADAPT_ROWS, BEST_ADAPT_ROWS, DG_CANDIDATES, DG_OV_TRUTH, DG_PAPER, DG_RELEASED, DG_ROBUST, DT_FOCAL_SCALED_LONG,
                               GEOMETRY_SCREEN, PAPER_TEXT_ROWS, RELEASED, ROWS, AdaptRow, Row)
from udga.results.store import read_results_file

__all__ = ["RELSELECT", "best_base", "chosen_weight", "committed_choice", "dg_candidates", "median_source_seed", "ours_choices",
           "recorded_choice", "released_weight", "source_choice", "released_stage"]

SELECTION_SEED = 0  # ours' maps and L_ov form are chosen on this seed's source val, whatever --seeds a run names
RELSELECT = (1.0, 0.2, 5.0)  # λ_ov of the released recipe's logits L_ov: the released ssl_weight first (it wins ties)


def _candidate(folder: str, weight: float) -> Row:
    """The row of :func:`dg_candidates` trained in run folder ``folder``."""
    return next(r for r in (DG_PAPER, DG_ROBUST, DG_RELEASED) if r.run_folder(weight) == folder)


def best_base(plan: Plan, task: str) -> Row:
    """The DG row that the few-label adaptation on the best base adapts: :func:`udga.results.claims.best_dg` of
    ``released_<task>[_<tag>].json`` (the claims read the same choice; the target val is never read).

    Raises:
        StepError: the file holds the released recipe and no other DG candidate on its seeds.
    """
    file = _file(plan, "released", task)
    best = best_dg(read_results_file(file)["rows"] if file.is_file() else [])
    if best is None:
        raise StepError(f"released {task}: {file} holds no DG row of {[r.folder for r in DG_CANDIDATES]} beside the "
                        "released recipe on all of its seeds; train them first", 2)
    plan.steps.say(f"released {task}: the best DG base on the source val: {best.label}")
    return best


def dg_candidates(weight: float) -> tuple[tuple[str, str], ...]:
    """(run folder, row) of the DG recipes the source val split chooses among for UDGA / Adapter 5 %: the paper
    text's, the robust L_ov's and the released recipe's at λ_ov ``weight``."""
    return tuple((r.run_folder(weight), r.label) for r in (DG_PAPER, DG_ROBUST, DG_RELEASED))


def _source_nds(run: Path) -> float:
    return float(json.loads((run / "metrics_source.json").read_text())["nds_star"])


def _focal_overrides(task: str) -> list[str]:
    """The model overrides that make a config's model the released recipe's (focal depth and its constant), read
    from ``configs/synthetic/<task>_dg_official.yaml``."""
    c = load_config(f"configs/synthetic/{task}_dg_official.yaml", []).model.depth_focal_constant
    return ["model.depth_normalization=focal", f"model.depth_focal_constant={c:g}"]


def _selection_row(weight: float) -> str:
    """The row of ``relselect_<task>.json`` that holds the candidate λ_ov ``weight``."""
    return f"λ_ov {weight:g}" + (" (released ssl_weight)" if weight == RELSELECT[0] else "")


def chosen_weight(plan: Plan, task: str) -> float | None:
    """The λ_ov that :func:`released_weight` chose on ``task`` (the highest source-val NDS* of the first seed; ties go
    to the earlier of :data:`RELSELECT`), read from its finished runs or, where those are absent (a fresh clone, or
    ``--seeds`` without the selection's seed), from the selection's rows in ``relselect_<task>[_<tag>].json`` (the
    untagged file when a tag has none); None while a candidate is missing from both. Trains nothing."""
    runs = {w: plan.work_of(task, plan.first) / DG_RELEASED.run_folder(w) for w in RELSELECT}
    if all((run / "metrics_source.json").is_file() for run in runs.values()):
        scores = {w: _source_nds(run) for w, run in runs.items()}
    else:
        file = _file(plan, "relselect", task)
        file = file if file.is_file() else plan.out / f"relselect_{task}.json"  # a tag without its own selection
        rows = read_results_file(file)["rows"] if file.is_file() else []
        seed = min((r["seed"] for r in rows), default=None)  # the seed the selection ran on (the first of its stage)
        found = {r["row"]: float(r["source"]["nds_star"]) for r in rows if r["seed"] == seed}
        if not all(_selection_row(w) in found for w in RELSELECT):
            return None
        scores = {w: found[_selection_row(w)] for w in RELSELECT}
    return max(scores, key=scores.get)


def released_weight(plan: Plan, task: str) -> float:
    """λ_ov of the released recipe on ``task``: each of :data:`RELSELECT` trained for the first seed into
    ``<work>/dg_official_ov<λ>`` (the seed's "DG (released recipe)" run when chosen) and added to
    ``relselect_<task>.json``; the highest source-val NDS* wins. The target val is never read."""
    s, seed = plan.steps, plan.first
    file = _file(plan, "relselect", task)
    table = dict(kind="selection", task=task,
                 title=f"The released recipe's λ_ov: synthetic {task.replace('2', ' -> ', 1)}, chosen on the source val split",
                 note="Candidates are ranked by the source columns (val split of the training rig); the target columns "
                      f"are reported, never used to choose. configs/synthetic/{task}_dg_official.yaml with "
                      "loss.overlap_weight=<λ>, first seed.")
    scores = {}
    for weight in RELSELECT:
        run = plan.work_of(task, seed) / DG_RELEASED.run_folder(weight)
        s.train_unless_finished(run, f"configs/synthetic/{task}_dg_official.yaml", *s.roots(task), f"train.seed={seed}",
                                f"loss.overlap_weight={weight:g}", say=f"relselect {task}: λ_ov {weight:g}")
        _add(file, _selection_row(weight), run, table)
        scores[weight] = _source_nds(run)
    s.say(f"relselect {task}: source val NDS* per λ_ov {scores}")
    return chosen_weight(plan, task)


def source_choice(plan: Plan, task: str, weight: float) -> str:
    """The run folder of :func:`dg_candidates` with the highest source-val NDS* averaged over ``plan.seeds`` (the
    target val is never read)."""
    scores = {folder: sum(_source_nds(plan.work_of(task, s) / folder) for s in plan.seeds) / len(plan.seeds)
              for folder, _ in dg_candidates(weight)}
    plan.steps.say(f"released {task}: source val NDS* of the DG recipes {scores}")
    return max(scores, key=scores.get)


def _recorded_source(file: Path, labels: Sequence[str]) -> dict[str, dict[int, float]]:
    """label -> seed -> source-val NDS* of each row of ``labels`` in the results file ``file`` (empty when absent)."""
    rows = read_results_file(file)["rows"] if file.is_file() else []
    return {label: {r["seed"]: float(r["source"]["nds_star"]) for r in rows if r["row"] == label} for label in labels}


def median_source_seed(plan: Plan, task: str, label: str) -> int | None:
    """The seed of ``plan.seeds`` whose source-val NDS* of row ``label`` in ``released_<task>[_<tag>].json`` is the
    median of theirs (of an even count the lower middle one; equal values order by seed): a typical run, picked
    without the target val. None while a seed's row is missing."""
    got = _recorded_source(_file(plan, "released", task), [label])[label]
    if not plan.seeds or any(s not in got for s in plan.seeds):
        return None
    order = sorted(plan.seeds, key=lambda s: (got[s], s))
    return order[(len(order) - 1) // 2]


def recorded_choice(plan: Plan, task: str, weight: float) -> str | None:
    """The row label among :func:`dg_candidates` with the highest mean source-val NDS* over its recorded seeds, read
    from the first of ``released_<task>_<tag>.json`` and ``released_<task>.json`` that holds every candidate (a tag
    that did not train them all takes the untagged study's choice, as :func:`chosen_weight` does); None when neither
    file does. The target val is never read."""
    for file in dict.fromkeys((_file(plan, "released", task), plan.out / f"released_{task}.json")):
        got = _recorded_source(file, [label for _, label in dg_candidates(weight)])
        if all(got.values()):
            return max(got, key=lambda label: sum(got[label].values()) / len(got[label]))
    return None


def ours_choices(plan: Plan, task: str, weight: float) -> list[str] | None:
    """The overrides that ours (:data:`udga.results.rows.OURS`) takes from the source val split, read from the
    :data:`SELECTION_SEED` rows of ``released_<task>[_<tag>].json`` (so every seed of ours trains the same recipe): the geometry maps of the best source-val NDS* among the strongest
    DT at the released recipe's steps and each row of :data:`GEOMETRY_SCREEN` (ties: fewer maps, the earlier row), and
    the L_ov form (the truth-minimal one's overrides when its source NDS* beats the released recipe's, else the logits
    form at λ_ov ``weight``). None while one of those rows is missing. The target val is never read."""
    file = _file(plan, "released", task)
    rows = read_results_file(file)["rows"] if file.is_file() else []
    src = {r["row"]: float(r["source"]["nds_star"]) for r in rows if r.get("seed") == SELECTION_SEED}
    maps_rows, ov_rows = (DT_FOCAL_SCALED_LONG, *GEOMETRY_SCREEN), (DG_RELEASED, DG_OV_TRUTH)
    if any(r.label not in src for r in (*maps_rows, *ov_rows)):
        return None
    best = max(maps_rows, key=lambda r: src[r.label])  # max keeps the first of equals
    maps = [o for o in best.overrides if o.startswith("model.depthnet.geometry_maps=")]
    truth = src[DG_OV_TRUTH.label] > src[DG_RELEASED.label]
    return [*maps, *(DG_OV_TRUTH.overrides if truth else (f"loss.overlap_weight={weight:g}",))]


def _choices(plan: Plan, task: str, row: Row, weight: float) -> list[str]:
    """What a :attr:`Row.stage_chosen` row appends (:func:`ours_choices`); [] for another row.

    Raises:
        StepError: the source val has not chosen yet (a candidate row of the first seed is missing).
    """
    if not row.stage_chosen:
        return []
    chosen = ours_choices(plan, task, weight)
    if chosen is None:
        raise StepError(f"released {task}: '{row.label}' needs seed {SELECTION_SEED}'s rows of the strongest DT, each geometry "
                        f"map and the truth-minimal L_ov first (--rows dt_focal_scaled_long,dt_maps_*,dg_official_ovtruth)", 2)
    return chosen


def _file(plan: Plan, stem: str, task: str) -> Path:
    """The stage's results file ``<stem>_<task>[_<tag>].json`` in ``plan.out``."""
    return plan.out / f"{stem}_{task}{'_' + plan.tag if plan.tag else ''}.json"


def _add(file: Path, label: str, run: Path, table: dict, no_adapters: Path | None = None) -> None:
    """Add the finished ``run`` as row ``label`` of ``file``, with its wall time; the table fields ``table`` are
    written only when ``file`` is new (its first row)."""
    add_run(file, label, run, wall=wall(run), no_adapters=no_adapters, **({} if file.is_file() else table))


def _table(plan: Plan, task: str, weight: float) -> dict:
    """The table fields of ``released_<task>[_<tag>].json``."""
    machine = f", a second machine ({plan.tag}): its seeds pair only with its own rows" if plan.tag else ""
    return dict(kind="main", task=task,
                title=f"The released recipe beside the paper's text: synthetic {task.replace('2', ' -> ', 1)} (cpu_tiny, CPU{machine})",
                note="DG is the paper text (L_ov + L_p + ext aug, no LiDAR depth); 'DG (released recipe)' is "
                     f"configs/synthetic/{task}_dg_official.yaml (L_d + the logits L_ov, λ_p 0, focal depth, yaw copies, "
                     f"the augmented camera frame; docs/differences.md) at λ_ov {weight:g}, chosen on the source val split "
                     f"(relselect_{task}); each 'without' row removes one lever. UDGA / Adapter 5 % adapt the DG recipe "
                     "with the best source-val NDS* over the seeds (named in the row). All rows of a seed trained on one "
                     "machine (paired intervals); depth ratios: per camera, median predicted / LiDAR depth.")


def released_stage(plan: Plan) -> None:
    """The module's stage: on every task λ_ov chosen on the source val, the rows of every seed, then UDGA 5 % and
    Adapter 5 % on the DG recipe the source val chooses (``plan.rows`` given: :func:`_wanted_rows` only)."""
    if plan.rows != "all":
        return _wanted_rows(plan)
    for task in plan.tasks:
        file, focal, weight = _file(plan, "released", task), _focal_overrides(task), released_weight(plan, task)
        table = _table(plan, task, weight)
        _train_rows(plan, task, file, [*PAPER_TEXT_ROWS, RELEASED[0]], focal, weight, table)
        chosen = _candidate(source_choice(plan, task, weight), weight)
        _adapt_rows(plan, task, file, focal, weight, chosen, tuple(ADAPT_ROWS.values()), table)
        _train_rows(plan, task, file, RELEASED[1:], focal, weight, table)


def _wanted_rows(plan: Plan) -> None:
    """``--rows`` given as a comma list of run folders of :data:`PAPER_TEXT_ROWS` and :data:`RELEASED`
    (``dt,dg_official,dt_focal``) and of :data:`ADAPT_ROWS` (``udga_5pct``, ``adapter_5pct``): only those rows, in
    the order given, for every seed and task, at the λ_ov that :func:`chosen_weight` reads (from the selection's runs
    or its committed rows). Nothing else is trained, so a fresh clone (or a second machine, with ``plan.tag``) adds
    rows without retraining the table; a name that is not one of them is refused. The adaptation rows adapt the base
    that :func:`committed_choice` reads (the source val's choice of the full stage), whose run must be there."""
    names = plan.rows.split(",")
    unknown = [f for f in names if f not in ROWS and f not in ADAPT_ROWS and f not in BEST_ADAPT_ROWS]
    if unknown:
        raise StepError(f"released: --rows names no row of the stage: {unknown} (its run folders: "
                        f"{[*ROWS, *ADAPT_ROWS, *BEST_ADAPT_ROWS]})", 2)
    for task in plan.tasks:
        weight = chosen_weight(plan, task)
        if weight is None:
            raise StepError(f"released {task}: λ_ov has not been chosen (neither the first seed's selection runs nor "
                            f"{plan.out / f'relselect_{task}.json'} hold every candidate); run the stage without --rows", 2)
        file, focal = _file(plan, "released", task), _focal_overrides(task)
        table = _table(plan, task, weight)
        for name in names:  # in the order given
            if name in ADAPT_ROWS:
                base = _candidate(committed_choice(plan, task, weight), weight)
                _adapt_rows(plan, task, file, focal, weight, base, (ADAPT_ROWS[name],), table)
            elif name in BEST_ADAPT_ROWS:
                _adapt_rows(plan, task, file, focal, weight, best_base(plan, task), (BEST_ADAPT_ROWS[name],), table)
            else:
                _train_rows(plan, task, file, [ROWS[name]], focal, weight, table)


def committed_choice(plan: Plan, task: str, weight: float) -> str:
    """The run folder of the DG recipe that the full stage's source val chose for the adaptation rows, read from the
    adaptation rows of ``released_<task>.json`` (``UDGA 5% on <row>``; the untagged file: a second machine that
    trained only some candidates cannot repeat the choice).

    Raises:
        StepError: the file holds no adaptation row (run the full stage first).
    """
    file = plan.out / f"released_{task}.json"
    rows = read_results_file(file)["rows"] if file.is_file() else []
    prefixes = tuple(a.label("") for a in ADAPT_ROWS.values())
    labels = {r["row"].split(" on ", 1)[1] for r in rows if r["row"].startswith(prefixes)}
    folders = [folder for folder, label in dg_candidates(weight) if label in labels]
    if len(folders) != 1:
        raise StepError(f"released {task}: {file} names {'no' if not folders else 'more than one'} DG recipe that the "
                        "source val chose for UDGA / Adapter 5 %; run the stage without --rows first", 2)
    return folders[0]


def _train_rows(plan: Plan, task: str, file: Path, rows: Sequence[Row], focal: Sequence[str], weight: float,
                table: dict) -> None:
    """Train (unless finished) and add to ``file`` every seed of ``rows``; ``focal``: the task's focal depth
    overrides; ``weight``: the chosen λ_ov; ``table``: the file's fields (written when it is new)."""
    s = plan.steps
    for row in rows:
        for seed in plan.seeds:
            run = plan.work_of(task, seed) / row.run_folder(weight)
            over = row.resolved_overrides(focal, weight, _choices(plan, task, row, weight))
            s.train_unless_finished(run, f"configs/synthetic/{task}_{row.config}.yaml", *s.roots(task), f"train.seed={seed}",
                                    *over, say=f"released {task} seed {seed}: {row.label}")
            _add(file, row.label, run, table)


def _base_model(plan: Plan, task: str, base: Row, focal: Sequence[str], weight: float) -> list[str]:
    """The model overrides that make an adaptation config's model the base row's: for a row of the released
    recipe's config its focal depth and augmented camera frame (methods/dg_official.yaml), then the row's own
    ``model.*`` overrides (the scaled camera vector, ours' maps)."""
    own = [o for o in base.resolved_overrides(focal, weight, _choices(plan, task, base, weight)) if o.startswith("model.")]
    recipe = [*focal, "model.depthnet.camera_frame=augmented"] if base.config == DG_RELEASED.config else []
    return [*recipe, *own]


def _adapt_rows(plan: Plan, task: str, file: Path, focal: Sequence[str], weight: float, base: Row,
                methods: Sequence[AdaptRow], table: dict) -> None:
    """``methods`` of every seed on the DG row ``base`` (the adaptation configs with its model,
    :func:`_base_model`), added to ``file`` as :func:`_train_rows`."""
    s = plan.steps
    folder, model = base.run_folder(weight), _base_model(plan, task, base, focal, weight)
    for seed in plan.seeds:
        work = plan.work_of(task, seed)
        for a in methods:
            run = work / f"{a.method}_{a.split}_on_{folder}"
            noad = s.adapt_unless_finished(run, f"configs/synthetic/{task}_{a.method}.yaml", a.split, work / folder / "latest.pt",
                                           *s.roots(task), *s.extra, *model, *a.overrides, f"train.seed={seed}",
                                           say=f"released {task} seed {seed}: {a.label(base.label)}")
            _add(file, a.label(base.label), run, table, no_adapters=noad)
