"""The ``rigmatrix`` stage: every trained model of the released stage evaluated on every rig, a train-rig x test-rig
matrix (PCCR's protocol), into ``rigmatrix[_<tag>].json``. Evaluation only: a model that is not trained is named
and left out (the released stage trains it).

The test rigs (:data:`MATRIX_RIGS`) are the synthetic tasks' rigs, Waymo's five cameras, and rigs derived from nusc
(``udga/data/synthetic/rig_files``): a low mount (-0.4 m), an SUV-like one (+0.9 m, 3 degrees down), the side
cameras turned 10 degrees outwards, and a four-camera subset. Each cell is the target NDS* of that rig's val split
and its per-camera median depth ratio (predicted / LiDAR), read against the model's own rig
(:mod:`udga.results.rigmatrix` renders the table and the figure).
"""

from __future__ import annotations

from pathlib import Path

from udga.experiments.plan import Plan
from udga.experiments.released import chosen_weight
from udga.experiments.steps import RIGS_OF, finished
from udga.results.report import run_record
from udga.results.store import add_record
from udga.results.rows import DG_HEIGHT, DG_RELEASED, DT, DT_FOCAL_SCALED_LONG, HEIGHT_AUG, OURS, Row

__all__ = ["MATRIX_RIGS", "MATRIX_MODELS", "rigmatrix_stage"]

MATRIX_RIGS = ("nusc", "lyft", "nusc_height", "nusc_pitch", "waymo", "nusc_low", "nusc_suv", "nusc_yaw10", "nusc_4cam")
# the released stage's rows evaluated on every rig: the four (udga.results.rigmatrix.GOAL_MODELS), then the
# camera-height augmentation's two
MATRIX_MODELS = (DT, DT_FOCAL_SCALED_LONG, DG_RELEASED, OURS, HEIGHT_AUG, DG_HEIGHT)


def _evaluate(plan: Plan, run: Path, rig: str) -> Path:
    """``tools/eval.py`` of ``run``'s last checkpoint on ``rig``'s val split (as the target; any camera count) into
    ``<run>/rigmatrix/<rig>``, unless its metrics are there."""
    out = run / "rigmatrix" / rig
    if not (out / "metrics_target.json").is_file():
        plan.steps.tool("eval", "--config", str(run / "config.yaml"), "--checkpoint", str(run / "latest.pt"),
                        "--domains", "target", "--out-dir", str(out), f"data.target.root={plan.steps.data / rig}",
                        "model.num_cameras=0", "data.num_workers=0", quiet=True)
    return out


def _table(plan: Plan) -> dict:
    tag = f", {plan.tag}" if plan.tag else ""
    return dict(kind="rigmatrix", title=f"Train rig x test rig: the released stage's models on every rig (CPU{tag})",
                note="Each model of the released stage (per train rig and seed) evaluated on the val split of every "
                     "rig, its own included; the depth ratio is the cameras' median of predicted / LiDAR median depth "
                     "over the same on the model's own rig (1: the depth scale carries over).")


def rigmatrix_stage(plan: Plan, models: tuple[Row, ...] = MATRIX_MODELS) -> None:
    """Render the missing test rigs' worlds, then evaluate every trained model of ``models`` (per task of
    ``plan.tasks`` and seed) on every rig of :data:`MATRIX_RIGS`, each cell a record of ``rigmatrix[_<tag>].json``
    (``row``: "<model> | <train rig> -> <test rig>", with ``model``, ``train_rig`` and ``rig``)."""
    s = plan.steps
    for rig in MATRIX_RIGS:
        s.world(rig)
    file = plan.out / f"rigmatrix{'_' + plan.tag if plan.tag else ''}.json"
    for task in plan.tasks:
        weight = chosen_weight(plan, task)
        train_rig = RIGS_OF[task][0]
        for seed in plan.seeds:
            for model in models:
                if weight is None and model.chosen_ov:
                    s.say(f"rigmatrix {task}: λ_ov has not been chosen (relselect_{task}); {model.label} left out")
                    continue
                run = plan.work_of(task, seed) / model.run_folder(weight if weight is not None else 0.0)
                if not finished(run):
                    s.say(f"rigmatrix {task} seed {seed}: {model.label} is not trained ({run}); left out "
                          f"(python tools/reproduce.py released --tasks {task} --seeds {seed} --rows {model.folder})")
                    continue
                for rig in MATRIX_RIGS:
                    rec = run_record(f"{model.label} | {train_rig} -> {rig}", run, str(_evaluate(plan, run, rig)),
                                     domains=("target",))
                    rec.update(model=model.label, train_rig=train_rig, rig=rig)
                    add_record(file, rec, {} if file.is_file() else _table(plan))
                s.say(f"rigmatrix {task} seed {seed}: {model.label} on {len(MATRIX_RIGS)} rigs")
