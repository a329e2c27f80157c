"""The synthetic reproduction as named stages (scripts/reproduce_synthetic.sh and scripts/quickstart.sh
call this; every finished run is reused, a stopped one resumes):

    python tools/reproduce.py                                   # main carla ablation budget camnorm ship render
    python tools/reproduce.py ablation budget --seeds 0 1 2     # some stages, three seeds
    python tools/reproduce.py budget --budgets 2 --budget-runs dg --seeds 2 --out work_dirs/pending
    python tools/reproduce.py released --tasks lyft2nusc --seeds 3 4 --rows dg_official,dt_long   # rows of a stage
    python tools/reproduce.py rigmatrix --seeds 0 1 2           # the released stage's models on every rig (eval only)
    python tools/reproduce.py quickstart [--from-scratch] [--fresh] [--verbose] [--wide] [--task lyft2nusc] [--work DIR]

Stages: main, carla, ablation, budget, ovfix, released, zerolabel, resolution, camnorm, orientation, dgselect, bfselect,
bevformer, rigmatrix, ship, render (udga.experiments.reproduce), or quickstart alone (udga.experiments.quickstart).
Exit codes: 0 done; a failed run's own status (2 bad input, ...), after one line naming its command.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from udga.engine.cli import run_cli  # noqa: E402
from udga.experiments.plan import Plan  # noqa: E402
from udga.experiments.console import Console, setup_console  # noqa: E402
from udga.experiments.quickstart import UDGA_BASE, quick_rows, quickstart, quickstart_work, report  # noqa: E402
from udga.experiments.reproduce import ALL_STAGES, DEFAULT_STAGES, run_stages  # noqa: E402
from udga.experiments.steps import RIGS_OF, Steps, StepError  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("stages", nargs="*", metavar="STAGE", help=f"stages (default: {' '.join(DEFAULT_STAGES)}), or quickstart")
    p.add_argument("--data", default="data/synthetic", help="the synthetic worlds' folder")
    p.add_argument("--preset", default="demo", help="size of generated worlds (demo; tiny for tests)")
    p.add_argument("--extra", default="", help="config overrides for every run, space separated")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="training seeds (the first: the single-seed rows)")
    p.add_argument("--tasks", nargs="+", default=["lyft2nusc", "nusc2nusc_height"], help="main tables' tasks")
    p.add_argument("--rows", default="all", help="main rows: all, headline, or headline plus a comma list ('Full FT 5%%,UDGA 10%%'); "
                   "released: a comma list of its rows' run folders (dt_focal,dg_official_no_ld; udga_5pct,adapter_5pct adapt the "
                   "committed source-val choice) trains only those")
    p.add_argument("--out", default="results/synthetic", help="results JSON folder")
    p.add_argument("--tag", default="", help="released: write released_<task>_<tag>.json (rows trained on another machine, "
                   "whose seeds pair only with each other; with --rows, name the reference rows dt,dg_official too)")
    p.add_argument("--md", default="docs/results.md", help="rendered markdown")
    p.add_argument("--img", default="docs/img", help="figures folder")
    p.add_argument("--works", default="work_dirs/synthetic", help="runs' folder")
    p.add_argument("--qs-work", default="work_dirs/quickstart", help="the runs of lyft2nusc seed 0")
    p.add_argument("--recal-frames", type=int, default=36, help="unlabelled target frames of the '+ recal' rows")
    p.add_argument("--budgets", nargs="+", type=int, default=[1, 2, 4], help="budget: training-frame multiples")
    p.add_argument("--budget-runs", nargs="+", default=["dt", "dg", "dg_ov"], choices=["dt", "dg", "dg_ov"], help="budget: which runs")
    p.add_argument("--train-scenes", type=int, default=18, help="train scenes of the preset (a budget of m adds (m - 1) x this many)")
    q = p.add_argument_group("quickstart")
    q.add_argument("--task", default="lyft2nusc", help="lyft2nusc or nusc2nusc_height")
    q.add_argument("--work", default=None, help="work dir (default work_dirs/quickstart_shipped, or work_dirs/quickstart_scratch from scratch)")
    q.add_argument("--releases", default="results/synthetic/checkpoints", help="shipped checkpoints")
    q.add_argument("--from-scratch", action="store_true", help="train DT, Oracle and DG here instead of the shipped ones")
    q.add_argument("--fresh", action="store_true", help="delete the work dir and regenerate the worlds first")
    q.add_argument("--verbose", action="store_true", help="every tool's output on the console too (always in <work>/quickstart.log)")
    q.add_argument("--wide", action="store_true", help="every column of the results table (default: the compact one)")
    return p


def here(path: str) -> Path:
    """A path the caller gave, as the tools (run in the repository) must see it."""
    return Path(path) if Path(path).is_absolute() or Path.cwd() == ROOT else Path(os.path.abspath(path))


def run_quickstart(args: argparse.Namespace, steps: Steps, work: Path | None, releases: Path) -> None:
    """The quickstart with its console: stage lines on stderr, every tool's output in <work>/quickstart.log, the
    closing table on stdout."""
    work, scratch, _ = quickstart_work(args.task, work, releases, args.from_scratch)
    setup_console(work / "quickstart.log", verbose=args.verbose)
    console = Console(t0=steps.t0)
    src, tgt = RIGS_OF[args.task]
    how = "trained here from scratch" if scratch else "shipped checkpoints, evaluated here"
    rows = ", ".join("DT" if r.row == "Direct Transfer" else r.row for r in quick_rows(args.task))
    console.line(f"synthetic {src} -> {tgt}: {rows} {how}; UDGA 5 % adapted on {UDGA_BASE[args.task]} "
                 f"here. Every tool's output: {work / 'quickstart.log'}" + ("" if args.verbose else " (--verbose: here too)"))
    plan = quickstart(steps, args.task, work, releases, args.from_scratch, args.fresh, console)
    print("\n" + report(plan, args.task, steps.elapsed(), wide=args.wide))


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging()
    stages = args.stages or list(DEFAULT_STAGES)
    if "quickstart" in stages and len(stages) > 1:
        parser.error("quickstart runs alone")
    if "quickstart" not in stages and set(stages) - set(ALL_STAGES):
        parser.error(f"unknown stage(s) {sorted(set(stages) - set(ALL_STAGES))}; the stages are {', '.join(ALL_STAGES)}, quickstart")
    steps = Steps(ROOT, here(args.data), args.preset, args.extra.split(), sys.executable,
                  "quickstart" if stages == ["quickstart"] else "reproduce")
    work, releases = (here(args.work) if args.work else None), here(args.releases)
    plan = Plan(steps, args.seeds, args.tasks, args.rows, here(args.out), here(args.md), here(args.img), here(args.works),
                here(args.qs_work), args.recal_frames, args.budgets, args.budget_runs, args.train_scenes, args.tag)
    os.chdir(ROOT)  # as the scripts do: every relative path is the repository's (here() resolved the caller's)
    try:
        if stages == ["quickstart"]:
            run_quickstart(args, steps, work, releases)
            return 0
        run_stages(plan, stages)
    except StepError as err:
        get_logger("tools.reproduce").error("%s", err)
        return err.returncode
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
