"""The truth test of L_ov and L_p: does the true depth score lowest on real batches of a config?

    python tools/make_synthetic.py --out data/synthetic_depth --preset demo --rigs lyft,nusc --save-depth
    python tools/depth_truth.py configs/synthetic/lyft2nusc_dg.yaml data.source.root=data/synthetic_depth/lyft \
        data.target.root=data/synthetic_depth/nusc [loss.overlap.static_temporal=true ...] [--frames 8] [--json out.json]

For each domain's train split (augmentation on and off) and each logit encoding, every term (L_ov, L_p; all
pairs, spatial only, temporal only) is evaluated by the trainer's own loss function on the true depth and on
wrong hypotheses (scaled x0.6-x1.6, flat 10/20/30 m, a random scale per camera). It prints the margin (the
smallest hypothesis / truth ratio minus 1; > 0: the truth is the strict minimum), the fraction of pixels its
masks keep at the truth and the worst hypothesis
(udga.engine.depth_truth). Exit codes: 0 done, 2 bad input.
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
    add_config_arguments(parser, what="run config whose loss section is tested (its data roots must hold --save-depth worlds)")
    parser.add_argument("--frames", type=int, default=8, help="key frames per domain and augmentation setting")
    parser.add_argument("--domains", default="source,target", help="comma list of source, target")
    parser.add_argument("--terms", default=None, help="comma list of ov, ov_spatial, ov_temporal, p, p_spatial, p_temporal (default all)")
    parser.add_argument("--json", default=None, help="also write the rows here")
    args = parser.parse_intermixed_args(argv)
    config, overrides = config_and_overrides(parser, args)
    setup_logging()
    from udga.engine.depth_truth import truth_runs

    rows = truth_runs(config, overrides, args.domains.split(","), args.frames, terms=args.terms.split(",") if args.terms else None)
    print(f"{'domain':8s} {'aug':5s} {'encoding':9s} {'term':12s} {'at truth':>10s} {'margin':>8s} {'kept':>6s}  worst")
    for r in rows:
        print(f"{r['domain']:8s} {str(r['augment']):5s} {r['encoding']:9s} {r['term']:12s} {r['true']:10.4g} {r['margin']:+8.3f} {r['kept']:6.3f}  {r['worst']}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
