#!/usr/bin/env bash
# The truth test's tables of docs/results.md ("L_ov's truth test"): every L_ov form and L_p on the demo world with
# its true depth, today's DG config and the truth-minimal L_ov (methods/ovfix.yaml), both synthetic tasks.
#   bash scripts/truth_tables.sh        (about 60 min on 2 cores; writes results/synthetic/truth/*.json)
# A table whose file exists is kept (FORCE=1 recomputes every one). The depth-edge rows also use a smaller world at
# 704x396 (data/synthetic_depth_hires: 8 scenes), whose true depth is 2x the 128x352 input of 16x44 depth cells.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-data/synthetic_depth}
PY=${PYTHON:-python3}
[ -f "$DATA/nusc_height/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "$DATA" --preset demo --rigs lyft,nusc,nusc_height --save-depth
OUT=results/synthetic/truth
mkdir -p "$OUT"
L2N="data.source.root=$DATA/lyft data.target.root=$DATA/nusc"
N2H="data.source.root=$DATA/nusc data.target.root=$DATA/nusc_height"
HIRES=${HIRES:-data/synthetic_depth_hires}
[ -f "$HIRES/nusc/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "$HIRES" --preset demo --scenes 8 --val-scenes 2 \
    --width 704 --height 396 --rigs lyft,nusc --save-depth
run() {
    local name=$1; shift
    if [ -f "$OUT/$name.json" ] && [ "${FORCE:-0}" != 1 ]; then echo "kept $OUT/$name.json"; return; fi
    "$PY" tools/depth_truth.py "$@" --frames 6 --json "$OUT/$name.json"
}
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
# Frames without labels (UDGA's unlabelled target): the per-pixel minimum over source views instead of the static mask
MOS=loss.overlap.min_over_sources=true
run lyft2nusc_static configs/synthetic/lyft2nusc_dg.yaml $L2N $STATIC $OV
run lyft2nusc_mos configs/synthetic/lyft2nusc_dg.yaml $L2N $MOS $OV
run lyft2nusc_mos_static configs/synthetic/lyft2nusc_dg.yaml $L2N $MOS $STATIC $OV
run lyft2nusc_mos_log0.02 configs/synthetic/lyft2nusc_dg.yaml $L2N $MOS loss.overlap.robust=log loss.overlap.robust_scale=0.02 $OV
run lyft2nusc_none configs/synthetic/lyft2nusc_dg.yaml $L2N $OV
run lyft2nusc_log0.02 configs/synthetic/lyft2nusc_dg.yaml $L2N loss.overlap.robust=log loss.overlap.robust_scale=0.02 $OV
run nusc2nusc_height_mos_log0.02 configs/synthetic/nusc2nusc_height_dg.yaml $N2H $MOS loss.overlap.robust=log loss.overlap.robust_scale=0.02 $OV
# Depth edges: what edge_tolerance leaves at 8x20 and at 16x44 depth cells (the 704x396 world)
L2NH="data.source.root=$HIRES/lyft data.target.root=$HIRES/nusc"
ROBUST=configs/synthetic/lyft2nusc_dg_ovrobust.yaml
for tol in 0 0.03 0.1; do
    run edges_8x20_tol$tol $ROBUST $L2NH loss.overlap.edge_tolerance=$tol $OV
    run edges_16x44_tol$tol $ROBUST $L2NH "data.input_size=[128,352]" loss.overlap.edge_tolerance=$tol $OV
done
