"""The Python side of scripts/gpu_check.sh (run that script, not this file, to check a GPU).

    python tools/gpu_check.py env > WORK/env.json          # torch, CUDA, the GPU, ... as JSON
    python tools/gpu_check.py report --work WORK --out DIR # the table on stdout, DIR/gpu_check.json

``report`` exits 0 when every step passed and 1 otherwise (udga.benchmarks.gpu_check).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.benchmarks import gpu_check  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    sub.add_parser("env", help="print the environment as JSON")
    rep = sub.add_parser("report", help="read the steps' files, print the table, write gpu_check.json")
    rep.add_argument("--work", required=True, help="the folder the steps wrote into")
    rep.add_argument("--out", required=True, help="folder of gpu_check.json")
    rep.add_argument("--command", default="bash scripts/gpu_check.sh", help="the command line recorded in the JSON")
    args = parser.parse_args(argv)
    if args.cmd == "env":
        sys.stdout.write(json.dumps(gpu_check.environment(), indent=1) + "\n")
        return 0
    if not Path(args.work).is_dir():
        parser.error(f"--work {args.work} is not a folder")
    report = gpu_check.build_report(args.work, args.command)
    sys.stdout.write(gpu_check.render_table(report))
    path = gpu_check.write_report(report, args.out)
    sys.stderr.write(f"gpu_check: wrote {path}\n")
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
