"""Adapt a pre-trained (DG) model to the target with a few labels: LEDA adapters, SSF or full FT.

    python tools/adapt.py --split 5pct                      # configs/lyft2nusc_udga.yaml on the DG run
    python tools/adapt.py configs/synthetic/lyft2nusc_udga.yaml --split 1pct [--base CKPT] [key=value ...]

--split: 1pct, 5pct, 10pct, 25pct, 50pct, 100pct, or a token-list file (.json/.txt): the few-label
split is this argument, not a config key (data.few_label.by / .seed say how a fraction is drawn).
--base defaults to the config's train.init_checkpoint (the DG run's latest.pt); the base file
is never written. Writes to train.work_dir when given (exactly that folder), else to
work_dirs/<config stem>_<split>/: adapter.pt (adapters only, with the base's
SHA-256), latest.pt, log.jsonl, tb/, metrics*.json, config.yaml, env.json, splits/.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import setup_logging  # noqa: E402

DEFAULT_CONFIG = "configs/lyft2nusc_udga.yaml"  # pairs with configs/lyft2nusc_dg.yaml
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser, default=DEFAULT_CONFIG, what="adaptation config")
    parser.add_argument("--split", required=True, help="few-label split: 1pct ... 100pct or a token-list file")
    parser.add_argument("--base", default=None, help="base checkpoint (default: the config's train.init_checkpoint)")
    parser.add_argument("--resume", action="store_true", help="continue the adaptation run from its latest.pt")
    parser.add_argument("--auto-resume", action="store_true", help="resume when latest.pt exists, else start")
    parser.add_argument("--ignore-base-mismatch", action="store_true",
                        help="resume: load the run's adapters even when the base checkpoint changed (a warning)")
    parser.add_argument("--device", default=None, help="shortcut for train.device (cpu, cuda, cuda:N, auto)")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    if args.device:
        overrides.append(f"train.device={args.device}")
    setup_logging()
    from udga.engine.run import adapt

    adapt(config, args.split, base=args.base, overrides=overrides,
          resume="auto" if args.auto_resume else args.resume, ignore_base_mismatch=args.ignore_base_mismatch)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
