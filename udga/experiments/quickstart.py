"""The whole method on a CPU (``bash scripts/quickstart.sh``, ``python tools/reproduce.py quickstart``):
Direct Transfer (BEVDepth + L_d), Oracle (trained on the target) and DG (L_ov + L_p + extrinsic
aug) at the same budget, UDGA 5 % (LEDA adapters on the frozen DG base, 5 % of the target labels),
every model evaluated on source val and target val, and the table with Closed Gap. Then "your own rig" in
miniature: one target val scene converted to the rig-and-log format (``tools/convert.py``), and
``tools/infer.py`` over it with an adapter bank holding the UDGA 5 % adapter just trained, which draws the
pictures and the video of the drive (README, "Your own rig").

By default DT, Oracle and DG are the shipped checkpoints (``results/synthetic/checkpoints``,
SHA-256 checked) and only UDGA is trained here; ``scratch`` trains all four. Every finished
stage of an earlier call is reused, and says so.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from udga.experiments.steps import RIGS_OF, Steps, finished, wall, world_ready
from udga.results.files import add_run
from udga.results.release import read_manifest, unpack_release
from udga.utils.files import sha256_file

__all__ = ["QuickstartPlan", "quickstart", "four_runs", "shipped_available", "infer_own_rig"]

RUNS = ("dt", "oracle", "dg")  # the three trained runs, then the adaptation udga_5pct


@dataclass(frozen=True)
class QuickstartPlan:
    """What :func:`quickstart` did: the work dir, whether it trained from scratch, the table file."""

    work: Path
    scratch: bool
    mode: str
    table: Path
    outputs: Optional[str] = None  # where step 6's pictures and video went (one line)


def shipped_available(releases: str | os.PathLike, task: str) -> list[str]:
    """The shipped checkpoints of ``task`` missing from ``releases`` (empty: all three are there)."""
    return [f"{Path(releases) / f'{task}_{name}.pt'}" for name in RUNS if not (Path(releases) / f"{task}_{name}.pt").is_file()]


def _shipped_run(steps: Steps, work: Path, name: str, config: str, task: str, releases: Path) -> None:
    """Verify the released checkpoint of ``name`` and evaluate it on both val splits (reused when done)."""
    run, ckpt = work / name, releases / f"{task}_{name}.pt"
    sha = read_manifest(releases)["files"][f"{task}_{name}"]["sha256"]
    stamp = run / "released.sha256"
    if (run / "metrics_target.json").is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == sha:
        steps.say(f"3/6 reusing the evaluation of the shipped {name} checkpoint in {run}")
        return
    steps.say(f"3/6 evaluating the shipped {name} checkpoint {ckpt} (sha256 {sha[:12]}...; --from-scratch trains it instead)")
    stamp.unlink(missing_ok=True)
    unpack_release(ckpt, run)
    steps.timed(run, "eval", "--config", config, "--checkpoint", str(ckpt), "--out-dir", str(run), *steps.roots(task),
                *steps.extra)
    stamp.write_text(sha + "\n", encoding="utf-8")


def four_runs(steps: Steps, task: str, work: Path, scratch: bool = True, releases: Path = Path("results/synthetic/checkpoints")) -> Path:
    """DT, Oracle and DG (trained in ``work``, or the shipped ones of ``releases``), UDGA 5 % adapted on
    that DG and its ``--no-adapters`` source evaluation; every finished stage reused. Returns the DG base."""
    cfg = f"configs/synthetic/{task}"
    for name in RUNS:
        run = work / name
        if not scratch:
            _shipped_run(steps, work, name, f"{cfg}_{name}.yaml", task, releases)
        elif finished(run):
            steps.say(f"3/6 reusing the finished {name} run in {run}")
        else:
            steps.say(f"3/6 training {name}: python tools/train.py {cfg}_{name}.yaml")
            steps.train(run, f"{cfg}_{name}.yaml", *steps.roots(task))
    base = work / "dg" / "latest.pt" if scratch else releases / f"{task}_dg.pt"
    udga = work / "udga_5pct"
    if finished(udga) and (udga / "adapter.pt").is_file():
        steps.say(f"4/6 reusing the finished UDGA 5 % adaptation in {udga}")
    else:
        steps.say(f"4/6 adapting DG with 5 % of the target labels: python tools/adapt.py --config {cfg}_udga.yaml --split 5pct")
        steps.timed(udga, "adapt", "--config", f"{cfg}_udga.yaml", "--split", "5pct", "--base", str(base),
                    f"train.work_dir={udga}", *steps.roots(task), *steps.extra, "--auto-resume")
    noad = udga / "eval_val_no_adapters"
    if (noad / "metrics_source.json").is_file():
        steps.say(f"5/6 reusing the --no-adapters evaluation in {noad}")
    else:
        steps.say("5/6 evaluating the UDGA model with its adapters removed (the frozen DG base) on the source")
        steps.eval_without_adapters(noad, f"{cfg}_udga.yaml", udga / "adapter.pt", base, *steps.roots(task), *steps.extra,
                                    quiet=False)
    return base


def quickstart(steps: Steps, task: str = "lyft2nusc", work: str | os.PathLike | None = None,
               releases: str | os.PathLike = "results/synthetic/checkpoints", scratch: bool = False,
               fresh: bool = False) -> QuickstartPlan:
    """The quickstart of ``task`` in ``work`` (default ``work_dirs/quickstart_shipped``, or
    ``work_dirs/quickstart`` from scratch): worlds, the four runs, and the table ``table_<task>.json``.
    Without all three shipped checkpoints of ``task`` it trains from scratch (a warning). ``fresh``:
    delete ``work`` and regenerate the worlds first."""
    if task not in RIGS_OF:
        raise ValueError(f"quickstart: unknown task {task!r} (known: {sorted(RIGS_OF)})")
    releases = Path(releases)
    missing = [] if scratch else shipped_available(releases, task)
    if missing:
        steps.say(f"no shipped checkpoint {missing[0]} for task {task}: training from scratch")
        scratch = True
    work = Path(work or ("work_dirs/quickstart" if scratch else "work_dirs/quickstart_shipped"))
    mode = "trained from scratch" if scratch else f"shipped DT / Oracle / DG checkpoints ({releases}), UDGA adapted here"
    if fresh and work.is_dir():
        steps.say(f"--fresh: deleting {work}")
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    for rig in RIGS_OF[task]:
        if world_ready(steps.data, rig) and not fresh:
            steps.say(f"2/6 reusing the synthetic '{rig}' world in {steps.data / rig} (--fresh regenerates)")
        else:
            steps.say(f"2/6 generating the synthetic '{rig}' world ({steps.preset} preset) in {steps.data / rig}")
            steps.world(rig, fresh=True)
    base = four_runs(steps, task, work, scratch, releases)
    src, tgt = RIGS_OF[task]
    table = work / f"table_{task}.json"
    table.unlink(missing_ok=True)
    meta = dict(kind="main", task=task, title=f"Quickstart: synthetic {src} -> {tgt} ({steps.preset} preset, CPU; {mode})")
    for row, name in (("Direct Transfer", "dt"), ("Oracle", "oracle"), ("DG", "dg")):
        add_run(table, row, work / name, wall=wall(work / name), **meta)
    add_run(table, "UDGA 5%", work / "udga_5pct", wall=wall(work / "udga_5pct"),
            no_adapters=work / "udga_5pct" / "eval_val_no_adapters", **meta)
    outputs = infer_own_rig(steps, task, work, base)
    return QuickstartPlan(work=work, scratch=scratch, mode=mode, table=table, outputs=outputs)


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


def infer_own_rig(steps: Steps, task: str, work: Path, base: Path) -> str:
    """Step 6: the first target val scene as a rig_log root (``tools/convert.py``) and ``tools/infer.py`` on it with
    the bank ``<work>/bank`` holding the UDGA 5 % adapter (pictures and an MP4); reused while the adapter is the
    same. Returns the line that says where the pictures and the video went."""
    tgt = RIGS_OF[task][1]
    bank, sha = _bank(work, tgt)
    out, root = work / "infer", work / "rig_log" / tgt
    stamp = out / "adapter.sha256"
    if (out / "infer.json").is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == sha:
        steps.say(f"6/6 reusing the inference on your-own-rig data in {out}")
    else:
        scene = json.loads((steps.data / tgt / "v1.0-trainval" / "splits.json").read_text(encoding="utf-8"))["val"][0]
        scenes = work / "rig_log" / f"{tgt}_scenes.txt"
        scenes.parent.mkdir(parents=True, exist_ok=True)
        scenes.write_text(scene + "\n", encoding="utf-8")
        steps.say(f"6/6 your own rig: {scene} of the '{tgt}' world as a rig log (python tools/convert.py), then "
                  f"python tools/infer.py --bank {bank} (the UDGA 5 % adapter, keyed by its rig) --pictures --video")
        steps.tool("convert", "--root", str(steps.data / tgt), "--splits", str(scenes), "--out", str(root), "--overwrite")
        stamp.unlink(missing_ok=True)
        steps.tool("infer", "--config", f"configs/synthetic/{task}_udga.yaml", "--base", str(base), "--bank", str(bank),
                   "--root", str(root), "--out", str(out), "--pictures", "--video", "--no-progress", *steps.extra)
        stamp.write_text(sha + "\n", encoding="utf-8")
    line = _outputs_line(out / "infer.json")
    steps.say(f"6/6 {line}")
    return line
