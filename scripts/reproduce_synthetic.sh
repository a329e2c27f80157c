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
# - stage resolution (not in the default STAGES): DT and DG with 16x44 depth cells (128x352 input), first seed;
# - stage camnorm: DT, DG and UDGA 5 % again with model.depthnet.camera_norm=scaled (lyft2nusc);
# - stage orientation (not in the default STAGES): the Oracle with BEVDepth's flips, mirror-consistent flips, no
#   flips and the view-angle head, on nusc val and on a turned-car copy of it (docs/results.md, orientation study);
# - stage dgselect (not in the default STAGES): the DG recipe's candidates (temporal pairs, L_p resolution and masks,
#   λ_p, the L_ov form), chosen on the source val split;
# - stage ship: the lyft2nusc DT, Oracle and DG runs of the first seed released (weights only, ~5.6 MB
#   each, SHA-256 in results/synthetic/checkpoints/manifest.json) for scripts/quickstart.sh;
# - results/synthetic/<table>.json (raw metrics, config, seed, commit, wall time of every row),
#   docs/results.md and docs/img/*.png generated from them (tools/make_results.py render), and one
#   qualitative multi-view PNG (tools/visualize.py).
# Every finished run is reused. Rows not yet run stay listed as pending with this command.
# Environment: PYTHON, DATA (data/synthetic), SEEDS ("0 1"), TASKS ("lyft2nusc nusc2nusc_height"),
# STAGES ("main carla ablation budget camnorm ship render"), ROWS (all; headline: only DT, Oracle, DG, UDGA 5 %; or those plus a comma list, e.g. "Full FT 5%,UDGA 10%"), EXTRA (overrides for every run), PRESET (demo), and the
# output places OUT (results/synthetic), MD (docs/results.md), IMG (docs/img), WORKS (work_dirs/synthetic), QS_WORK.
# The runs of lyft2nusc seed 0 live in work_dirs/quickstart (the quickstart makes the same four).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
DATA=${DATA:-data/synthetic}
SEEDS=${SEEDS:-0 1}
TASKS=${TASKS:-lyft2nusc nusc2nusc_height}
STAGES=${STAGES:-main carla ablation budget camnorm ship render}
PRESET=${PRESET:-demo}
RECAL_FRAMES=${RECAL_FRAMES:-36}  # unlabelled target frames of the "+ recal" rows
BUDGETS=${BUDGETS:-1 2 4}  # stage budget: training-frame multiples of the main table's
BUDGET_RUNS=${BUDGET_RUNS:-dt dg dg_ov}  # stage budget: which of the three (e.g. one per process)
TRAIN_SCENES=${TRAIN_SCENES:-18}  # train scenes of the PRESET (demo: 18); a budget of m adds (m - 1) x this many
OUT=${OUT:-results/synthetic}
MD=${MD:-docs/results.md}
IMG=${IMG:-docs/img}
WORKS=${WORKS:-work_dirs/synthetic}
QS_WORK=${QS_WORK:-work_dirs/quickstart}
read -r -a EXTRA <<< "${EXTRA:-}"
read -r -a SEED_LIST <<< "$SEEDS"
FIRST=${SEED_LIST[0]}
T0=$SECONDS
say() { printf '[reproduce %6ss] %s\n' "$((SECONDS - T0))" "$*"; }
has() { [[ " $STAGES " == *" $1 "* ]]; }
want() { [ "${ROWS:-all}" = all ] || [[ ",${ROWS}," == *",$1,"* ]]; }  # ROWS: all, headline, or a comma list of the other rows
finished() { [ -f "$1/status.json" ] && "$PY" -c 'import json,sys; sys.exit(0 if json.load(open(sys.argv[1])).get("finished") else 1)' "$1/status.json"; }
timed() { local dir=$1 t=$SECONDS; shift; mkdir -p "$dir"; "$@"; echo "$((SECONDS - t))" > "$dir/wall_s.txt"; }
wall() { cat "$1/wall_s.txt" 2>/dev/null || echo 0; }
work_of() { if [ "$1" = lyft2nusc ] && [ "$2" = 0 ]; then echo "$QS_WORK"; else echo "$WORKS/${1}_seed$2"; fi; }
rigs_of() { case "$1" in lyft2nusc) echo "lyft nusc" ;; nusc2nusc_height) echo "nusc nusc_height" ;; esac; }
CMD="bash scripts/reproduce_synthetic.sh"

say "generating the synthetic worlds ($PRESET preset) that are missing"
for rig in lyft nusc nusc_height nusc_pitch nusc_all; do
  [ -f "$DATA/$rig/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "$DATA" --preset "$PRESET" --rigs "$rig" --workers 2
done

# adapt_row <task> <work> <method config> <split> <row name> [overrides]: one few-label adaptation of
# the DG base, as a table row. ROW_BASE (dg), ROW_TAG ("") and ROW_FILE ($OUT/main_<task>.json) pick
# another base run, a suffix for the run's folder and another results file.
adapt_row() {
  local task=$1 W=$2 m=$3 split=$4 row=$5 src tgt
  shift 5  # the rest: overrides of this row
  read -r src tgt <<< "$(rigs_of "$task")"
  local roots=("data.source.root=$DATA/$src" "data.target.root=$DATA/$tgt") cfg="configs/synthetic/${task}_$m.yaml"
  local base="$W/${ROW_BASE:-dg}/latest.pt" dir="$W/$m${ROW_TAG:-}_$split"
  if finished "$dir"; then say "reusing $dir"; else
    say "$task: $row (python tools/adapt.py --config $cfg --split $split --base $base)"
    timed "$dir" "$PY" tools/adapt.py --config "$cfg" --split "$split" --base "$base" "train.work_dir=$dir" \
      "${roots[@]}" "${EXTRA[@]}" "$@" --auto-resume
  fi
  local noad=()
  if [ -f "$dir/adapter.pt" ]; then
    [ -f "$dir/eval_val_no_adapters/metrics_source.json" ] || "$PY" tools/eval.py --config "$cfg" --checkpoint "$dir/adapter.pt" \
      --base "$base" --no-adapters --domains source --out-dir "$dir/eval_val_no_adapters" "${roots[@]}" "${EXTRA[@]}" "$@" > /dev/null
    noad=(--no-adapters "$dir/eval_val_no_adapters")
  fi
  "$PY" tools/make_results.py add "${ROW_FILE:-$OUT/main_$task.json}" --row "$row" --run "$dir" --wall "$(wall "$dir")" "${noad[@]}"
}

recal_rows() {  # recal_rows <task> <work> <file> <seed>: "DT + recal" (zero labels) and "UDGA 5% + recal" (beyond the paper, AdaBN)
  local task=$1 W=$2 file=$3 src tgt
  read -r src tgt <<< "$(rigs_of "$task")"
  local roots=("data.source.root=$DATA/$src" "data.target.root=$DATA/$tgt") cfg=configs/synthetic/${task}_dt.yaml dir=$W/dt_recal
  if [ ! -f "$dir/metrics_target.json" ]; then
    say "$task: DT + recal (python tools/recalibrate.py --config $cfg --base $W/dt/latest.pt --frames $RECAL_FRAMES)"
    "$PY" tools/recalibrate.py --config "$cfg" --base "$W/dt/latest.pt" --frames "$RECAL_FRAMES" --out "$dir/bnstats.pt" \
      "${roots[@]}" "${EXTRA[@]}" > /dev/null
    "$PY" tools/eval.py --config "$cfg" --checkpoint "$dir/bnstats.pt" --base "$W/dt/latest.pt" --out-dir "$dir" \
      "${roots[@]}" "${EXTRA[@]}" > /dev/null
  fi
  "$PY" tools/make_results.py add "$file" --row "DT + recal" --run "$W/dt" --metrics "$dir" --wall "$(wall "$W/dt")"
  ROW_TAG=_recal ROW_FILE=$file adapt_row "$task" "$W" udga 5pct "UDGA 5% + recal" "adapters.recalibrate_frames=$RECAL_FRAMES" "train.seed=$4"
}

main_task() {  # main_task <task>
  local task=$1 src tgt
  read -r src tgt <<< "$(rigs_of "$task")"
  local file=$OUT/main_$task.json title="Main table: synthetic $src -> $tgt (cpu_tiny, CPU)"
  for row in "Direct Transfer" "Oracle" "DG" "UDGA 1%" "UDGA 5%" "UDGA 10%" "Full FT 5%" "Adapter 1%" "Adapter 5%" \
             "SSF 1%" "SSF 5%"; do
    "$PY" tools/make_results.py pending "$file" --row "$row" --command "TASKS=$task STAGES=main $CMD"
  done
  for seed in "${SEED_LIST[@]}"; do
    local W; W=$(work_of "$task" "$seed")
    say "$task seed $seed: DT, Oracle, DG, UDGA 5 % through scripts/quickstart.sh in $W"
    WORK=$W DATA=$DATA TASK=$task PRESET=$PRESET EXTRA="train.seed=$seed ${EXTRA[*]}" bash scripts/quickstart.sh --no-install --from-scratch
    local meta=(--kind main --task "$task" --title "$title")
    "$PY" tools/make_results.py add "$file" --row "Direct Transfer" --run "$W/dt" --wall "$(wall "$W/dt")" "${meta[@]}"
    "$PY" tools/make_results.py add "$file" --row "Oracle" --run "$W/oracle" --wall "$(wall "$W/oracle")"
    "$PY" tools/make_results.py add "$file" --row "DG" --run "$W/dg" --wall "$(wall "$W/dg")"
    "$PY" tools/make_results.py add "$file" --row "UDGA 5%" --run "$W/udga_5pct" --wall "$(wall "$W/udga_5pct")" \
      --no-adapters "$W/udga_5pct/eval_val_no_adapters"
    recal_rows "$task" "$W" "$file" "$seed"
    [ "$seed" = "$FIRST" ] || continue  # the other rows: first seed only
    if want "Full FT 5%"; then adapt_row "$task" "$W" fullft 5pct "Full FT 5%"; fi
    if want "UDGA 1%"; then adapt_row "$task" "$W" udga 1pct "UDGA 1%" data.batch_size=1; fi  # 1 % of 144 frames is 1 frame
    if want "SSF 5%"; then adapt_row "$task" "$W" ssf 5pct "SSF 5%"; fi
    if want "Adapter 5%"; then adapt_row "$task" "$W" adapter 5pct "Adapter 5%"; fi
    if want "UDGA 10%"; then adapt_row "$task" "$W" udga 10pct "UDGA 10%"; fi
    if want "Adapter 1%"; then adapt_row "$task" "$W" adapter 1pct "Adapter 1%" data.batch_size=1; fi
    if want "SSF 1%"; then adapt_row "$task" "$W" ssf 1pct "SSF 1%" data.batch_size=1; fi
  done
}

carla() {  # one model trained on nusc (the lyft2nusc Oracle: the DT recipe on nusc's train split) on the four CARLA-style rigs
  local W; W=$(work_of lyft2nusc "$FIRST")
  local file=$OUT/carla_nusc.json cfg=configs/synthetic/lyft2nusc_oracle.yaml
  if ! finished "$W/oracle"; then
    say "carla: training the nusc model (python tools/train.py $cfg)"
    timed "$W/oracle" "$PY" tools/train.py "$cfg" "train.work_dir=$W/oracle" "data.source.root=$DATA/lyft" \
      "data.target.root=$DATA/nusc" "train.seed=$FIRST" "${EXTRA[@]}" --auto-resume
  fi
  local first=1
  for rig in nusc nusc_pitch nusc_height nusc_all; do
    local dir=$W/oracle/carla_$rig
    [ -f "$dir/metrics_target.json" ] || { say "carla: evaluating on $rig"; "$PY" tools/eval.py --config "$cfg" \
      --checkpoint "$W/oracle/latest.pt" --domains target --out-dir "$dir" "data.source.root=$DATA/lyft" \
      "data.target.root=$DATA/$rig" "${EXTRA[@]}" > /dev/null; }
    local meta=()
    [ $first = 1 ] && meta=(--kind carla --task nusc --title "CARLA-style study: one model trained on synthetic nusc (DT recipe with L_d; the lyft2nusc Oracle run), evaluated on each rig")
    "$PY" tools/make_results.py add "$file" --row "$rig" --run "$W/oracle" --metrics "$dir" --domains target --wall "$(wall "$W/oracle")" "${meta[@]}"
    first=0
  done
}

ablation() {  # Tab. "ab_depth" on lyft2nusc, every seed of SEEDS (rows L_d and "+ ext aug" are the main table's DT and DG runs)
  local file=$OUT/ablation_lyft2nusc.json roots=("data.source.root=$DATA/lyft" "data.target.root=$DATA/nusc")
  local meta=(--kind ablation --task lyft2nusc --title "DG ablation: synthetic lyft -> nusc")
  for seed in "${SEED_LIST[@]}"; do
    local W; W=$(work_of lyft2nusc "$seed")
    for pair in "dt:L_d" "dg_dovp:L_d + L_ov + L_p" "dg_ov:L_ov" "dg_ovp:L_ov + L_p" "dg:L_ov + L_p + ext aug"; do
      local name=${pair%%:*} row=${pair#*:} dir=$W/${pair%%:*}
      if ! finished "$dir"; then
        say "ablation seed $seed: $row (python tools/train.py configs/synthetic/lyft2nusc_$name.yaml)"
        timed "$dir" "$PY" tools/train.py "configs/synthetic/lyft2nusc_$name.yaml" "train.work_dir=$dir" "${roots[@]}" \
          "train.seed=$seed" "${EXTRA[@]}" --auto-resume
      fi
      "$PY" tools/make_results.py add "$file" --row "$row" --run "$dir" --wall "$(wall "$dir")" "${meta[@]}"
      meta=()
    done
  done
}

budget() {  # DT, DG and L_ov at BUDGETS x the main table's training frames, every seed of SEEDS: the same
  # schedule (train.epochs), more generated train scenes (tools/make_synthetic.py --extra-train-scenes), the same val frames
  local file=$OUT/budget_lyft2nusc.json first=1 mult seed
  for mult in $BUDGETS; do
    local lyft=$DATA/lyft
    if [ "$mult" != 1 ]; then
      lyft=${DATA}_b$mult/lyft
      [ -f "$lyft/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "${DATA}_b$mult" --preset "$PRESET" \
        --rigs lyft --extra-train-scenes "$(( (mult - 1) * TRAIN_SCENES ))" --workers 2
    fi
    for seed in "${SEED_LIST[@]}"; do
      local W
      if [ "$mult" = 1 ]; then W=$(work_of lyft2nusc "$seed"); else W=$WORKS/budget${mult}x_seed$seed; fi
      for pair in "dt:DT (L_d)" "dg:DG (L_ov + L_p + ext aug)" "dg_ov:L_ov"; do
        local name=${pair%%:*} series=${pair#*:} dir=$W/${pair%%:*}
        [[ " $BUDGET_RUNS " == *" $name "* ]] || continue
        if ! finished "$dir"; then
          say "budget ${mult}x seed $seed: $series (python tools/train.py configs/synthetic/lyft2nusc_$name.yaml data.source.root=$lyft)"
          timed "$dir" "$PY" tools/train.py "configs/synthetic/lyft2nusc_$name.yaml" "train.work_dir=$dir" "data.source.root=$lyft" \
            "data.target.root=$DATA/nusc" "train.seed=$seed" "${EXTRA[@]}" --auto-resume
        fi
        local meta=()
        [ $first = 1 ] && meta=(--kind budget --task lyft2nusc --title "Budget curve: synthetic lyft -> nusc, training frames x 1, 2, 4 (cpu_tiny, CPU)"
          --note "Budget = training frames x epochs, as a multiple of the main table's (144 lyft train frames x 10 epochs): the same configs and schedule on worlds with more train scenes (python tools/make_synthetic.py --preset demo --rigs lyft --extra-train-scenes N), scored on the same val frames. Each point is the mean over its seeds; [lo, hi] is the 95 % scene-bootstrap interval.")
        "$PY" tools/make_results.py add "$file" --row "$series ${mult}x" --series "$series" --x "$mult" --run "$dir" \
          --wall "$(wall "$dir")" "${meta[@]}"
        first=0
      done
    done
  done
}

resolution() {  # DT and DG with a 16x44 depth map (128x352 input at stride 8, BEVDepth's feature resolution), first seed
  local W size="data.input_size=[128,352]"; W=$(work_of lyft2nusc "$FIRST")
  local file=$OUT/resolution_lyft2nusc.json roots=("data.source.root=$DATA/lyft" "data.target.root=$DATA/nusc")
  local meta=(--kind study --task lyft2nusc --title "Resolution: DT and DG with 8x20 and 16x44 depth cells (synthetic lyft -> nusc, cpu_tiny, CPU)"
              --note "The 8x20 rows are the main table's first-seed runs (64x160 input); the 16x44 rows train the same configs at a 128x352 input ($size), BEVDepth's feature resolution at stride 8.")
  "$PY" tools/make_results.py add "$file" --row "DT, 8x20 depth cells" --run "$W/dt" --wall "$(wall "$W/dt")" "${meta[@]}"
  "$PY" tools/make_results.py add "$file" --row "DG, 8x20 depth cells" --run "$W/dg" --wall "$(wall "$W/dg")"
  for name in dt dg; do
    local dir=$W/${name}_128x352
    if ! finished "$dir"; then
      say "resolution: $name at 128x352"
      # shellcheck disable=SC2086
      timed "$dir" "$PY" tools/train.py "configs/synthetic/lyft2nusc_$name.yaml" "train.work_dir=$dir" "${roots[@]}" \
        "train.seed=$FIRST" $size "${EXTRA[@]}" --auto-resume
    fi
    "$PY" tools/make_results.py add "$file" --row "$(echo "$name" | tr a-z A-Z), 16x44 depth cells" --run "$dir" --wall "$(wall "$dir")"
  done
}

ship() {  # release the lyft2nusc DT / Oracle / DG runs of the first seed for the quickstart
  local W; W=$(work_of lyft2nusc "$FIRST")
  for name in dt oracle dg; do
    if ! finished "$W/$name"; then say "ship: $W/$name is not a finished run (stage main makes it); not shipped"; continue; fi
    "$PY" tools/make_results.py ship --run "$W/$name" --name "lyft2nusc_$name" --out "$OUT/checkpoints" \
      --command "python tools/train.py configs/synthetic/lyft2nusc_$name.yaml train.seed=$FIRST (via SEEDS=$FIRST TASKS=lyft2nusc STAGES=main $CMD)"
  done
}

camnorm() {  # DT, DG and UDGA 5 % again with model.depthnet.camera_norm=scaled (lyft2nusc, first seed)
  local W cam=model.depthnet.camera_norm=scaled; W=$(work_of lyft2nusc "$FIRST")
  local file=$OUT/main_lyft2nusc_camscaled.json roots=("data.source.root=$DATA/lyft" "data.target.root=$DATA/nusc")
  local meta=(--kind main --task lyft2nusc --title "Main table with the scaled camera vector ($cam): synthetic lyft -> nusc (cpu_tiny, CPU)"
              --note "DT, DG and UDGA 5 % retrained with $cam (unit-free input intrinsics, no BatchNorm statistics on the camera vector); the Oracle row is the main table's run (trained and evaluated on the target rig only).")
  for name in dt dg; do
    local dir=$W/${name}_scaled
    if ! finished "$dir"; then
      say "camnorm: $name with $cam"
      timed "$dir" "$PY" tools/train.py "configs/synthetic/lyft2nusc_$name.yaml" "train.work_dir=$dir" "${roots[@]}" \
        "train.seed=$FIRST" "$cam" "${EXTRA[@]}" --auto-resume
    fi
  done
  "$PY" tools/make_results.py add "$file" --row "Direct Transfer" --run "$W/dt_scaled" --wall "$(wall "$W/dt_scaled")" "${meta[@]}"
  "$PY" tools/make_results.py add "$file" --row "Oracle" --run "$W/oracle" --wall "$(wall "$W/oracle")"
  "$PY" tools/make_results.py add "$file" --row "DG" --run "$W/dg_scaled" --wall "$(wall "$W/dg_scaled")"
  ROW_BASE=dg_scaled ROW_TAG=_scaled ROW_FILE=$file adapt_row lyft2nusc "$W" udga 5pct "UDGA 5%" "train.seed=$FIRST" "$cam"
}

orientation() {  # the Oracle (lyft2nusc) with each flip / heading-target variant, on nusc val and on the turned-car world
  local file=$OUT/orientation_lyft2nusc.json cfg=configs/synthetic/lyft2nusc_oracle.yaml
  local roots=("data.source.root=$DATA/lyft" "data.target.root=$DATA/nusc") turned=${DATA}_turned
  [ -f "$turned/nusc/v1.0-trainval/sample.json" ] || "$PY" tools/make_synthetic.py --out "$turned" --preset "$PRESET" \
    --rigs nusc --workers 2 --turn-cars
  local meta=(--kind study --task lyft2nusc --title "Orientation study: the Oracle (DT recipe trained on synthetic nusc) with each flip and heading target, nusc val"
              --note "Rows marked 'turned cars' evaluate the same checkpoints on a copy of the val world whose cars are all turned by pi (python tools/make_synthetic.py --turn-cars): a model that reads the heading from the car follows the turn, one that learned the lane prior does not.")
  for variant in "independent:BEVDepth flips (independent):" "consistent:mirror-consistent flips:data.augment.flip_mode=mirror_consistent" \
                 "noflip:no flips:data.augment.flip=false data.augment.bev_flip_x=0 data.augment.bev_flip_y=0" \
                 "view:BEVDepth flips, view-angle head:model.head.yaw_frame=view" \
                 "view_consistent:mirror-consistent flips, view-angle head:data.augment.flip_mode=mirror_consistent model.head.yaw_frame=view"; do
    IFS=: read -r name row over <<< "$variant"
    read -r -a ovr <<< "$over"
    for seed in "${SEED_LIST[@]}"; do
      local dir=$WORKS/orientation/${name}_seed$seed
      if ! finished "$dir"; then
        say "orientation: $row, seed $seed (python tools/train.py $cfg ${ovr[*]})"
        timed "$dir" "$PY" tools/train.py "$cfg" "train.work_dir=$dir" "${roots[@]}" "train.seed=$seed" "${ovr[@]}" "${EXTRA[@]}" --auto-resume
      fi
      for pair in "eval_val:$DATA/nusc" "eval_turned:$turned/nusc"; do  # scored here, so every row has the same metrics
        [ -f "$dir/${pair%%:*}/metrics_target.json" ] || "$PY" tools/eval.py --config "$cfg" --checkpoint "$dir/latest.pt" \
          --domains target --out-dir "$dir/${pair%%:*}" "data.source.root=$DATA/lyft" "data.target.root=${pair#*:}" "${ovr[@]}" \
          "${EXTRA[@]}" > /dev/null
      done
      "$PY" tools/make_results.py add "$file" --row "$row" --run "$dir" --metrics "$dir/eval_val" --domains target \
        --wall "$(wall "$dir")" "${meta[@]}"
      "$PY" tools/make_results.py add "$file" --row "$row, turned cars" --run "$dir" --metrics "$dir/eval_turned" --domains target
      meta=()
    done
  done
}

dgselect() {  # the DG recipe's candidates on lyft2nusc (first seed), chosen on the source val split (docs/results.md)
  local file=$OUT/dgselect_lyft2nusc.json cfg=configs/synthetic/lyft2nusc_dg.yaml
  local roots=("data.source.root=$DATA/lyft" "data.target.root=$DATA/nusc")
  local meta=(--kind selection --task lyft2nusc --title "DG recipe candidates: synthetic lyft -> nusc, chosen on the source val split"
              --note "Candidates are ranked by the source columns (val split of the training rig); the target columns are reported, never used to choose.")
  for variant in "v1:world-v1 recipe (no temporal pairs, L_p at 1/4 resolution, no masks):data.load_prev=false model.prev_depth=false loss.photometric.scale=0.25 loss.photometric.auto_mask=false loss.photometric.mask_padding=false" \
                 "p2:temporal pairs, L_p at full resolution with masks, λ_p 2:loss.photometric_weight=2.0" \
                 "p10:temporal pairs, L_p at full resolution with masks, λ_p 10:loss.photometric_weight=10.0" \
                 "p30:temporal pairs, L_p at full resolution with masks, λ_p 30:loss.photometric_weight=30.0" \
                 "p10_dist:the same, λ_p 10, distribution L_ov (λ_ov 30):loss.photometric_weight=10.0 loss.overlap.form=distribution loss.overlap_weight=30.0"; do
    IFS=: read -r name row over <<< "$variant"
    read -r -a ovr <<< "$over"
    local dir=$WORKS/dgselect/${name}_seed$FIRST
    if ! finished "$dir"; then
      say "dgselect: $row (python tools/train.py $cfg ${ovr[*]})"
      timed "$dir" "$PY" tools/train.py "$cfg" "train.work_dir=$dir" "${roots[@]}" "train.seed=$FIRST" "${ovr[@]}" "${EXTRA[@]}" --auto-resume
    fi
    "$PY" tools/make_results.py add "$file" --row "$row" --run "$dir" --wall "$(wall "$dir")" "${meta[@]}"
    meta=()
  done
}

render() {
  local W; W=$(work_of lyft2nusc "$FIRST")
  if [ -f "$W/udga_5pct/adapter.pt" ]; then
    say "qualitative PNG: UDGA 5 % on the first target val frame"
    "$PY" tools/visualize.py --config configs/synthetic/lyft2nusc_udga.yaml --checkpoint "$W/udga_5pct/adapter.pt" \
      --base "$W/dg/latest.pt" --domain target --index 0 --out "$W/vis" --no-glb "data.source.root=$DATA/lyft" \
      "data.target.root=$DATA/nusc" > /dev/null
    mkdir -p "$IMG"
    cp "$(ls "$W"/vis/*multiview*.png | head -1)" "$IMG/qualitative_lyft2nusc_udga5.png"
  fi
  "$PY" tools/make_results.py render --results "$OUT" --md "$MD" --img "$IMG"
}

mkdir -p "$OUT"
if has main; then for task in $TASKS; do main_task "$task"; done; fi
if has carla; then carla; fi
if has ablation; then ablation; fi
if has budget; then budget; fi
if has resolution; then resolution; fi
if has camnorm; then camnorm; fi
if has orientation; then orientation; fi
if has dgselect; then dgselect; fi
if has ship; then ship; fi
if has render; then render; fi
say "done"
