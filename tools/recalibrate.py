"""Re-estimate a trained model's BatchNorm statistics on unlabelled target frames (AdaBN; beyond the paper).

    python tools/recalibrate.py --config configs/synthetic/lyft2nusc_dt.yaml \
        --base work_dirs/synthetic/lyft2nusc_dt/latest.pt --frames 36 --out work_dirs/recal/lyft2nusc_dt.pt [key=value ...]
    python tools/eval.py --config configs/synthetic/lyft2nusc_dt.yaml --checkpoint work_dirs/recal/lyft2nusc_dt.pt \
        --base work_dirs/synthetic/lyft2nusc_dt/latest.pt        # "DT + recal" (zero labels); --no-adapters: the base

Runs the base over --frames frames of the target's train split (evaluation transform; no labels
are read) and writes only the new running statistics, with the base's SHA-256 (udga.engine.recalibrate).
For adaptation, `adapters.recalibrate_frames=N` does the same before training the adapters.
Exit codes: 0 done, 2 bad input.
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
    add_config_arguments(parser, what="base run's YAML config (its data.target names the frames)")
    parser.add_argument("--base", required=True, help="the whole-model checkpoint to recalibrate (latest.pt or a released .pt)")
    parser.add_argument("--frames", type=int, default=36, help="unlabelled target train frames, spread over the split")
    parser.add_argument("--out", required=True, help="the statistics file to write")
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: train.device)")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    setup_logging()
    from udga.engine.recalibrate import recalibrate_checkpoint

    out = recalibrate_checkpoint(config, args.base, args.frames, args.out, overrides, args.device)
    print(f"recalibrated statistics: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
