"""Score detections with NDS*, mAP and the TP errors (the nuScenes devkit algorithm).

Results mode (no model): score a nuScenes results JSON against a dataset's annotations.

    python tools/eval.py --results R.json --data-root D [--version v1.0-trainval]
        [--format nuscenes] [--split val] [--range square|radial] [--classes car]
        [--out metrics.json] [--dt M.json --oracle M.json] [--allow-missing]

Model mode: predict with a checkpoint on each configured domain's split, then score.

    python tools/eval.py C.yaml --checkpoint P.pt [key=value ...] [--split val]         (or --config C.yaml)
        [--domains target] [--out-dir D] [--dt M.json --oracle M.json] [--base B.pt] [--no-adapters]
        [--ignore-base-mismatch] [--bank DIR [--strict]]     (--bank: --checkpoint is the base, each rig its adapter)
Model mode writes results_<domain>.json, metrics_<domain>.json and metrics.json to --out-dir, by
default <work dir>/eval_<split>[_no_adapters] with the config's train.work_dir (or its default
work_dirs/<config stem>), never beside the checkpoint. Exit code 2 on bad input (one line naming the
key, frame or file; --debug shows the traceback).

Both modes score through ``udga.evaluation.runner.score`` with 95 % scene-bootstrap intervals
``[lo, hi]`` (Closed Gap paired); model mode adds the depth metrics against LiDAR.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.config.loader import apply_overrides, from_tree  # noqa: E402
from udga.engine.cli import add_config_arguments, config_and_overrides, names_config, run_cli  # noqa: E402
from udga.evaluation.config import EvalConfig  # noqa: E402
from udga.evaluation.metrics import build_protocol, format_table  # noqa: E402
from udga.evaluation.results_io import read_json  # noqa: E402
from udga.evaluation.runner import BootstrapSettings, load_ground_truth, score_results_file  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    """The evaluation options shared by results mode and model mode."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", help="nuScenes detection results JSON (global frame) to score")
    p.add_argument("--data-root", help="dataset root with the annotations")
    p.add_argument("--version", default="v1.0-trainval", help="table folder (nuScenes schema) or Waymo split folder")
    p.add_argument("--format", default="nuscenes", choices=["nuscenes", "lyft", "waymo", "rig_log"], help="dataset reader")
    p.add_argument("--split", default="val", help="split name or scene-list file")
    p.add_argument("--class-map", help="JSON file raw category -> unified class (default: the devkit's nuScenes map + data.class_map default)")
    d = EvalConfig()  # protocol switches override the eval config section only where given
    p.add_argument("--range", choices=["square", "radial"], help=f"square |x|,|y| <= d or radial < d (default {d.range})")
    p.add_argument("--max-dist", type=float, help=f"d in metres (default {d.max_dist})")
    p.add_argument("--classes", nargs="+", help=f"classes to score, space or comma separated (default {d.classes})")
    p.add_argument("--no-filter-empty-gt", action="store_true", help="keep GT boxes with zero LiDAR points")
    p.add_argument("--bootstrap-draws", type=int, help=f"scene-bootstrap resamples for the 95 %% intervals, 0 for none (default {d.bootstrap_draws})")
    p.add_argument("--bootstrap-seed", type=int, help=f"seed of the resamples (default {d.bootstrap_seed}); equal seeds pair models")
    p.add_argument("--out", help="write the metrics JSON here")
    p.add_argument("--dt", help="Direct Transfer metrics JSON (for Closed Gap)")
    p.add_argument("--oracle", help="Oracle metrics JSON (for Closed Gap)")
    p.add_argument("--allow-missing", action="store_true", help="score frames missing from the results as empty")
    p.add_argument("--allow-protocol-mismatch", action="store_true",
                   help="compute Closed Gap even when --dt/--oracle were scored under another protocol (a warning)")
    p.add_argument("--checkpoint", help="model mode: full checkpoint, or adapter-only checkpoint (see --base)")
    p.add_argument("--base", help="model mode: base checkpoint of an adapter-only checkpoint")
    p.add_argument("--no-adapters", action="store_true", help="model mode: evaluate the base model without its adapters")
    p.add_argument("--bank", help="model mode: folder of adapter.pt files keyed by rig (--checkpoint: the base)")
    p.add_argument("--strict", action="store_true", help="model mode, --bank: a rig not in the bank is an error")
    p.add_argument("--ignore-base-mismatch", action="store_true", help="model mode: load adapters trained on another base (a warning)")
    p.add_argument("--domains", nargs="+", choices=["source", "target"], help="model mode: domains to score (default: all configured)")
    p.add_argument("--probe", choices=["zero_images", "roll_cameras"],
                   help="model mode: score altered inputs, black images (the box prior alone) or each image with the next "
                        "camera's calibration (what the geometry is worth); default out dir eval_<split>_<probe>")
    p.add_argument("--out-dir", help="model mode: folder for results/metrics (default: <the config's work dir>/eval_<split>, "
                                     "never beside the checkpoint)")
    add_config_arguments(p, what="model mode: the run's YAML config")
    return p


def protocol_overrides(args: argparse.Namespace) -> list[str]:
    """The protocol and bootstrap switches as ``eval.*`` config overrides: the one mapping of the
    flags, applied to the run's config in model mode and to the ``eval`` defaults in results mode."""
    out = []
    if args.classes:
        out.append("eval.classes=[" + ",".join(c for item in args.classes for c in item.split(",") if c) + "]")
    for flag in ("range", "max_dist", "bootstrap_draws", "bootstrap_seed"):
        if getattr(args, flag) is not None:
            out.append(f"eval.{flag}={getattr(args, flag)}")
    if args.no_filter_empty_gt:
        out.append("eval.filter_empty_gt=false")
    return out


def model_mode(args: argparse.Namespace, parser: argparse.ArgumentParser, config: str, overrides: list[str]) -> int:
    from udga.engine.evaluate import evaluate_checkpoint

    if args.results or args.data_root or args.out or args.allow_missing:
        parser.error("--results/--data-root/--out/--allow-missing belong to results mode, not --config/--checkpoint")
    overrides = [*overrides, *protocol_overrides(args)]
    results = evaluate_checkpoint(config, args.checkpoint, overrides, split=args.split, domains=args.domains,
                                  out_dir=args.out_dir, dt=args.dt, oracle=args.oracle,
                                  no_adapters=args.no_adapters, base=args.base,
                                  ignore_base_mismatch=args.ignore_base_mismatch,
                                  allow_protocol_mismatch=args.allow_protocol_mismatch, probe=args.probe,
                                  bank=args.bank, strict=args.strict)
    for name, metrics in results.items():
        print(f"== {name}\n{format_table(metrics)}")
    return 0


def results_mode(args: argparse.Namespace, parser: argparse.ArgumentParser, overrides: list[str]) -> int:
    log = get_logger("tools.eval")
    if not args.results or not args.data_root:
        parser.error("results mode needs --results and --data-root (or --config and --checkpoint for model mode)")
    if overrides:
        parser.error(f"config overrides {overrides} need model mode (CONFIG --checkpoint P)")
    if not Path(args.results).is_file():
        raise FileNotFoundError(f"results file not found: {args.results}")
    tree = apply_overrides({}, [o.removeprefix("eval.") for o in protocol_overrides(args)])
    eval_cfg = from_tree(EvalConfig, tree)
    protocol = build_protocol(eval_cfg)
    class_map = read_json(args.class_map, "class map") if args.class_map else None
    gt, poses, scenes = load_ground_truth(args.format, args.data_root, args.version, args.split, class_map=class_map)
    log.info("%d frames of split %s loaded from %s", len(gt), args.split, args.data_root)
    boot = BootstrapSettings.from_config(eval_cfg)
    metrics = score_results_file(args.results, gt, poses, protocol, allow_missing=args.allow_missing,
                                 dt=args.dt, oracle=args.oracle, out=args.out,
                                 allow_protocol_mismatch=args.allow_protocol_mismatch, scenes=scenes, bootstrap=boot)
    print(format_table(metrics))
    if args.out is None:
        print(json.dumps({k: metrics[k] for k in ("nds_star", "mAP", "mATE", "mASE", "mAOE")}))
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_intermixed_args(argv)
    setup_logging()
    if (args.dt is None) != (args.oracle is None):
        parser.error("Closed Gap needs both --dt and --oracle")
    if names_config(args) != bool(args.checkpoint):  # checked before the config is looked up
        parser.error("model mode needs both a config (CONFIG or --config) and --checkpoint")
    config, overrides = config_and_overrides(parser, args, required=False)
    if config:
        return model_mode(args, parser, config, overrides)
    return results_mode(args, parser, overrides)


if __name__ == "__main__":
    sys.exit(run_cli(main))
