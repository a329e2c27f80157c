#!/usr/bin/env bash
# The paper's tables on the synthetic world, CPU scale (about 3 h on 2 cores for everything):
#   bash scripts/reproduce_synthetic.sh
# - main tables (Tab. "UDGA2" / Fig. 1) on synthetic lyft -> nusc and nusc -> nusc_height: Direct
#   Transfer, Oracle, DG, UDGA 1/5/10 %, Full FT 5 %, Adapter 1/5 %, SSF 1/5 % (DT, Oracle, DG and
#   UDGA 5 % for every seed of SEEDS, the other rows for the first seed);
# - the CARLA-study table (Tab. "carla_exp"): one model trained on `nusc` (the lyft2nusc Oracle run,
#   i.e. the DT recipe on nusc's train split), evaluated on nusc, nusc_pitch, nusc_height and nusc_all;
# - the DG ablation (Tab. "ab_depth") on lyft -> nusc, every seed: L_d; L_d + L_ov + L_p; L_ov; L_ov + L_p; L_ov + L_p + ext aug;
# - stage budget: DT, DG and L_ov at BUDGETS (1 2 4) x the main table's training frames, same val frames (every seed);
# - stage resolution (not in the default STAGES): DT and DG with 8x20 and 16x44 depth cells (64x160 and 128x352 inputs), every seed;
# - stage camnorm: DT, DG and UDGA 5 % again with model.depthnet.camera_norm=scaled (every task, first seed);
# - stage orientation (not in the default STAGES): the Oracle with BEVDepth's flips, mirror-consistent flips, no
#   flips and the view-angle head, on nusc val and on a turned-car copy of it (docs/results.md, orientation study);
# - stage dgselect (not in the default STAGES): the DG recipe's candidates (temporal pairs, L_p resolution and masks,
#   λ_p, the L_ov form), chosen on the source val split;
# - stage bfselect (not in the default STAGES): the BEVFormer CPU preset's schedule candidates for Direct Transfer
#   (epochs, BEV queries, lr), chosen on the source val split;
# - stage bevformer (not in the default STAGES): UDGA on the BEVFormer-style detector, synthetic nusc -> lyft
#   (Oracle, Direct Transfer, Full FT 100 %, Ours 50 % and 100 %: LayerNorm adapters), every seed;
# - stage ship: lyft2nusc runs released for scripts/quickstart.sh (weights only, ~5.6 MB each, SHA-256 in
#   results/synthetic/checkpoints/manifest.json): the Oracle and paper-text DG of the first seed, DT and the released
#   recipe's DG of the seed whose source-val NDS* is the median of SEEDS;
# - results/synthetic/<table>.json (raw metrics, config, seed, commit, wall time of every row),
#   docs/results.md and docs/img/*.png generated from them (tools/make_results.py render), and one
#   qualitative multi-view PNG (tools/visualize.py).
# Every finished run is reused. Rows not yet run stay listed as pending with this command.
# The stages are `python tools/reproduce.py STAGE ...` (udga/experiments/reproduce.py, studies.py); this
# script maps the environment below onto its options.
# Environment: PYTHON, DATA (data/synthetic), SEEDS ("0 1"), TASKS ("lyft2nusc nusc2nusc_height"),
# STAGES ("main carla ablation budget camnorm ship render"), ROWS (all; headline: only DT, Oracle, DG, UDGA 5 %; or those plus a comma list, e.g. "Full FT 5%,UDGA 10%"), EXTRA (overrides for every run), PRESET (demo), and the
# output places OUT (results/synthetic), MD (docs/results.md), IMG (docs/img), WORKS (work_dirs/synthetic), QS_WORK.
# The runs of lyft2nusc seed 0 live in work_dirs/quickstart (the quickstart makes the same four).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC2086  # the lists are meant to split into words
exec "${PYTHON:-python3}" tools/reproduce.py ${STAGES:-main carla ablation budget camnorm ship render} \
  --data "${DATA:-data/synthetic}" --preset "${PRESET:-demo}" --seeds ${SEEDS:-0 1} --tasks ${TASKS:-lyft2nusc nusc2nusc_height} \
  --rows "${ROWS:-all}" --extra "${EXTRA:-}" --out "${OUT:-results/synthetic}" --md "${MD:-docs/results.md}" \
  --img "${IMG:-docs/img}" --works "${WORKS:-work_dirs/synthetic}" --qs-work "${QS_WORK:-work_dirs/quickstart}" \
  --recal-frames "${RECAL_FRAMES:-36}" --budgets ${BUDGETS:-1 2 4} --budget-runs ${BUDGET_RUNS:-dt dg dg_ov} \
  --train-scenes "${TRAIN_SCENES:-18}"
