#!/usr/bin/env bash
# The truth test's tables of docs/results.md ("L_ov's truth test"): every L_ov form and L_p on the demo world with
# its true depth, today's DG config and the truth-minimal L_ov (methods/ovfix.yaml), both synthetic tasks.
#   bash scripts/truth_tables.sh        (about 40 min on 2 cores; writes results/synthetic/truth/*.json)
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-data/synthetic_depth}
PY=${PYTHON:-python3}
[ -f "$DATA/nusc_height/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "$DATA" --preset demo --rigs lyft,nusc,nusc_height --save-depth
OUT=results/synthetic/truth
mkdir -p "$OUT"
L2N="data.source.root=$DATA/lyft data.target.root=$DATA/nusc"
N2H="data.source.root=$DATA/nusc data.target.root=$DATA/nusc_height"
run() { local name=$1; shift; "$PY" tools/depth_truth.py "$@" --frames 6 --json "$OUT/$name.json"; }
OV=--terms=ov,ov_spatial,ov_temporal
STATIC=loss.overlap.static_temporal=true
run lyft2nusc_dg configs/synthetic/lyft2nusc_dg.yaml $L2N
run lyft2nusc_dg_ovfix configs/synthetic/lyft2nusc_dg_ovfix.yaml $L2N
run nusc2nusc_height_dg_ovfix configs/synthetic/nusc2nusc_height_dg_ovfix.yaml $N2H $OV
run lyft2nusc_ovfix_distribution configs/synthetic/lyft2nusc_dg_ovfix.yaml $L2N loss.overlap.form=distribution $OV
run lyft2nusc_logits configs/synthetic/lyft2nusc_dg.yaml $L2N loss.overlap.form=logits $OV
run lyft2nusc_ovrobust_log0.02 configs/synthetic/lyft2nusc_dg_ovrobust.yaml $L2N $OV
run lyft2nusc_ovrobust_log0.05 configs/synthetic/lyft2nusc_dg.yaml $L2N $STATIC loss.overlap.robust=log loss.overlap.robust_scale=0.05 $OV
run lyft2nusc_ovrobust_log0.1 configs/synthetic/lyft2nusc_dg.yaml $L2N $STATIC loss.overlap.robust=log loss.overlap.robust_scale=0.1 $OV
run lyft2nusc_ovrobust_truncated0.15 configs/synthetic/lyft2nusc_dg.yaml $L2N $STATIC loss.overlap.robust=truncated loss.overlap.robust_scale=0.15 $OV
