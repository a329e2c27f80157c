"""Write the synthetic multi-rig world as nuScenes roots: DIR/<rig>/v1.0-trainval/...

    python tools/make_synthetic.py --out data/synthetic --rigs nusc,nusc_height --scenes 4 --frames 6 --seed 0
    python tools/make_synthetic.py --out data/synthetic --preset demo
    python tools/make_synthetic.py --out data/synthetic --preset demo --format rig_log   # also rig.yaml, frames.jsonl, ...

With --format rig_log each root also gets the rig-and-log files (docs/datasets.md), converted from
its tables and pointing at the same images: read it with format: rig_log (no LiDAR) or nuscenes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from udga.data.formats.rig_log_write import convert_to_rig_log  # noqa: E402
from udga.data.synthetic import available_rigs, generate, get_preset  # noqa: E402
from udga.data.synthetic.presets import PRESETS, Preset  # noqa: E402
from udga.data.synthetic.writer import VERSION  # noqa: E402
from udga.engine.cli import run_cli  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402

NO_PRESET = Preset(scenes=0, frames=0, width=400, height=225, rigs=("nusc",))  # defaults without --preset


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output folder; one nuScenes root per rig is written under it")
    p.add_argument("--rigs", default=None, help=f"comma-separated rig names or YAML paths (available: {', '.join(available_rigs())})")
    p.add_argument("--preset", default=None, help=f"named sizes ({', '.join(sorted(PRESETS))}); explicit flags override it")
    p.add_argument("--scenes", type=int, default=None, help="number of scenes")
    p.add_argument("--val-scenes", type=int, default=None, help="scenes held out for val, the last ones (default: the preset's, or a quarter)")
    p.add_argument("--extra-train-scenes", type=int, default=0,
                   help="render this many more scenes into train only; val stays that of --scenes (training-budget studies)")
    p.add_argument("--frames", type=int, default=None, help="key frames per scene (2 Hz)")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    p.add_argument("--width", type=int, default=None, help="image width, pixels (intrinsics scale with it; default 400 or the preset's)")
    p.add_argument("--height", type=int, default=None, help="image height, pixels (default 225 or the preset's)")
    p.add_argument("--save-depth", action="store_true", help="also write the true per-pixel depth as depth/<CHANNEL>/*.npz")
    p.add_argument("--turn-cars", action="store_true", help="diagnostic world: every car turned by pi (driving backwards)")
    p.add_argument("--workers", type=int, default=1, help="parallel scene processes")
    p.add_argument("--format", default="nuscenes", choices=["nuscenes", "rig_log"],
                   help="rig_log: also write each root in the rig-and-log format (beside its nuScenes tables, same images)")
    return p.parse_args(argv)


def _nonempty_splits(root: str) -> list[str]:
    """The split names of a generated root's splits.json that list at least one scene."""
    with open(Path(root) / VERSION / "splits.json", encoding="utf-8") as f:
        return [name for name, scenes in json.load(f).items() if scenes]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    setup_logging()
    log = get_logger("tools.make_synthetic")
    preset = get_preset(args.preset) if args.preset else NO_PRESET
    pick = lambda value, default: default if value is None else value  # noqa: E731
    if args.preset is None and (args.scenes is None or args.frames is None):
        raise ValueError("give --scenes and --frames, or a --preset")
    rigs = args.rigs.split(",") if args.rigs else list(preset.rigs)
    start = time.time()
    summary = generate(
        args.out, [r.strip() for r in rigs if r.strip()], scenes=pick(args.scenes, preset.scenes),
        frames=pick(args.frames, preset.frames), seed=args.seed, width=pick(args.width, preset.width),
        height=pick(args.height, preset.height), save_depth=args.save_depth, workers=args.workers,
        val_scenes=pick(args.val_scenes, preset.val_scenes), turn_cars=args.turn_cars, extra_train_scenes=args.extra_train_scenes,
    )
    for rig, root in summary["roots"].items():
        log.info("%s: %s (%d samples, %d annotations)", rig, root, summary["tables"][rig]["sample"], summary["tables"][rig]["sample_annotation"])
        if args.format == "rig_log":
            convert_to_rig_log("nuscenes", root, VERSION, _nonempty_splits(root), root, overwrite=True)  # the root was just rewritten
    log.info("done in %.1f s", time.time() - start)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))  # unknown rig / preset, bad sizes: one line listing the choices, exit code 2
