"""Export a checkpoint for one rig as an ONNX file: the rig's lift-splat geometry becomes graph constants.

    python tools/export.py CONFIG --checkpoint latest.pt --root data/my_rig [--out model.onnx] [key=value ...]
    python tools/export.py CONFIG --checkpoint adapter.pt --base base.pt --root data/my_rig --out my_rig.onnx

--root: the rig_log root of the rig (rig.yaml + frames.jsonl; docs/datasets.md, "Rig and log"); its first
frame (of --split, if given) gives the calibration, through the evaluation's image transform. The graph
takes uint8 RGB images at the network input [1, N, H, W, 3] (it normalises inside) and returns the
CenterPoint head's maps (task<t>.heatmap, .reg, .height, .dim, .rot); the rig fingerprint, the cameras'
preprocessing (resize, crop, undistortion), the decoding settings, the config and the sources are in the
file's metadata. udga.deploy.runtime.Runtime runs it without torch (numpy, OpenCV, onnxruntime; also
tools/infer.py --onnx), udga.deploy.onnx_detector.OnnxDetector on udga's batches; both
refuse any other calibration (exact to 1e-6, cameras matched by name). Needs the deploy extra:
pip install -e ".[deploy]". The file is run once in ONNX Runtime against PyTorch on that frame before it is
kept: a largest head-map difference above --max-diff (default 1e-4) exits 2 and leaves no file (--no-check
skips the run and keeps the file unchecked).
Exit code 2 on bad input or a disagreeing export (one line; --debug shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import setup_logging  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p, what="run's YAML config")
    p.add_argument("--checkpoint", required=True, help="whole-model checkpoint (latest.pt) or adapter.pt (with --base)")
    p.add_argument("--base", help="base checkpoint of an adapter checkpoint")
    p.add_argument("--root", required=True, metavar="DIR", help="rig_log root of the rig to export for")
    p.add_argument("--split", help="a splits.yaml key of the root (default: every log)")
    p.add_argument("--out", default="work_dirs/export/model.onnx", help="ONNX file to write (default work_dirs/export/model.onnx)")
    p.add_argument("--opset", type=int, help="ONNX opset (>= 16: ScatterND's reduction; default udga.deploy.export.OPSET, 17)")
    p.add_argument("--ignore-base-mismatch", action="store_true", help="load adapters trained on another base (a warning)")
    p.add_argument("--max-diff", type=float,
                   help="largest |ONNX Runtime - PyTorch| over the head maps to keep the file (default udga.deploy.export.MAX_DIFF, "
                        "1e-4); above: exit 2, no file")
    p.add_argument("--no-check", action="store_true", help="do not compare ONNX Runtime with PyTorch after writing")
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    if args.max_diff is not None and not args.max_diff >= 0:
        parser.error(f"--max-diff {args.max_diff}: a threshold >= 0")
    setup_logging()
    from udga.deploy.export import export_onnx

    summary = export_onnx(config, args.root, args.out, args.checkpoint, base=args.base, overrides=overrides,
                          split=args.split, ignore_base_mismatch=args.ignore_base_mismatch, check=not args.no_check,
                          opset=args.opset, max_diff=args.max_diff)
    print(f"export: {summary.line()}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
