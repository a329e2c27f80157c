"""How far each rig's camera vectors lie from a trained DepthNet's BatchNorm statistics.

    python tools/camera_zscores.py --config configs/synthetic/lyft2nusc_dg.yaml \
        --checkpoint work_dirs/quickstart/dg/latest.pt [key=value ...] [--out zscores.json]

Prints, per domain (source, target), the largest |z| of the 27 camera-vector inputs over the
first val frames and the inputs with the largest (udga.diagnostics). A rig whose cameras
sit thousands of standard deviations from the source statistics feeds the camera MLPs values
they never saw in training; `model.depthnet.camera_norm: scaled` has no such statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import setup_logging  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser, what="run's YAML config (its data section names the rigs)")
    parser.add_argument("--checkpoint", required=True, help="a whole-model checkpoint (latest.pt or a released .pt)")
    parser.add_argument("--frames", type=int, default=4, help="val frames per domain")
    parser.add_argument("--out", default=None, help="also write the result as JSON")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    setup_logging()
    from udga.engine.checkpoint import load_checkpoint
    from udga.diagnostics import camera_zscores
    from udga.engine.schema import load_config

    cfg = load_config(config, overrides)
    ckpt = load_checkpoint(args.checkpoint)
    result = camera_zscores(cfg, ckpt.get("model", ckpt), frames=args.frames)
    for domain, r in result.items():
        largest = ", ".join(f"{k} {v}" for k, v in r["largest"].items())
        print(f"{domain}: max |z| {r['max']:.1f} (largest: {largest})")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
