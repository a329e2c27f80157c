"""Detect 3D boxes on your own rig's logs: a checkpoint over rig_log roots, no labels, LiDAR or info files.

    python tools/infer.py CONFIG --checkpoint latest.pt --root data/my_rig [--out DIR] [key=value ...]
    python tools/infer.py CONFIG --checkpoint adapter.pt --base base.pt --root data/my_rig
    python tools/infer.py CONFIG --checkpoint base.pt --bank work_dirs/ --root data/rig_a data/rig_b [--strict]
        [--split NAME] [--score-threshold 0.3] [--pictures] [--video] [--fps 2] [--device cpu|cuda]

--root: one or more rig_log roots (rig.yaml + frames.jsonl; docs/datasets.md, "Rig and log"); every log
of each (or the --split key of its splits.yaml). CONFIG: the run's config (the model's input size, classes,
device). --bank DIR: every adapter.pt below DIR with a rig fingerprint (tools/adapt.py writes it); each
root's frames run with the adapter of their rig, an unknown rig with the base model and a warning
(--strict: an error). Writes to --out (default work_dirs/infer), per root <out>/<root folder name>/:
detections.jsonl (one line per frame: ego-frame boxes [x,y,z,l,w,h,yaw], scores, labels, classes),
results_nusc.json (nuScenes results, global frame) when the logs have ego poses, pictures/ and videos/;
<out>/infer.json lists them. Exit code 2 on bad input (one line; --debug shows the traceback).

    python tools/infer.py [CONFIG] --onnx model.onnx --root data/my_rig [--split NAME] [--out DIR] [--threads N]

--onnx: the file of tools/export.py, run without torch (udga.deploy.infer_onnx: numpy, OpenCV, onnxruntime): the same
detections.jsonl and results_nusc.json (model "onnx"), no pictures or videos; a root whose rig.yaml is not the
exported calibration (exact to 1e-6, cameras by name) exits 2, naming the camera and the difference.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.deploy.infer_onnx import wants_onnx  # noqa: E402  (torch-free: --onnx never imports torch)


def build_parser() -> argparse.ArgumentParser:
    from udga.engine.cli import add_config_arguments

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p, what="run's YAML config")
    p.add_argument("--checkpoint", help="whole-model checkpoint (latest.pt), adapter.pt (with --base), or the base with --bank")
    p.add_argument("--base", help="base checkpoint of an adapter checkpoint (or of --bank)")
    p.add_argument("--bank", help="folder of adapter.pt files keyed by their rig fingerprint")
    p.add_argument("--strict", action="store_true", help="with --bank: a rig not in the bank is an error")
    p.add_argument("--root", nargs="+", required=True, metavar="DIR", help="rig_log root(s)")
    p.add_argument("--split", help="a splits.yaml key of each root (default: every log)")
    p.add_argument("--out", default="work_dirs/infer", help="output folder (default work_dirs/infer)")
    p.add_argument("--pictures", action="store_true", help="multi-view and BEV PNGs per frame")
    p.add_argument("--video", action="store_true", help="an MP4 per log (multi-view beside BEV)")
    p.add_argument("--score-threshold", type=float, default=0.3,
                   help="boxes below it are left out of detections.jsonl, pictures and videos, not of results_nusc.json (default 0.3)")
    p.add_argument("--fps", type=float, default=2.0, help="video frame rate (default 2: nuScenes key frames)")
    p.add_argument("--ignore-base-mismatch", action="store_true", help="load adapters trained on another base (a warning)")
    p.add_argument("--device", help="shortcut for train.device (cpu, cuda, cuda:N, auto)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--onnx", metavar="FILE", help="run an exported file without torch (see above)")
    return p


def onnx_main(argv) -> int:
    """The torch-free ``--onnx`` path: its line on stdout, or its error on stderr (exit code 2)."""
    from udga.deploy.infer_onnx import run
    from udga.utils import setup_logging

    setup_logging()
    code, line = run(argv)
    (sys.stdout if code == 0 else sys.stderr).write(line + "\n")
    if code:
        raise SystemExit(code)
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if wants_onnx(argv):
        return onnx_main(argv)
    from udga.engine.cli import config_and_overrides
    from udga.utils import setup_logging

    parser = build_parser()
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    if not args.checkpoint and not (args.bank and args.base):
        parser.error("--checkpoint is needed (or --bank with --base)")
    if args.strict and not args.bank:
        parser.error("--strict belongs to --bank")
    if args.device:
        overrides.append(f"train.device={args.device}")
    setup_logging()
    from udga.deploy.infer import infer

    summary = infer(config, args.root, args.out, args.checkpoint, overrides, base=args.base, bank=args.bank,
                    split=args.split, pictures=args.pictures, video=args.video, strict=args.strict,
                    ignore_base_mismatch=args.ignore_base_mismatch, fps=args.fps,
                    score_threshold=args.score_threshold, progress=not args.no_progress)
    print(f"infer: {summary.line()}")
    return 0


if __name__ == "__main__":
    if wants_onnx(sys.argv[1:]):
        sys.exit(onnx_main(sys.argv[1:]))
    from udga.engine.cli import run_cli

    sys.exit(run_cli(main))
