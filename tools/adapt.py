"""Adapt a pre-trained (DG) model to the target with a few labels: LEDA adapters, SSF or full FT.

    python tools/adapt.py --split 5pct                      # configs/lyft2nusc_udga.yaml on the DG run
    python tools/adapt.py --config configs/synthetic/lyft2nusc_udga.yaml --split 1pct [--base CKPT] [key=value ...]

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

from udga.engine.cli import run_cli, split_overrides  # noqa: E402
from udga.utils import setup_logging  # noqa: E402

DEFAULT_CONFIG = "configs/lyft2nusc_udga.yaml"  # pairs with configs/lyft2nusc_dg.yaml
REPO_ROOT = Path(__file__).resolve().parents[1]


def resolve_config(path: str) -> Path:
    """``path`` as given when it exists; a relative one not found in the current directory is
    looked up under the repository root (so the default works from any directory).

    Raises:
        FileNotFoundError: naming every place looked in.
    """
    given = Path(path)
    if given.is_file():
        return given
    tried = [given.resolve()]
    if not given.is_absolute():
        in_repo = REPO_ROOT / given
        if in_repo.is_file():
            return in_repo
        tried.append(in_repo)
    raise FileNotFoundError(f"config not found: {path} (looked for {' and '.join(str(t) for t in tried)})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=DEFAULT_CONFIG, help=f"adaptation config (default {DEFAULT_CONFIG})")
    parser.add_argument("--split", required=True, help="few-label split: 1pct ... 100pct or a token-list file")
    parser.add_argument("--base", default=None, help="base checkpoint (default: the config's train.init_checkpoint)")
    parser.add_argument("--resume", action="store_true", help="continue the adaptation run from its latest.pt")
    parser.add_argument("--auto-resume", action="store_true", help="resume when latest.pt exists, else start")
    parser.add_argument("--ignore-base-mismatch", action="store_true",
                        help="resume: load the run's adapters even when the base checkpoint changed (a warning)")
    parser.add_argument("--device", default=None, help="shortcut for train.device (cpu, cuda, cuda:N, auto)")
    parser.add_argument("overrides", nargs="*", help="dotted overrides, e.g. optim.lr=1e-3 adapters.method=ssf")
    args = parser.parse_intermixed_args(argv)
    overrides = split_overrides(parser, args.overrides)
    if args.device:
        overrides.append(f"train.device={args.device}")
    try:
        config = resolve_config(args.config)
    except FileNotFoundError as err:
        parser.error(str(err))
    setup_logging()
    from udga.engine.run import adapt

    adapt(str(config), args.split, base=args.base, overrides=overrides,
          resume="auto" if args.auto_resume else args.resume, ignore_base_mismatch=args.ignore_base_mismatch)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
