"""The studies beyond the main tables (stages not run by default): depth-map resolution, the
orientation study, the DG recipe's and the BEVFormer CPU preset's candidates chosen on the source
val split, and UDGA on the BEVFormer-style detector (the appendix's table)."""

from __future__ import annotations

from typing import Callable, Sequence

from udga.experiments.plan import Plan
from udga.experiments.steps import finished, wall
from udga.experiments.released import released_stage
from udga.results.files import add_run

__all__ = ["STUDIES", "ovfix_stage", "zerolabel_stage", "resolution_stage", "orientation_stage", "dgselect_stage", "bfselect_stage", "bevformer_stage"]

ORIENTATION = (  # name, row, overrides
    ("independent", "BEVDepth flips (independent)", ()),
    ("consistent", "mirror-consistent flips", ("data.augment.flip_mode=mirror_consistent",)),
    ("noflip", "no flips", ("data.augment.flip=false", "data.augment.bev_flip_x=0", "data.augment.bev_flip_y=0")),
    ("view", "BEVDepth flips, view-angle head", ("model.head.yaw_frame=view",)),
    ("view_consistent", "mirror-consistent flips, view-angle head",
     ("data.augment.flip_mode=mirror_consistent", "model.head.yaw_frame=view")),
)
DGSELECT = (  # name, row, overrides
    ("v1", "world-v1 recipe (no temporal pairs, L_p at 1/4 resolution, no masks)",
     ("data.load_prev=false", "model.prev_depth=false", "loss.photometric.scale=0.25", "loss.photometric.auto_mask=false",
      "loss.photometric.mask_padding=false")),
    ("p2", "temporal pairs, L_p at full resolution with masks, λ_p 2", ("loss.photometric_weight=2.0",)),
    ("p10", "temporal pairs, L_p at full resolution with masks, λ_p 10", ("loss.photometric_weight=10.0",)),
    ("p30", "temporal pairs, L_p at full resolution with masks, λ_p 30", ("loss.photometric_weight=30.0",)),
    ("p10_dist", "the same, λ_p 10, distribution L_ov (λ_ov 30)",
     ("loss.photometric_weight=10.0", "loss.overlap.form=distribution", "loss.overlap_weight=30.0")),
    # the same command after the fix of the distribution form's temporal pairs (the engine passes prev_depth_logits):
    # p10_dist above trained without them (6 depth views, no temporal L_ov pair, 6 temporal L_p pairs of 12)
    ("p10_dist_tp", "the same, λ_p 10, distribution L_ov (λ_ov 30), with its temporal pairs",
     ("loss.photometric_weight=10.0", "loss.overlap.form=distribution", "loss.overlap_weight=30.0")),
)


BFSELECT = (  # name, row, overrides of configs/synthetic/nusc2lyft_bevformer_dt.yaml (40 epochs)
    ("dt_e10", "10 epochs (the main tables' budget)", ("train.epochs=10",)),
    ("dt_bev32", "10 epochs, 32x32 BEV queries", ("train.epochs=10", "model.bevformer.bev_size=32")),
    ("dt_lr2e-4", "10 epochs, lr 2e-4 (BEVFormer's)", ("train.epochs=10", "optim.lr=2e-4")),
    ("dt_e40", "40 epochs", ()),
)


RESOLUTION = (  # depth cells, input, run folder suffix (none: the main table's run), overrides
    ("8x20", "64x160", "", ()), ("16x44", "128x352", "_128x352", ("data.input_size=[128,352]",)))


def resolution_stage(plan: Plan) -> None:
    """DT and DG with 8x20 and 16x44 depth maps (64x160 and 128x352 inputs at stride 8; 16x44 is
    BEVDepth's feature resolution), every seed. The 8x20 runs are the main table's (trained here when missing)."""
    s, file = plan.steps, plan.out / "resolution_lyft2nusc.json"
    meta = dict(kind="study", task="lyft2nusc",
                title="Resolution: DT and DG with 8x20 and 16x44 depth cells (synthetic lyft -> nusc, cpu_tiny, CPU)",
                note="The 8x20 rows are the main table's DT and DG commands and run folders (64x160 input; trained by this stage where missing); the 16x44 rows train the same configs at a 128x352 input (data.input_size=[128,352]), BEVDepth's feature resolution at stride 8. The same seeds in both.")
    for seed in plan.seeds:
        work = plan.work_of("lyft2nusc", seed)
        for name in ("dt", "dg"):
            for cells, size, suffix, overrides in RESOLUTION:
                run = work / f"{name}{suffix}"
                s.train_unless_finished(run, f"configs/synthetic/lyft2nusc_{name}.yaml", *s.roots("lyft2nusc"), f"train.seed={seed}",
                                        *overrides, say=f"resolution seed {seed}: {name} at {size}")
                add_run(file, f"{name.upper()}, {cells} depth cells", run, wall=wall(run), **meta)
                meta = {}


OVFIX = (  # run folder, row, config suffix; dg, dt and oracle are the main table's runs and folders
    ("dg_ovrobust", "DG, L_ov static + robust", "dg_ovrobust"), ("dg", "DG", "dg"),
    ("dg_ovfix", "DG, truth-minimal L_ov", "dg_ovfix"), ("dt", "Direct Transfer", "dt"), ("oracle", "Oracle", "oracle"))


def ovfix_stage(plan: Plan) -> None:
    """DG (paper text) with the truth-minimal L_ov, robust (``configs/synthetic/methods/ovrobust.yaml``, every seed) and
    masked (``methods/ovfix.yaml``, the first seed), beside today's DG, DT and the Oracle, every task; the DT / Oracle /
    DG runs are the main table's (trained here when missing)."""
    s = plan.steps
    for task in plan.tasks:
        file = plan.out / f"ovfix_{task}.json"
        meta = dict(kind="main", task=task, title=f"DG with the truth-minimal L_ov: synthetic {task.replace('2', ' -> ', 1)} (cpu_tiny, CPU)",
                    note="DG is the paper text (L_ov + L_p + ext aug, no LiDAR depth). 'DG, L_ov static + robust' adds "
                         "configs/synthetic/methods/ovrobust.yaml (moving objects out of the temporal pairs, log residual at 0.02); "
                         "'DG, truth-minimal L_ov' adds methods/ovfix.yaml (the same static mask and the far-side mask); both "
                         "pass the truth test (tools/depth_truth.py). All rows of a seed trained on one machine (paired intervals).")
        # Per seed the robust DG, today's DG, DT and the Oracle (a seed's Closed Gap complete); the masked recipe, which
        # escaped its own mask in training (docs/results.md, source AbsRel 3.65), for the first seed only.
        for group, seeds in ((OVFIX[:2] + OVFIX[3:], plan.seeds), (OVFIX[2:3], plan.seeds[:1])):
            for seed in seeds:
                for folder, row, suffix in group:
                    run = plan.work_of(task, seed) / folder
                    s.train_unless_finished(run, f"configs/synthetic/{task}_{suffix}.yaml", *s.roots(task), f"train.seed={seed}",
                                            say=f"ovfix {task} seed {seed}: {row}")
                    add_run(file, row, run, wall=wall(run), **meta)
                    meta = {}


def zerolabel_stage(plan: Plan) -> None:
    """Zero target labels on lyft2nusc, every seed: the DT base with BatchNorm recalibration, with a virtual camera at
    the source rig's input focal lengths (``configs/synthetic/lyft2nusc_dt_vcam.yaml``), and with both; DT and the
    Oracle are the main table's runs (trained here when missing)."""
    s, task = plan.steps, "lyft2nusc"
    dt_cfg, vcam = f"configs/synthetic/{task}_dt.yaml", f"configs/synthetic/{task}_dt_vcam.yaml"
    file = plan.out / f"zerolabel_{task}.json"
    meta = dict(kind="main", task=task, title="Zero target labels: Direct Transfer with a virtual camera and BatchNorm recalibration (synthetic lyft -> nusc, cpu_tiny, CPU)",
                note=f"Every row but the Oracle is the Direct Transfer checkpoint of its seed, evaluated as it is, with its "
                     f"BatchNorm statistics recalibrated on {plan.recal_frames} unlabelled nusc train frames (tools/recalibrate.py), "
                     f"with a virtual camera ({vcam}: each nusc camera resampled to the input focal length of the lyft "
                     "camera in its position, padding cells lifting no context), or with both (the statistics recalibrated "
                     "through the virtual camera).")
    for seed in plan.seeds:
        work = plan.work_of(task, seed)
        for name, row in (("dt", "Direct Transfer"), ("oracle", "Oracle")):
            s.train_unless_finished(work / name, f"configs/synthetic/{task}_{name}.yaml", *s.roots(task), f"train.seed={seed}",
                                    say=f"zerolabel seed {seed}: {row}")
            add_run(file, row, work / name, wall=wall(work / name), **meta)
            meta = {}
        base, roots = work / "dt" / "latest.pt", [*s.roots(task), *s.extra]
        s.recalibrated_eval(work / "dt_recal", dt_cfg, base, plan.recal_frames, *roots, say=f"zerolabel seed {seed}: DT + recal")
        add_run(file, "DT + recal", work / "dt", metrics=work / "dt_recal", wall=wall(work / "dt"))
        if not (work / "dt_vcam" / "metrics_target.json").is_file():
            s.say(f"zerolabel seed {seed}: DT + virtual camera (python tools/eval.py --config {vcam} --checkpoint {base})")
            s.tool("eval", "--config", vcam, "--checkpoint", str(base), "--out-dir", str(work / "dt_vcam"), *roots, quiet=True)
        add_run(file, "DT + virtual camera", work / "dt", metrics=work / "dt_vcam", wall=wall(work / "dt"))
        s.recalibrated_eval(work / "dt_vcam_recal", vcam, base, plan.recal_frames, *roots,
                            say=f"zerolabel seed {seed}: DT + virtual camera + recal")
        add_run(file, "DT + virtual camera + recal", work / "dt", metrics=work / "dt_vcam_recal", wall=wall(work / "dt"))


def orientation_stage(plan: Plan) -> None:
    """The Oracle (lyft2nusc) with each flip / heading-target variant, every seed, on nusc val and on the turned-car world."""
    s, cfg = plan.steps, "configs/synthetic/lyft2nusc_oracle.yaml"
    turned = s.data.parent / f"{s.data.name}_turned"
    s.world("nusc", turned, options=("--turn-cars",))
    lyft = f"data.source.root={s.data / 'lyft'}"
    meta = dict(kind="study", task="lyft2nusc", title="Orientation study: the Oracle (DT recipe trained on synthetic nusc) with each flip and heading target, nusc val",
                note="Rows marked 'turned cars' evaluate the same checkpoints on a copy of the val world whose cars are all turned by pi (python tools/make_synthetic.py --turn-cars): a model that reads the heading from the car follows the turn, one that learned the lane prior does not.")
    file = plan.out / "orientation_lyft2nusc.json"
    for name, row, overrides in ORIENTATION:
        for seed in plan.seeds:
            run = plan.works / "orientation" / f"{name}_seed{seed}"
            s.train_unless_finished(run, cfg, *s.roots("lyft2nusc"), f"train.seed={seed}", *overrides,
                                    say=f"orientation: {row}, seed {seed}")
            for folder, nusc in (("eval_val", s.data / "nusc"), ("eval_turned", turned / "nusc")):  # scored here: the same metrics in every row
                if not (run / folder / "metrics_target.json").is_file():
                    s.tool("eval", "--config", cfg, "--checkpoint", str(run / "latest.pt"), "--domains", "target", "--out-dir",
                           str(run / folder), lyft, f"data.target.root={nusc}", *overrides, *s.extra, quiet=True)
            add_run(file, row, run, metrics=run / "eval_val", domains=("target",), wall=wall(run), **meta)
            add_run(file, f"{row}, turned cars", run, metrics=run / "eval_turned", domains=("target",))
            meta = {}


def _select(plan: Plan, cfg: str, file: str, folder: str, candidates, roots: Sequence[str], **meta: str) -> None:
    """Train each ``(name, row, overrides)`` candidate of ``cfg`` (first seed) into ``<works>/<folder>/<name>_seed<s>``
    and add it to the selection table ``<out>/<file>``."""
    s = plan.steps
    meta = dict(kind="selection", note="Candidates are ranked by the source columns (val split of the training rig); "
                "the target columns are reported, never used to choose.", **meta)
    for name, row, overrides in candidates:
        run = plan.works / folder / f"{name}_seed{plan.first}"
        s.train_unless_finished(run, cfg, *roots, f"train.seed={plan.first}", *overrides, say=f"{folder}: {row}")
        add_run(plan.out / file, row, run, wall=wall(run), **meta)
        meta = {}


def dgselect_stage(plan: Plan) -> None:
    """The DG recipe's candidates on lyft2nusc (first seed), ranked on the source val split (docs/results.md)."""
    _select(plan, "configs/synthetic/lyft2nusc_dg.yaml", "dgselect_lyft2nusc.json", "dgselect", DGSELECT,
            plan.steps.roots("lyft2nusc"), task="lyft2nusc",
            title="DG recipe candidates: synthetic lyft -> nusc, chosen on the source val split")


def _bevformer_roots(plan: Plan) -> tuple[str, str]:
    return f"data.source.root={plan.steps.data / 'nusc'}", f"data.target.root={plan.steps.data / 'lyft'}"


def bfselect_stage(plan: Plan) -> None:
    """The BEVFormer CPU preset's schedule candidates for Direct Transfer on nusc2lyft (first seed), ranked on the
    source val split; the chosen one is the DT / Oracle recipe of the bevformer stage."""
    _select(plan, "configs/synthetic/nusc2lyft_bevformer_dt.yaml", "bfselect_nusc2lyft.json", "bfselect", BFSELECT,
            _bevformer_roots(plan), task="nusc2lyft",
            title="BEVFormer CPU preset candidates (Direct Transfer): synthetic nusc -> lyft, chosen on the source val split")


PAPER_BEVFORMER = {  # the paper's appendix table "UDGA on BEVFormer" (tab:DA2), nuScenes -> Lyft, BEVFormer-small
    "source": "tab. DA2, real nuScenes -> Lyft", "columns": ["# Params", "NDS*", "mAP"],
    "rows": {"Oracle": ["33.5M", "0.635", "0.534"], "Direct Transfer": ["33.5M", "0.338", "0.245"],
             "Full FT": ["33.5M", "0.638", "0.533"], "Ours 50%": ["12.2M", "0.596", "0.477"],
             "Ours 100%": ["12.2M", "0.638", "0.534"]},
}
BEVFORMER_ADAPT = (  # row, method config, split: adapted from the DT run of the same seed
    ("Full FT", "fullft", "100pct"), ("Ours 50%", "udga", "50pct"), ("Ours 100%", "udga", "100pct"),
)


def bevformer_stage(plan: Plan) -> None:
    """The appendix's "UDGA on BEVFormer" table on synthetic nusc -> lyft, every seed: Oracle and Direct
    Transfer trained, Full FT and the LayerNorm adapters (Ours) adapted from DT with 50 / 100 % of the
    target labels, detection loss only."""
    s, file, roots = plan.steps, plan.out / "bevformer_nusc2lyft.json", _bevformer_roots(plan)
    meta = dict(kind="main", task="nusc2lyft", title="UDGA on BEVFormer: synthetic nusc -> lyft (bevformer_cpu_tiny, CPU)",
                note="The BEVFormer-style detector (configs/model/bevformer_cpu_tiny.yaml) with no depth losses; Full FT and Ours (LayerNorm adapters on the encoder and decoder FFNs, Eq. 11) adapt the Direct Transfer run of the same seed with 50 or 100 % of the target's train labels.", paper=PAPER_BEVFORMER)
    for seed in plan.seeds:
        work = plan.works / "bevformer"
        for name, row in (("dt", "Direct Transfer"), ("oracle", "Oracle")):
            run = work / f"{name}_seed{seed}"
            s.train_unless_finished(run, f"configs/synthetic/nusc2lyft_bevformer_{name}.yaml", *roots, f"train.seed={seed}",
                                    say=f"bevformer: {row}, seed {seed}")
            add_run(file, row, run, wall=wall(run), **meta)
            meta = {}
        base = work / f"dt_seed{seed}" / "latest.pt"
        for row, method, split in BEVFORMER_ADAPT:
            run, cfg = work / f"{method}_{split}_seed{seed}", f"configs/synthetic/nusc2lyft_bevformer_{method}.yaml"
            if not finished(run):
                s.say(f"bevformer: {row}, seed {seed} (python tools/adapt.py --config {cfg} --split {split} --base {base})")
                s.timed(run, "adapt", "--config", cfg, "--split", split, "--base", str(base), f"train.work_dir={run}",
                        *roots, *s.extra, f"train.seed={seed}", "--auto-resume")
            noad = run / "eval_val_no_adapters"
            if (run / "adapter.pt").is_file() and not (noad / "metrics_source.json").is_file():
                s.eval_without_adapters(noad, cfg, run / "adapter.pt", base, *roots, *s.extra)
            add_run(file, row, run, wall=wall(run), no_adapters=noad if (run / "adapter.pt").is_file() else None)


STUDIES: dict[str, Callable[[Plan], None]] = {
    "ovfix": ovfix_stage, "released": released_stage, "zerolabel": zerolabel_stage, "resolution": resolution_stage, "orientation": orientation_stage, "dgselect": dgselect_stage,
    "bfselect": bfselect_stage, "bevformer": bevformer_stage,
}
