"""The whole method on a CPU (``bash scripts/quickstart.sh``, ``python tools/reproduce.py quickstart``):
Direct Transfer (BEVDepth + L_d), Oracle (trained on the target), DG in three recipes (the authors' released one at
the λ_ov the source val split chose, ``results/synthetic/relselect_<task>.json``; the paper text's; and ours, the
released one + the scaled camera vector + geometry maps, which the source val chose among all DG rows:
``released_<task>_avx512.json``, docs/results.md "The claims"), UDGA 5 % (LEDA adapters on the frozen chosen DG, 5 % of
the target labels), every model evaluated on source val and target val, and the table with Closed Gap. Then "your own
rig" in miniature: one target val scene converted to the rig-and-log format (``tools/convert.py``), and
``tools/infer.py`` over it with an adapter bank holding the UDGA 5 % adapter just trained, which draws the pictures
and the video of the drive (README, "Your own rig").

By default the five DT / Oracle / DG rows are the shipped checkpoints (``results/synthetic/checkpoints``, SHA-256
checked) and only UDGA is trained here; ``scratch`` trains them too, every row at :data:`SCRATCH_STEPS` steps (the
shipped ones: 720, the released recipe and ours 1440) so that the five fit about 21 minutes on 2 cores. Every finished stage
of an earlier call is reused, and says so. The console (:mod:`udga.experiments.console`): one line per stage, bars
or periodic progress; every tool's output in ``<work>/quickstart.log``.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from udga.engine.build import base_model_diff, model_overrides
from udga.engine.schema import load_config
from udga.experiments.console import Console, ConsoleSteps, compact_table, wide_table
from udga.experiments.steps import RIGS_OF, Steps, finished, wall, world_ready
from udga.results.files import add_run
from udga.results.release import read_manifest, unpack_release
from udga.results.store import read_results_file
from udga.utils.files import sha256_file

__all__ = ["DG_RELEASED", "DG_PAPER", "DG_OURS", "UDGA_BASE", "SCRATCH_STEPS", "SOURCE_VAL_DG", "QuickRow",
           "QuickstartPlan", "quick_rows", "quickstart", "quickstart_work", "four_runs", "shipped_available",
           "base_model_overrides", "infer_own_rig", "report"]

RUNS = ("dt", "oracle", "dg")  # four_runs: the main stage's paper-text runs, then the adaptation udga_5pct
DG_RELEASED, DG_PAPER, DG_OURS, UDGA = "DG (released recipe)", "DG (paper text)", "DG (ours)", "UDGA 5%"
# The source val split's choice of DG recipe and of its λ_ov (relselect_<task>.json: λ 1 on lyft2nusc, 5 on
# nusc2nusc_height; released_<task>.json: "UDGA 5% on DG (released recipe)"); tests/test_quickstart_plan.py reads both.
SOURCE_VAL_DG = {"lyft2nusc": ("loss.overlap_weight=1",), "nusc2nusc_height": ("loss.overlap_weight=5",)}
# The DG that UDGA adapts: the best DG row on the source val among the released stage's DG rows of five seeds
# (udga.results.claims.best_dg of released_<task>_avx512.json): ours (configs/synthetic/<task>_dg_ours.yaml).
# tests/test_quickstart_console.py reads that choice, and that ours' config is the row's recipe.
UDGA_BASE = {"lyft2nusc": DG_OURS, "nusc2nusc_height": DG_OURS}
SCRATCH_STEPS = 360  # --from-scratch: steps of every trained row, its schedule scaled to them (the five: about 21 min on 2 cores)


@dataclass(frozen=True)
class QuickRow:
    """A trained row of the quickstart: its label, its run folder (shipped as ``<task>_<run>.pt``), its config
    ``configs/synthetic/<task>_<config>.yaml`` and the overrides it was trained with."""

    row: str
    run: str
    config: str
    overrides: tuple[str, ...] = ()


def quick_rows(task: str) -> tuple[QuickRow, ...]:
    """DT, Oracle, the released recipe's DG, the paper text's and ours (the source val's choice, UDGA's base:
    :data:`UDGA_BASE`), in the table's order."""
    return (QuickRow("Direct Transfer", "dt", "dt"), QuickRow("Oracle", "oracle", "oracle"),
            QuickRow(DG_RELEASED, "dg_official", "dg_official", SOURCE_VAL_DG[task]), QuickRow(DG_PAPER, "dg", "dg"),
            QuickRow(DG_OURS, "dg_ours", "dg_ours"))


@dataclass(frozen=True)
class QuickstartPlan:
    """What :func:`quickstart` did: the work dir, whether it trained from scratch, the table file, its log."""

    work: Path
    scratch: bool
    mode: str
    table: Path
    outputs: Optional[str] = None  # where step 6's pictures and video went (one line)
    log: Optional[Path] = None  # every tool's output (<work>/quickstart.log)


def shipped_available(releases: str | os.PathLike, task: str) -> list[str]:
    """The shipped checkpoints of ``task``'s rows missing from ``releases`` (empty: all are there)."""
    return [str(Path(releases) / f"{task}_{r.run}.pt") for r in quick_rows(task)
            if not (Path(releases) / f"{task}_{r.run}.pt").is_file()]


def quickstart_work(task: str, work: str | os.PathLike | None, releases: str | os.PathLike,
                    scratch: bool) -> tuple[Path, bool, list[str]]:
    """The work dir (default ``work_dirs/quickstart_shipped``, or ``work_dirs/quickstart_scratch`` from scratch: not the
    reproduction's ``work_dirs/quickstart``, whose seed-0 runs train the full schedules), whether it
    trains from scratch (also when a shipped checkpoint is missing) and the missing files."""
    if task not in RIGS_OF:
        raise ValueError(f"quickstart: unknown task {task!r} (known: {sorted(RIGS_OF)})")
    missing = [] if scratch else shipped_available(releases, task)
    scratch = scratch or bool(missing)
    return Path(work or ("work_dirs/quickstart_scratch" if scratch else "work_dirs/quickstart_shipped")), scratch, missing


def base_model_overrides(task: str, config: str) -> list[str]:
    """The model keys of DG config ``<task>_<config>`` (:data:`udga.engine.build.BASE_MODEL_KEYS`: focal depth,
    camera frame and vector, geometry maps) that differ from the UDGA config's, as overrides: the adaptation builds
    the base's model."""
    dg, udga = (load_config(f"configs/synthetic/{task}_{c}.yaml", []).model for c in (config, "udga"))
    return model_overrides(base_model_diff(dg, udga))


def _nds(run: Path, domains: tuple[str, ...] = ("source", "target")) -> str:
    """`` -> source NDS* a, target NDS* b``: the end line's note from the run's metrics files."""
    got = []
    for d in domains:
        path = run / f"metrics_{d}.json"
        if path.is_file():
            got.append(f"{d} NDS* {json.loads(path.read_text(encoding='utf-8'))['nds_star']:.3f}")
    return f": {', '.join(got)}" if got else ""


def _shipped_run(steps: Steps, console: Console, work: Path, row: QuickRow, task: str, releases: Path) -> None:
    """Verify the shipped checkpoint of ``row`` and evaluate it on both val splits (reused when done)."""
    run, ckpt = work / row.run, releases / f"{task}_{row.run}.pt"
    sha = read_manifest(releases)["files"][f"{task}_{row.run}"]["sha256"]
    stamp = run / "released.sha256"
    if (run / "metrics_target.json").is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == sha:
        console.line(f"3/6 {row.row}: reusing the evaluation of the shipped {ckpt.name} in {run}{_nds(run)}")
        return
    with console.stage(f"3/6 {row.row}: the shipped {ckpt.name} (sha256 {sha[:12]} checked) evaluated", "domain", 2) as st:
        stamp.unlink(missing_ok=True)
        unpack_release(ckpt, run)
        steps.timed(run, "eval", "--config", f"configs/synthetic/{task}_{row.config}.yaml", "--checkpoint", str(ckpt),
                    "--out-dir", str(run), *steps.roots(task), *steps.extra)
        st.note = _nds(run)
    stamp.write_text(sha + "\n", encoding="utf-8")


def _trained_run(steps: Steps, console: Console, work: Path, row: QuickRow, task: str, *schedule: str) -> None:
    """Train ``row`` into ``<work>/<run>`` with ``schedule`` (then :attr:`Steps.extra`), unless that run finished."""
    run, cfg = work / row.run, f"configs/synthetic/{task}_{row.config}.yaml"
    if finished(run):
        console.line(f"3/6 {row.row}: reusing the finished run in {run}{_nds(run)}")
        return
    with console.stage(f"3/6 {row.row}: trained (python tools/train.py {cfg} {' '.join((*row.overrides, *schedule))})",
                       "step") as st:
        steps.train(run, cfg, *steps.roots(task), *row.overrides, *schedule)
        st.note = _nds(run)


def four_runs(steps: Steps, task: str, work: Path, scratch: bool = True, releases: Path = Path("results/synthetic/checkpoints")) -> Path:
    """The main stage's DT, Oracle and DG (paper text; trained in ``work``, or the shipped ones of ``releases``), UDGA 5 %
    adapted on that DG and its ``--no-adapters`` source evaluation; every finished stage reused. Returns the DG base."""
    console = Console(tty=False, name=steps.name, t0=steps.t0)
    rows = {r.run: r for r in quick_rows(task)}
    for name in RUNS:
        if scratch:
            _trained_run(steps, console, work, rows[name], task)
        else:
            _shipped_run(steps, console, work, rows[name], task, releases)
    base = work / "dg" / "latest.pt" if scratch else releases / f"{task}_dg.pt"
    _adapt(steps, console, task, work, base, [])
    return base


def _adapt(steps: Steps, console: Console, task: str, work: Path, base: Path, model: list[str], of: str = "DG") -> None:
    """UDGA 5 % on ``base`` (``model``: the base's model keys) into ``<work>/udga_5pct`` and its source evaluation with
    the adapters removed; reused while the base is the same file."""
    cfg, udga, roots = f"configs/synthetic/{task}_udga.yaml", work / "udga_5pct", steps.roots(task)
    stamp, sha = udga / "base.sha256", sha256_file(base)
    same = stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == sha or not stamp.exists() and not model
    if finished(udga) and (udga / "adapter.pt").is_file() and same:
        console.line(f"4/6 {UDGA}: reusing the finished adaptation of {of} in {udga}{_nds(udga, ('target',))}")
    else:
        if udga.is_dir() and not same:
            shutil.rmtree(udga)  # adapted on another base (an older quickstart's)
        with console.stage(f"4/6 {UDGA}: LEDA adapters on the frozen {of}, 5 % of the target labels (python tools/adapt.py "
                           f"--config {cfg} --split 5pct --base {base} {' '.join(model)})".replace("  ", " "), "step") as st:
            steps.timed(udga, "adapt", "--config", cfg, "--split", "5pct", "--base", str(base), f"train.work_dir={udga}",
                        *roots, *steps.extra, *model, "--auto-resume")
            st.note = _nds(udga, ("target",))
        stamp.write_text(sha + "\n", encoding="utf-8")
    noad = udga / "eval_val_no_adapters"
    if (noad / "metrics_source.json").is_file():
        console.line(f"5/6 {UDGA}: reusing the evaluation with its adapters removed in {noad}")
        return
    with console.stage(f"5/6 {UDGA} with its adapters removed (the frozen {of}) evaluated on the source", "domain", 1) as st:
        steps.eval_without_adapters(noad, cfg, udga / "adapter.pt", base, *roots, *steps.extra, *model, quiet=False)
        st.note = _nds(noad, ("source",))


def _worlds(steps: Steps, console: Console, task: str, fresh: bool) -> None:
    """Step 2: the two synthetic worlds of ``task`` (reused unless ``fresh``)."""
    for rig in RIGS_OF[task]:
        if world_ready(steps.data, rig) and not fresh:
            console.line(f"2/6 reusing the synthetic '{rig}' world in {steps.data / rig} (--fresh regenerates)")
            continue
        with console.stage(f"2/6 the synthetic '{rig}' world generated ({steps.preset} preset) in {steps.data / rig}"):
            steps.world(rig, fresh=True)


def quickstart(steps: Steps, task: str = "lyft2nusc", work: str | os.PathLike | None = None,
               releases: str | os.PathLike = "results/synthetic/checkpoints", scratch: bool = False,
               fresh: bool = False, console: Optional[Console] = None) -> QuickstartPlan:
    """The quickstart of ``task`` in ``work`` (:func:`quickstart_work`): worlds, the five rows of
    :func:`quick_rows`, UDGA 5 % on the source val's DG, the table ``table_<task>.json`` and step 6. Without every
    shipped checkpoint of ``task`` it trains from scratch (and says so). ``fresh``: delete ``work`` and regenerate
    the worlds first. ``console``: where the stage lines go (default: a new :class:`Console`)."""
    releases = Path(releases)
    work, scratch, missing = quickstart_work(task, work, releases, scratch)
    console = console or Console()
    steps = ConsoleSteps.of(steps, console)
    if missing:
        console.line(f"no shipped checkpoint {missing[0]} for task {task}: training from scratch")
    mode = (f"trained from scratch, {SCRATCH_STEPS} steps per row" if scratch
            else f"shipped DT / Oracle / DG checkpoints ({releases}), UDGA adapted here")
    if fresh and work.is_dir():
        console.line(f"--fresh: deleting {work} (but its quickstart.log)")
        for child in (c for c in work.iterdir() if c.name != "quickstart.log"):
            if child.is_dir():
                shutil.rmtree(child)
            else:
                child.unlink()
    work.mkdir(parents=True, exist_ok=True)
    _worlds(steps, console, task, fresh)
    rows = quick_rows(task)
    for row in rows:
        if scratch:
            _trained_run(steps, console, work, row, task, f"train.max_iters={SCRATCH_STEPS}")
        else:
            _shipped_run(steps, console, work, row, task, releases)
    chosen = next(r for r in rows if r.row == UDGA_BASE[task])
    base = work / chosen.run / "latest.pt" if scratch else releases / f"{task}_{chosen.run}.pt"
    model = base_model_overrides(task, chosen.config)
    _adapt(steps, console, task, work, base, model, of=chosen.row)
    table = _table(steps, task, work, rows, mode)
    outputs = infer_own_rig(steps, console, task, work, base, model)
    return QuickstartPlan(work=work, scratch=scratch, mode=mode, table=table, outputs=outputs, log=work / "quickstart.log")


def _table(steps: Steps, task: str, work: Path, rows: tuple[QuickRow, ...], mode: str) -> Path:
    """``<work>/table_<task>.json``, written anew from the runs of ``rows`` and UDGA 5 %."""
    src, tgt = RIGS_OF[task]
    table = work / f"table_{task}.json"
    table.unlink(missing_ok=True)
    meta = dict(kind="main", task=task, title=f"Quickstart: synthetic {src} -> {tgt} ({steps.preset} preset, CPU; {mode})")
    for row in rows:
        add_run(table, row.row, work / row.run, wall=wall(work / row.run), **meta)
    add_run(table, UDGA, work / "udga_5pct", wall=wall(work / "udga_5pct"),
            no_adapters=work / "udga_5pct" / "eval_val_no_adapters", **meta)
    return table


def _bank(work: Path, rig: str) -> tuple[Path, str]:
    """``<work>/bank/<rig>/adapter.pt``: a copy of the UDGA 5 % adapter (its rig fingerprint is the target's);
    returns the bank folder and the adapter's SHA-256."""
    adapter, bank = work / "udga_5pct" / "adapter.pt", work / "bank"
    sha = sha256_file(adapter)
    copy = bank / rig / "adapter.pt"
    if not copy.is_file() or sha256_file(copy) != sha:
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(adapter, copy)
    return bank, sha


def _outputs_line(record: Path) -> str:
    """Where the pictures and the video of ``tools/infer.py``'s record ``infer.json`` went."""
    files = [Path(f) for root in json.loads(record.read_text(encoding="utf-8"))["roots"].values() for f in root["files"]]
    pictures = sorted({str(f.parent) for f in files if f.parent.name == "pictures"})
    videos = [str(f) for f in files if f.suffix == ".mp4"]
    return (f"pictures ({sum(f.parent.name == 'pictures' for f in files)} PNGs) in {', '.join(pictures)}; "
            f"video: {', '.join(videos)}; detections: {record.parent}/*/detections.jsonl")


def infer_own_rig(steps: Steps, console: Console, task: str, work: Path, base: Path, model: Sequence[str] = ()) -> str:
    """Step 6: the first target val scene as a rig_log root (``tools/convert.py``) and ``tools/infer.py`` on it with
    the bank ``<work>/bank`` holding the UDGA 5 % adapter (pictures and an MP4; ``model``: the base's model keys,
    :func:`base_model_overrides`); reused while the adapter is the same. Returns the line that says where the pictures and the video went."""
    tgt = RIGS_OF[task][1]
    bank, sha = _bank(work, tgt)
    out, root = work / "infer", work / "rig_log" / tgt
    stamp = out / "adapter.sha256"
    if (out / "infer.json").is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == sha:
        console.line(f"6/6 reusing the inference on your-own-rig data in {out}")
    else:
        scene = json.loads((steps.data / tgt / "v1.0-trainval" / "splits.json").read_text(encoding="utf-8"))["val"][0]
        scenes = work / "rig_log" / f"{tgt}_scenes.txt"
        scenes.parent.mkdir(parents=True, exist_ok=True)
        scenes.write_text(scene + "\n", encoding="utf-8")
        with console.stage(f"6/6 your own rig: {scene} of the '{tgt}' world as a rig log (python tools/convert.py), "
                           f"then python tools/infer.py --bank {bank} (the UDGA 5 % adapter, keyed by its rig)"):
            steps.tool("convert", "--root", str(steps.data / tgt), "--splits", str(scenes), "--out", str(root), "--overwrite")
            stamp.unlink(missing_ok=True)
            steps.tool("infer", "--config", f"configs/synthetic/{task}_udga.yaml", "--base", str(base), "--bank", str(bank),
                       "--root", str(root), "--out", str(out), "--pictures", "--video", "--no-progress", *steps.extra,
                       *model)
        stamp.write_text(sha + "\n", encoding="utf-8")
    return f"{_outputs_line(out / 'infer.json')}; overview: {_overview(out, tgt)}"


def _overview(out: Path, rig: str) -> Path:
    """``<out>/overview.png``: the first inferred frame's camera views (twice their size, pixels kept) and its BEV side
    by side at one height (the README's picture)."""
    import cv2

    first = json.loads((out / rig / "detections.jsonl").read_text(encoding="utf-8").splitlines()[0])["frame"]
    views, bev = (cv2.imread(str(out / rig / "pictures" / f"{first}_{kind}.png")) for kind in ("multiview", "bev"))
    views = cv2.resize(views, (2 * views.shape[1], 2 * views.shape[0]), interpolation=cv2.INTER_NEAREST)
    width = round(bev.shape[1] * views.shape[0] / bev.shape[0])
    path = out / "overview.png"
    cv2.imwrite(str(path), np.concatenate([views, cv2.resize(bev, (width, views.shape[0]), interpolation=cv2.INTER_AREA)], 1),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return path


def _seeds(table: Mapping[str, Any], order: Sequence[str], scratch: bool) -> str:
    """"seed 0" when every row of ``table`` has that seed, else each row's seed, in ``order``; shipped checkpoints
    name the manifest, which says how each seed was picked."""
    seed = {r["row"]: r.get("seed") for r in table["rows"]}
    if len({seed.get(row) for row in order}) == 1:
        return f"seed {seed.get(order[0])}"
    where = "" if scratch else " (how each shipped one was picked: results/synthetic/checkpoints/manifest.json)"
    return "seeds " + ", ".join(f"{row} {seed.get(row)}" for row in order) + where


def report(plan: QuickstartPlan, task: str, elapsed: float, wide: bool = False) -> str:
    """The quickstart's closing screen: the table (compact, or every column with ``wide``), what it shows and
    where the choice of DG recipe was made, and where the table, the logs, the pictures and the video went."""
    data = read_results_file(plan.table)
    order = [r.row for r in quick_rows(task)] + [UDGA]
    src, tgt = RIGS_OF[task]
    noad = next((r.get("source_no_adapters") for r in data["rows"] if r["row"] == UDGA), None)
    tgt_nds = {r["row"]: r["target"]["nds_star"] for r in data["rows"]}
    base, dt = UDGA_BASE[task], tgt_nds["Direct Transfer"]
    gains = ", ".join(f"{row} {tgt_nds[row] - dt:+.3f}" for row in (DG_OURS, DG_RELEASED, DG_PAPER))
    lines = [f"quickstart: done ({plan.mode}; stages reused from an earlier call said so above).",
             f"Synthetic {src} -> {tgt}, val splits, {_seeds(data, order, plan.scratch)}, every number from {plan.work}:", "",
             *(wide_table if wide else compact_table)(data, order), "",
             "[lo, hi]: 95 % scene-bootstrap intervals over the val scenes (Closed Gap: paired, between DT's and "
             "Oracle's target NDS*); AbsRel: expected depth against LiDAR" + ("" if wide else "; --wide: every column") + ".",
             f"{base} is the DG that the source val split chose among the released stage's DG rows (docs/results.md, "
             f"\"The claims\": the best DG); {UDGA} adapts it. {DG_OURS}: the released recipe + the scaled camera vector "
             f"+ three geometry maps (configs/synthetic/{task}_dg_ours.yaml).",
             f"{DG_RELEASED} is the authors' released recipe at the λ_ov the source val chose (relselect_{task}.json); "
             f"{DG_PAPER} is the paper text's. Here, on one seed, each minus DT on the target: {gains}; the study's "
             "seeds: docs/results.md.",
             f"{UDGA}'s source column is measured with its adapters" + (
                 f"; removed (the frozen {base}): source NDS* {noad['nds_star']:.3f}." if noad else "."),
             "",
             f"table: {plan.table}; logs: {plan.log or plan.work / 'quickstart.log'} (every tool's output) and "
             f"{plan.work}/*/log.jsonl; wall time of this call: {elapsed:.0f} s"]
    if plan.outputs:
        lines.append(f"your own rig (tools/infer.py with the adapter bank {plan.work / 'bank'}): {plan.outputs}")
    return "\n".join(lines)
