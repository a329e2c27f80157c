"""Collect evaluated runs into results/synthetic/<table>.json, print a table, render docs/results.md.

    python tools/make_results.py add results/synthetic/quickstart_lyft2nusc.json --row "UDGA 5%" \
        --run work_dirs/quickstart/udga_5pct [--metrics DIR] [--no-adapters DIR] [--wall 63.2] \
        [--kind main --task lyft2nusc --title "..."] [--domains source target] [--series DG --x 2]
    python tools/make_results.py pending results/synthetic/main_lyft2nusc.json --row "SSF 5%" --command "..."
    python tools/make_results.py print results/synthetic/quickstart_lyft2nusc.json
    python tools/make_results.py render [--results results/synthetic] [--md docs/results.md] [--img docs/img] [--check]
    python tools/make_results.py ship --run work_dirs/quickstart/dg --name lyft2nusc_dg --command "..." \
        [--out results/synthetic/checkpoints]
    python tools/make_results.py unpack results/synthetic/checkpoints/lyft2nusc_dg.pt --run work_dirs/quickstart/dg

`add` reads <run>/env.json (commit, command, parameters), <run>/config.yaml (seed) and the
metrics_<domain>.json of --metrics (default: the run's own final evaluation). `render` writes
docs/results.md from every results file (results/synthetic/notes.md on top) and the PNG plots;
--check instead exits 1 when docs/results.md differs from what the files give. `ship` writes a
finished run's weights as a small released checkpoint (udga.results.release) and lists it with its
SHA-256 in the folder's manifest.json; `unpack` verifies a released file and writes a run directory
(env.json, config.yaml) describing it, for `add`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import run_cli  # noqa: E402
from udga.results.files import add_pending, add_run, render_results  # noqa: E402
from udga.results.release import export_release, unpack_release  # noqa: E402
from udga.results.report import format_text_table  # noqa: E402
from udga.results.store import read_results_file  # noqa: E402
from udga.results.steps import fill_steps  # noqa: E402
from udga.utils import setup_logging  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("add", help="add (or replace) one evaluated run as a table row")
    a.add_argument("file", help="results JSON (created when missing)")
    a.add_argument("--row", required=True, help="row name (Direct Transfer, Oracle, DG, UDGA 5%%, ...)")
    a.add_argument("--run", required=True, help="the run's work dir (env.json, config.yaml)")
    a.add_argument("--metrics", default=None, help="folder with metrics_<domain>.json (default: --run)")
    a.add_argument("--no-adapters", default=None, help="folder with the --no-adapters evaluation (source column)")
    a.add_argument("--wall", type=float, default=None, help="wall time of the run, seconds")
    a.add_argument("--domains", nargs="+", default=["source", "target"], help="domains to read")
    a.add_argument("--kind", choices=["main", "carla", "ablation", "budget", "study", "selection"], help="table kind (new files)")
    a.add_argument("--series", default=None, help="curve tables (kind budget): the method this row belongs to, e.g. DG")
    a.add_argument("--x", type=float, default=None, help="curve tables: the row's position on the x axis (budget multiple)")
    a.add_argument("--task", help="task name, e.g. lyft2nusc")
    a.add_argument("--title", help="table title")
    a.add_argument("--note", help="a sentence printed under the title")
    q = sub.add_parser("pending", help="list a row that has not been run, with the command that makes it")
    q.add_argument("file")
    q.add_argument("--row", required=True)
    q.add_argument("--command", required=True)
    r = sub.add_parser("print", help="print a results file as a text table")
    r.add_argument("file")
    m = sub.add_parser("render", help="write docs/results.md and the plots from the results files")
    m.add_argument("--results", default="results/synthetic", help="folder of results JSON files")
    m.add_argument("--md", default="docs/results.md", help="markdown output")
    m.add_argument("--img", default="docs/img", help="folder for the PNG plots")
    m.add_argument("--check", action="store_true", help="compare with --md instead of writing (exit 1 when stale)")
    s = sub.add_parser("ship", help="release a finished run's weights (small, with SHA-256) for the quickstart")
    s.add_argument("--run", required=True, help="the finished training run's work dir")
    s.add_argument("--name", required=True, help="release name, e.g. lyft2nusc_dg")
    s.add_argument("--command", required=True, help="the command that made the run")
    s.add_argument("--out", default="results/synthetic/checkpoints", help="release folder (with manifest.json)")
    st = sub.add_parser("steps", help="add each record's optimizer steps, recomputed from its command, where it lacks them")
    st.add_argument("files", nargs="+", help="results files (results/synthetic/released_*.json)")
    u = sub.add_parser("unpack", help="verify a released checkpoint and write a run dir (env.json, config.yaml)")
    u.add_argument("checkpoint")
    u.add_argument("--run", required=True, help="run directory to write")
    return p


def cmd_ship(args: argparse.Namespace) -> int:
    entry = export_release(args.run, args.out, args.name, args.command)
    print(f"[results] released {args.out}/{entry['file']} ({entry['bytes'] / 1e6:.1f} MB, sha256 {entry['sha256']})")
    return 0


def cmd_unpack(args: argparse.Namespace) -> int:
    unpack_release(args.checkpoint, args.run)
    print(f"[results] {args.checkpoint}: SHA-256 verified; run description written to {args.run}")
    return 0


def cmd_add(args: argparse.Namespace) -> int:
    add_run(args.file, args.row, args.run, metrics=args.metrics, no_adapters=args.no_adapters, wall=args.wall,
            domains=args.domains, series=args.series, x=args.x, kind=args.kind, task=args.task, title=args.title,
            note=args.note)
    return 0


def cmd_pending(args: argparse.Namespace) -> int:
    add_pending(args.file, args.row, args.command)
    return 0


def cmd_steps(args: argparse.Namespace) -> int:
    for file in args.files:
        print(f"[results] {file}: steps added to {fill_steps(file)} records")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    ok, message = render_results(args.results, args.md, args.img, check=args.check)
    print(message)
    return 0 if ok else 1


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging()
    if args.cmd == "print":
        print(format_text_table(read_results_file(args.file)))
        return 0
    return {"add": cmd_add, "pending": cmd_pending, "render": cmd_render, "ship": cmd_ship,
            "unpack": cmd_unpack, "steps": cmd_steps}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(run_cli(main))
