"""Pre-train a detector on the source domain (Direct Transfer, DG or Oracle, by config).

    python tools/train.py configs/lyft2nusc_dg.yaml [key=value ...] [--resume]
    torchrun --nproc_per_node=K tools/train.py CONFIG ...        # DDP (NCCL on CUDA, gloo on CPU)
    python tools/train.py CONFIG -m loss.overlap_weight=1,5,30 optim.lr=1e-3,2e-3   # a sweep (every pair)

Overrides use hydra's grammar (key=value, lists [a,b], quoted 'strings'); a sweep (key=a,b,
choice(a,b), range(1,4)) needs -m: each point trains into <work_dir>/<point>/, then one table of
the points' source val metrics goes to <work_dir>/sweep.json and sweep.md and is printed.

Writes work_dirs/<config stem>/ (or train.work_dir): config.yaml, env.json, log.jsonl,
tb/ (TensorBoard), metrics*.json, latest.pt and kept iter_*.pt checkpoints.
Exit codes: 0 done, 2 bad input, 3 non-finite loss, 130 interrupted (checkpoint saved).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import setup_logging  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser)
    parser.add_argument("--resume", action="store_true", help="continue from <work_dir>/latest.pt")
    parser.add_argument("--auto-resume", action="store_true", help="resume when latest.pt exists, else start (scripts, pre-emption)")
    parser.add_argument("--device", default=None, help="shortcut for train.device (cpu, cuda, cuda:N, auto)")
    parser.add_argument("-m", "--multirun", action="store_true",
                        help="run every point of the sweeps in the overrides, then print the source-val table")
    parser.add_argument("--dry-run", action="store_true",
                        help="resolve and check the config and the dataset roots, write config.yaml; train nothing")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    if args.device:
        overrides.append(f"train.device={args.device}")
    setup_logging()
    resume = "auto" if args.auto_resume else args.resume
    if args.multirun:
        from udga.experiments.sweep import run_sweep

        table = run_sweep(config, overrides, resume=resume, dry_run=args.dry_run)
        if table:
            print(table)
        return 0
    from udga.engine.run import train

    train(config, overrides, resume=resume, dry_run=args.dry_run)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
