"""Convert splits of a dataset (nuScenes schema by default) into the plain rig-and-log format.

    python tools/convert.py --root data/synthetic/nusc --splits train,val      # --out defaults to --root
    python tools/convert.py --root data/my_car --version v1.0-trainval --splits train,val --out data/my_rig --copy-images

--root: a nuScenes-schema set of ONE car whose sample_data share the key frame's ego pose (the synthetic
world, a team's own logs written in that schema). The real nuScenes and Lyft sets do not convert: several
cars with their own calibrations, each camera with its own ego pose (docs/datasets.md, "Rig and log").

Writes rig.yaml (from the first frame's cameras; a calibration that changes across frames is
refused), frames.jsonl, labels.jsonl and splits.yaml (docs/datasets.md, "Rig and log"). Images are
referenced relative to --out, or copied under it with --copy-images (OUT/images/<log>/<camera>/; two
images for one file are refused before anything is written). LiDAR is not converted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from udga.data.formats import FORMATS  # noqa: E402
from udga.data.formats.rig_log_write import convert_to_rig_log  # noqa: E402
from udga.engine.cli import run_cli  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--from", dest="fmt", default="nuscenes", choices=[f for f in FORMATS if f != "rig_log"],
                   help="format of the dataset to convert (default nuscenes)")
    p.add_argument("--root", required=True, help="dataset root")
    p.add_argument("--version", default="v1.0-trainval", help="table folder under --root (nuScenes schema)")
    p.add_argument("--splits", default="train,val", help="comma-separated splits to convert (names or scene-list files)")
    p.add_argument("--out", default=None, help="rig-and-log root to write (default: --root, beside its tables)")
    p.add_argument("--ego-z-offset", type=float, default=0.0,
                   help="metres to add to ego z so z = 0 is the road (written into rig.yaml)")
    p.add_argument("--cameras", default=None, help="comma-separated cameras in order (default: all of the dataset's)")
    p.add_argument("--copy-images", action="store_true", help="copy the images to OUT/images/<log>/<camera>/")
    p.add_argument("--overwrite", action="store_true", help="replace existing rig-and-log files in --out")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    setup_logging()
    splits = [s.strip() for s in args.splits.split(",") if s.strip()]
    cameras = [c.strip() for c in args.cameras.split(",") if c.strip()] if args.cameras else None
    summary = convert_to_rig_log(args.fmt, args.root, args.version, splits, args.out or args.root,
                                 ego_z_offset=args.ego_z_offset, cameras=cameras, copy_images=args.copy_images,
                                 overwrite=args.overwrite)
    get_logger("tools.convert").info("%s: %d frames (%s), %d logs, %d boxes", summary["root"], summary["frames"],
                                     ", ".join(f"{k}: {v}" for k, v in summary["splits"].items()), summary["logs"], summary["boxes"])
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))  # bad input (a changing calibration, an unknown split): one line, exit code 2
