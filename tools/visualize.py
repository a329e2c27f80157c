"""Render one frame: multi-view images with GT (green) and predicted (red) boxes, a BEV plot,
predicted depth next to the LiDAR depth, and a .glb scene (LiDAR points, boxes, camera frustums).

    python tools/visualize.py --config configs/synthetic/lyft2nusc_dg.yaml \
        --checkpoint work_dirs/synthetic/lyft2nusc_dg/latest.pt --domain target --index 0 --out vis/
    python tools/visualize.py --config C                      # GT only (no checkpoint)
An adapter checkpoint (adapter.pt or an adaptation run's latest.pt) loads on its base (--base to
override; --no-adapters draws the base alone).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser, what="YAML config (data and model sections are used)")
    parser.add_argument("--checkpoint", default=None, help="model, adaptation or adapter checkpoint (optional)")
    parser.add_argument("--base", default=None, help="base checkpoint of an adapter checkpoint")
    parser.add_argument("--no-adapters", action="store_true", help="draw the base model without its adapters")
    parser.add_argument("--domain", default="target", choices=["source", "target"], help="which dataset")
    parser.add_argument("--split", default="val", help="split name (val, train) or a scene-list file")
    parser.add_argument("--index", type=int, default=0, help="frame index in the split")
    parser.add_argument("--frame", default=None, help="frame id (sample token); overrides --index")
    parser.add_argument("--out", default="work_dirs/vis", help="output folder")
    parser.add_argument("--no-glb", action="store_true", help="skip the .glb scene")
    parser.add_argument("--ignore-base-mismatch", action="store_true",
                        help="load adapters trained on a different base checkpoint anyway (a warning instead of the error)")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    setup_logging()
    from udga.engine.visualize import visualize_frame

    files = visualize_frame(config, args.checkpoint, overrides, args.domain, args.split, args.index, args.frame,
                            args.out, args.base, args.no_adapters, glb=not args.no_glb,
                            ignore_base_mismatch=args.ignore_base_mismatch)
    for path in files:
        get_logger("tools.visualize").info("wrote %s", path)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
