"""The paper's tables on the synthetic world, as named stages (``python tools/reproduce.py STAGE ...``,
``bash scripts/reproduce_synthetic.sh``). Each stage trains what is missing (a finished run is
reused, a stopped one resumes) and adds its rows to ``<out>/<table>.json``:

- ``main``: the main tables (Direct Transfer, Oracle, DG, UDGA 5 % and the "+ recal" rows for every
  seed; UDGA 1/10 %, Full FT 5 %, Adapter 1/5 %, SSF 1/5 % for the first seed);
- ``carla``: one model trained on ``nusc`` evaluated on the four CARLA-style rigs;
- ``ablation``: L_d; L_d + L_ov + L_p; L_ov; L_ov + L_p; + ext aug, every seed;
- ``budget``: DT, DG and L_ov at multiples of the main table's training frames, every seed;
- ``camnorm``: DT, DG and UDGA 5 % with the scaled camera vector;
- ``ship``: lyft2nusc runs released for the quickstart (:func:`ship_stage`);
- ``render``: docs/results.md and its figures;
- ``resolution``, ``orientation``, ``dgselect``, ``bfselect``, ``bevformer`` (not in the default stages): :mod:`udga.experiments.studies`.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable, Sequence

from udga.experiments.plan import CMD, Plan
from udga.experiments.quickstart import four_runs
from udga.experiments.released import best_base, chosen_weight, median_source_seed, recorded_choice
from udga.experiments.rigmatrix import rigmatrix_stage
from udga.experiments.steps import RIGS_OF, StepError, finished, wall
from udga.experiments.studies import STUDIES
from udga.results.files import add_pending, add_run, render_results
from udga.results.rows import DG_RELEASED, OURS
from udga.engine.checkpoint import CheckpointError
from udga.engine.workdir import read_status
from udga.results.release import export_release, read_manifest, verify_release

__all__ = ["DEFAULT_STAGES", "ALL_STAGES", "STAGES", "run_stages"]

DEFAULT_STAGES = ("main", "carla", "ablation", "budget", "camnorm", "ship", "render")
MAIN_ROWS = ("Direct Transfer", "Oracle", "DG", "UDGA 1%", "UDGA 5%", "UDGA 10%", "Full FT 5%", "Adapter 1%",
             "Adapter 5%", "SSF 1%", "SSF 5%")
FIRST_SEED_ROWS = (  # row, method config, split, overrides: the main table's rows of the first seed only
    ("Full FT 5%", "fullft", "5pct", ()), ("UDGA 1%", "udga", "1pct", ("data.batch_size=1",)),  # 1 % of 144 frames: 1
    ("SSF 5%", "ssf", "5pct", ()), ("Adapter 5%", "adapter", "5pct", ()), ("UDGA 10%", "udga", "10pct", ()),
    ("Adapter 1%", "adapter", "1pct", ("data.batch_size=1",)), ("SSF 1%", "ssf", "1pct", ("data.batch_size=1",)),
)
ABLATION = (("dt", "L_d"), ("dg_dovp", "L_d + L_ov + L_p"), ("dg_ov", "L_ov"), ("dg_ovp", "L_ov + L_p"),
            ("dg", "L_ov + L_p + ext aug"))
BUDGET_SERIES = (("dt", "DT (L_d)"), ("dg", "DG (L_ov + L_p + ext aug)"), ("dg_ov", "L_ov"))
WORLD_RIGS = ("lyft", "nusc", "nusc_height", "nusc_pitch", "nusc_all")
CARLA_RIGS = ("nusc", "nusc_pitch", "nusc_height", "nusc_all")


def adapt_row(plan: Plan, task: str, work: Path, method: str, split: str, row: str, *overrides: str,
              base: str = "dg", tag: str = "", file: Path | None = None) -> None:
    """One few-label adaptation of ``work/<base>`` with ``configs/synthetic/<task>_<method>.yaml``
    into ``work/<method><tag>_<split>``, its ``--no-adapters`` source evaluation, and its row."""
    s = plan.steps
    cfg, ckpt, run = f"configs/synthetic/{task}_{method}.yaml", work / base / "latest.pt", work / f"{method}{tag}_{split}"
    noad = s.adapt_unless_finished(run, cfg, split, ckpt, *s.roots(task), *s.extra, *overrides, say=f"{task}: {row}")
    add_run(file or plan.out / f"main_{task}.json", row, run, wall=wall(run), no_adapters=noad)


def recal_rows(plan: Plan, task: str, work: Path, file: Path, seed: int) -> None:
    """"DT + recal" (zero labels: the DT base's BatchNorm statistics on unlabelled target frames) and
    "UDGA 5% + recal" (beyond the paper, AdaBN)."""
    s, cfg, run = plan.steps, f"configs/synthetic/{task}_dt.yaml", work / "dt_recal"
    s.recalibrated_eval(run, cfg, work / "dt" / "latest.pt", plan.recal_frames, *s.roots(task), *s.extra, say=f"{task}: DT + recal")
    add_run(file, "DT + recal", work / "dt", metrics=run, wall=wall(work / "dt"))
    adapt_row(plan, task, work, "udga", "5pct", "UDGA 5% + recal", f"adapters.recalibrate_frames={plan.recal_frames}",
              f"train.seed={seed}", tag="_recal", file=file)


def main_stage(plan: Plan) -> None:
    """The main tables of every task in ``plan.tasks``."""
    s = plan.steps
    for task in plan.tasks:
        src, tgt = RIGS_OF[task]
        file, title = plan.out / f"main_{task}.json", f"Main table: synthetic {src} -> {tgt} (cpu_tiny, CPU)"
        for row in MAIN_ROWS:
            add_pending(file, row, f"TASKS={task} STAGES=main {CMD}")
        for seed in plan.seeds:
            work = plan.work_of(task, seed)
            s.say(f"{task} seed {seed}: DT, Oracle, DG, UDGA 5 % (the quickstart's four runs) in {work}")
            four_runs(s.with_extra(f"train.seed={seed}"), task, work)
            add_run(file, "Direct Transfer", work / "dt", wall=wall(work / "dt"), kind="main", task=task, title=title)
            for row, name in (("Oracle", "oracle"), ("DG", "dg")):
                add_run(file, row, work / name, wall=wall(work / name))
            add_run(file, "UDGA 5%", work / "udga_5pct", wall=wall(work / "udga_5pct"),
                    no_adapters=work / "udga_5pct" / "eval_val_no_adapters")
            recal_rows(plan, task, work, file, seed)
            if seed != plan.first:
                continue
            for row, method, split, overrides in FIRST_SEED_ROWS:
                if plan.want(row):
                    adapt_row(plan, task, work, method, split, row, *overrides)


def carla_stage(plan: Plan) -> None:
    """One model trained on nusc (the lyft2nusc Oracle: the DT recipe on nusc's train split) on the four CARLA-style rigs."""
    s, work, cfg = plan.steps, plan.work_of("lyft2nusc", plan.first), "configs/synthetic/lyft2nusc_oracle.yaml"
    lyft = f"data.source.root={s.data / 'lyft'}"
    s.train_unless_finished(work / "oracle", cfg, lyft, f"data.target.root={s.data / 'nusc'}", f"train.seed={plan.first}",
                            say="carla: training the nusc model")
    meta = dict(kind="carla", task="nusc", title="CARLA-style study: one model trained on synthetic nusc (DT recipe with L_d; the lyft2nusc Oracle run), evaluated on each rig")
    for rig in CARLA_RIGS:
        run = work / "oracle" / f"carla_{rig}"
        if not (run / "metrics_target.json").is_file():
            s.say(f"carla: evaluating on {rig}")
            s.tool("eval", "--config", cfg, "--checkpoint", str(work / "oracle" / "latest.pt"), "--domains", "target",
                   "--out-dir", str(run), lyft, f"data.target.root={s.data / rig}", *s.extra, quiet=True)
        add_run(plan.out / "carla_nusc.json", rig, work / "oracle", metrics=run, domains=("target",),
                wall=wall(work / "oracle"), **meta)
        meta = {}


def ablation_stage(plan: Plan) -> None:
    """Tab. "ab_depth" on lyft2nusc, every seed (rows L_d and "+ ext aug" are the main table's DT and DG runs)."""
    s, file = plan.steps, plan.out / "ablation_lyft2nusc.json"
    meta = dict(kind="ablation", task="lyft2nusc", title="DG ablation: synthetic lyft -> nusc")
    for seed in plan.seeds:
        work = plan.work_of("lyft2nusc", seed)
        for name, row in ABLATION:
            s.train_unless_finished(work / name, f"configs/synthetic/lyft2nusc_{name}.yaml", *s.roots("lyft2nusc"), f"train.seed={seed}",
                                    say=f"ablation seed {seed}: {row}")
            add_run(file, row, work / name, wall=wall(work / name), **meta)
            meta = {}


def budget_stage(plan: Plan) -> None:
    """DT, DG and L_ov at ``plan.budgets`` x the main table's training frames, every seed: the same schedule
    (train.epochs), more generated train scenes (``tools/make_synthetic.py --extra-train-scenes``), the same val frames."""
    s, file, first = plan.steps, plan.out / "budget_lyft2nusc.json", True
    for mult in plan.budgets:
        data = s.data if mult == 1 else s.data.parent / f"{s.data.name}_b{mult}"
        if mult != 1:
            s.world("lyft", data, options=("--extra-train-scenes", str((mult - 1) * plan.train_scenes)))
        for seed in plan.seeds:
            work = plan.work_of("lyft2nusc", seed) if mult == 1 else plan.works / f"budget{mult}x_seed{seed}"
            for name, series in BUDGET_SERIES:
                if name not in plan.budget_runs:
                    continue
                run = work / name
                s.train_unless_finished(run, f"configs/synthetic/lyft2nusc_{name}.yaml", f"data.source.root={data / 'lyft'}",
                                        f"data.target.root={s.data / 'nusc'}", f"train.seed={seed}", say=f"budget {mult}x seed {seed}: {series}")
                meta = {} if not first else dict(
                    kind="budget", task="lyft2nusc", title="Budget curve: synthetic lyft -> nusc, training frames x 1, 2, 4 (cpu_tiny, CPU)",
                    note="Budget = training frames x epochs, as a multiple of the main table's (144 lyft train frames x 10 epochs): the same configs and schedule on worlds with more train scenes (python tools/make_synthetic.py --preset demo --rigs lyft --extra-train-scenes N), scored on the same val frames. Each point is the mean over its seeds; [lo, hi] is the 95 % scene-bootstrap interval.")
                add_run(file, f"{series} {mult}x", run, series=series, x=float(mult), wall=wall(run), **meta)
                first = False


def camnorm_stage(plan: Plan) -> None:
    """DT, DG and UDGA 5 % again with ``model.depthnet.camera_norm=scaled``, every task, first seed."""
    s, cam = plan.steps, "model.depthnet.camera_norm=scaled"
    for task in plan.tasks:
        work, file = plan.work_of(task, plan.first), plan.out / f"main_{task}_camscaled.json"
        src, tgt = RIGS_OF[task]
        for name in ("dt", "dg"):
            s.train_unless_finished(work / f"{name}_scaled", f"configs/synthetic/{task}_{name}.yaml", *s.roots(task),
                                    f"train.seed={plan.first}", cam, say=f"camnorm: {task} {name} with {cam}")
        add_run(file, "Direct Transfer", work / "dt_scaled", wall=wall(work / "dt_scaled"), kind="main", task=task,
                title=f"Main table with the scaled camera vector ({cam}): synthetic {src} -> {tgt} (cpu_tiny, CPU)",
                note=f"DT, DG and UDGA 5 % retrained with {cam} (unit-free input intrinsics, no BatchNorm statistics on the camera vector); the Oracle row is the main table's run (trained and evaluated on the target rig only).")
        add_run(file, "Oracle", work / "oracle", wall=wall(work / "oracle"))
        add_run(file, "DG", work / "dg_scaled", wall=wall(work / "dg_scaled"))
        adapt_row(plan, task, work, "udga", "5pct", "UDGA 5%", f"train.seed={plan.first}", cam, base="dg_scaled",
                  tag="_scaled", file=file)


def ship_stage(plan: Plan) -> None:
    """Release lyft2nusc runs for the quickstart: the Oracle and the paper text's DG of the first seed; DT and the
    released recipe's DG (``lyft2nusc_dg_official``, when the source val chose it among the DG recipes) of the seed
    whose source-val NDS* is the median of ``plan.seeds`` (:func:`median_source_seed`: a typical run, never picked
    on the target)."""
    s, task = plan.steps, "lyft2nusc"
    dt_seed = median_source_seed(plan, task, "Direct Transfer")
    for name, seed in (("dt", dt_seed), ("oracle", plan.first), ("dg", plan.first)):
        pick = "" if name != "dt" else f"; the median source-val NDS* of seeds {plan.seeds}"
        if seed is None:
            s.say(f"ship: released_{task}.json lacks a DT row of seeds {plan.seeds}; {task}_dt not shipped")
        else:
            _ship(plan, plan.work_of(task, seed) / name, f"{task}_{name}",
                  f"python tools/train.py configs/synthetic/{task}_{name}.yaml train.seed={seed} "
                  f"(via SEEDS={seed} TASKS={task} STAGES=main {CMD}{pick})")
    weight = chosen_weight(plan, task)
    seed = median_source_seed(plan, task, DG_RELEASED.label)
    if weight is None or seed is None:
        s.say(f"ship: the released stage has not trained the released recipe's DG of seeds {plan.seeds}; not shipped")
    elif recorded_choice(plan, task, weight) != DG_RELEASED.label:
        s.say("ship: the source val chose another DG recipe than the released one; lyft2nusc_dg_official not shipped")
    else:
        _ship(plan, plan.work_of(task, seed) / DG_RELEASED.run_folder(weight), f"{task}_dg_official",
              f"python tools/train.py configs/synthetic/{task}_dg_official.yaml train.seed={seed} "
              f"loss.overlap_weight={weight:g} (via SEEDS={' '.join(map(str, plan.seeds))} TASKS={task} "
              f"STAGES=released {CMD}; the median source-val NDS* of seeds {plan.seeds})")
    _ship_ours(plan, task)


def _ship_ours(plan: Plan, task: str) -> None:
    """Release ours (``<task>_dg_ours``, the quickstart's UDGA base) of the seed with the median source-val NDS*,
    when the source val chose it as the best DG among the released stage's DG rows (:func:`best_dg`)."""
    try:
        best = best_base(plan, task)
    except StepError as err:
        best = None
        plan.steps.say(str(err))
    seed = median_source_seed(plan, task, OURS.label)
    if best != OURS or seed is None:
        plan.steps.say(f"ship: the source val's best DG is {best.label if best else 'not known'}, not ours of seeds "
                       f"{plan.seeds}; {task}_dg_ours not shipped")
        return
    _ship(plan, plan.work_of(task, seed) / OURS.folder, f"{task}_dg_ours",
          f"python tools/train.py configs/synthetic/{task}_dg_ours.yaml train.seed={seed} (the released stage's row "
          f"dg_ours, via SEEDS={' '.join(map(str, plan.seeds))} TASKS={task} STAGES=released {CMD}; the median "
          f"source-val NDS* of seeds {plan.seeds})")


def _ship(plan: Plan, run: Path, name: str, command: str) -> None:
    """Release the finished ``run`` as ``name`` unless the release folder holds it already (same run and step, file
    verified): a re-export writes other bytes, so the shipped file, its SHA-256 and the golden test stay as they are.
    A run that is not finished is said and not shipped."""
    if not finished(run):
        plan.steps.say(f"ship: {run} is not a finished run; {name} not shipped")
        return
    folder = plan.out / "checkpoints"
    have = read_manifest(folder)["files"].get(name)
    if have and have.get("run") == str(run) and have.get("step") == (read_status(run) or {}).get("step"):
        try:
            verify_release(folder / have["file"])
            plan.steps.say(f"ship: {name} is released from {run} already (sha256 {have['sha256'][:12]}); kept")
            return
        except (FileNotFoundError, CheckpointError) as err:
            plan.steps.say(f"ship: {name} is exported again ({err})")
    entry = export_release(run, folder, name, command)
    plan.steps.say(f"released {plan.out / 'checkpoints' / entry['file']} ({entry['bytes'] / 1e6:.1f} MB, sha256 {entry['sha256']})")


def render_stage(plan: Plan) -> None:
    """The qualitative PNG (UDGA 5 % on the first target val frame), docs/results.md and its figures."""
    s, work = plan.steps, plan.work_of("lyft2nusc", plan.first)
    if (work / "udga_5pct" / "adapter.pt").is_file():
        s.say("qualitative PNG: UDGA 5 % on the first target val frame")
        s.tool("visualize", "--config", "configs/synthetic/lyft2nusc_udga.yaml", "--checkpoint", str(work / "udga_5pct" / "adapter.pt"),
               "--base", str(work / "dg" / "latest.pt"), "--domain", "target", "--index", "0", "--out", str(work / "vis"),
               "--no-glb", *s.roots("lyft2nusc"), quiet=True)
        plan.img.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(sorted((work / "vis").glob("*multiview*.png"))[0], plan.img / "qualitative_lyft2nusc_udga5.png")
    ok, message = render_results(plan.out, plan.md, plan.img)
    s.say(message)


STAGES: dict[str, Callable[[Plan], None]] = {
    "main": main_stage, "carla": carla_stage, "ablation": ablation_stage, "budget": budget_stage,
    "camnorm": camnorm_stage, "ship": ship_stage, "render": render_stage, "rigmatrix": rigmatrix_stage, **STUDIES,
}
ALL_STAGES = ("main", "carla", "ablation", "budget", "ovfix", "released", "zerolabel", "resolution", "camnorm", "orientation", "dgselect", "bfselect", "bevformer", "rigmatrix",
              "ship", "render")


def run_stages(plan: Plan, stages: Sequence[str]) -> None:
    """Generate the missing worlds, then run ``stages`` in the order of :data:`ALL_STAGES`."""
    unknown = sorted(set(stages) - set(ALL_STAGES))
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; the stages are {list(ALL_STAGES)}")
    plan.steps.say(f"generating the synthetic worlds ({plan.steps.preset} preset) that are missing")
    for rig in WORLD_RIGS:
        plan.steps.world(rig)
    plan.out.mkdir(parents=True, exist_ok=True)
    for name in ALL_STAGES:
        if name in stages:
            STAGES[name](plan)
    plan.steps.say("done")
