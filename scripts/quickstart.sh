#!/usr/bin/env bash
# The whole method on a CPU, on the synthetic world (synthetic Lyft rig -> nuScenes rig):
#   bash scripts/quickstart.sh [--from-scratch] [--fresh] [--no-install]
# 1. installs udga into the current Python;  2. generates the synthetic `demo` worlds;
# 3. Direct Transfer (BEVDepth + L_d), Oracle (trained on the target) and DG (L_ov + L_p +
#    extrinsic aug), same budget: by default the shipped checkpoints of results/synthetic/checkpoints
#    (made by scripts/reproduce_synthetic.sh, SHA-256 checked) are evaluated; --from-scratch trains
#    all three here (about 20 min more on 2 cores);  4. adapts DG with 5 % of the target labels
#    (UDGA: LEDA adapters on the frozen DG base);  5. evaluates every model on source val and
#    target val and prints the table (Closed Gap against DT and Oracle).
# Reruns reuse every finished stage (and say so); --fresh deletes $WORK and redoes everything.
# Environment: PYTHON, WORK (work_dirs/quickstart_shipped, or work_dirs/quickstart with
# --from-scratch), DATA (data/synthetic), PRESET (demo; tiny for tests), TASK (lyft2nusc),
# RELEASES (results/synthetic/checkpoints), EXTRA (config overrides for every run, e.g. "train.max_iters=2").
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
DATA=${DATA:-data/synthetic}
RELEASES=${RELEASES:-results/synthetic/checkpoints}
PRESET=${PRESET:-demo}
TASK=${TASK:-lyft2nusc}
read -r -a EXTRA <<< "${EXTRA:-}"
FRESH=0; INSTALL=1; SCRATCH=0
for arg in "$@"; do
  case "$arg" in
    --fresh) FRESH=1 ;;
    --no-install) INSTALL=0 ;;
    --from-scratch) SCRATCH=1 ;;
    -h|--help) sed -n 2,15p "$0"; exit 0 ;;
    *) echo "quickstart: unknown argument $arg (use --from-scratch, --fresh, --no-install)" >&2; exit 2 ;;
  esac
done
case "$TASK" in
  lyft2nusc) SRC=lyft; TGT=nusc ;;
  nusc2nusc_height) SRC=nusc; TGT=nusc_height ;;
  *) echo "quickstart: unknown TASK $TASK (lyft2nusc, nusc2nusc_height)" >&2; exit 2 ;;
esac
CFG=configs/synthetic/$TASK
if [ "$SCRATCH" = 0 ]; then
  for name in dt oracle dg; do
    if [ ! -f "$RELEASES/${TASK}_$name.pt" ]; then
      echo "quickstart: no shipped checkpoint $RELEASES/${TASK}_$name.pt for TASK=$TASK: training from scratch" >&2
      SCRATCH=1
    fi
  done
fi
if [ "$SCRATCH" = 1 ]; then WORK=${WORK:-work_dirs/quickstart}; MODE="trained from scratch"
else WORK=${WORK:-work_dirs/quickstart_shipped}; MODE="shipped DT / Oracle / DG checkpoints ($RELEASES), UDGA adapted here"; fi
ROOTS=("data.source.root=$DATA/$SRC" "data.target.root=$DATA/$TGT")
T0=$SECONDS
say() { printf '[quickstart %5ss] %s\n' "$((SECONDS - T0))" "$*"; }
# finished <work dir>: whether a run there completed (status.json says so)
finished() { [ -f "$1/status.json" ] && "$PY" -c 'import json,sys; sys.exit(0 if json.load(open(sys.argv[1])).get("finished") else 1)' "$1/status.json"; }
# timed <work dir> <command...>: run the command, store its wall time in <work dir>/wall_s.txt
timed() { local dir=$1 t=$SECONDS; shift; "$@"; echo "$((SECONDS - t))" > "$dir/wall_s.txt"; }

if [ "$FRESH" = 1 ] && [ -d "$WORK" ]; then say "--fresh: deleting $WORK"; rm -rf "$WORK"; fi
mkdir -p "$WORK"

if [ "$INSTALL" = 1 ]; then
  say "1/5 installing udga into $("$PY" -c 'import sys; print(sys.executable)')"
  "$PY" -m pip install --quiet --disable-pip-version-check --no-build-isolation -e . \
    || "$PY" -m pip install --quiet --disable-pip-version-check -e .
else
  say "1/5 --no-install: using the udga importable from $PY"
fi

for rig in "$SRC" "$TGT"; do
  if [ -f "$DATA/$rig/v1.0-trainval/sample.json" ] && [ "$FRESH" = 0 ]; then
    say "2/5 reusing the synthetic '$rig' world in $DATA/$rig (--fresh regenerates)"
  else
    say "2/5 generating the synthetic '$rig' world ($PRESET preset) in $DATA/$rig"
    "$PY" tools/make_synthetic.py --out "$DATA" --preset "$PRESET" --rigs "$rig" --workers 2
  fi
done

train_run() {  # train_run <name> <config>
  local name=$1 cfg=$2 dir=$WORK/$1
  if finished "$dir"; then say "3/5 reusing the finished $name run in $dir"; return; fi
  say "3/5 training $name: python tools/train.py $cfg"
  mkdir -p "$dir"
  timed "$dir" "$PY" tools/train.py "$cfg" "train.work_dir=$dir" "${ROOTS[@]}" "${EXTRA[@]}" --auto-resume
}
shipped_run() {  # shipped_run <name> <config>: verify the released checkpoint, evaluate it on both val splits
  local name=$1 cfg=$2 dir=$WORK/$1 ckpt=$RELEASES/${TASK}_$1.pt sha
  sha=$("$PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["files"][sys.argv[2]]["sha256"])' "$RELEASES/manifest.json" "${TASK}_$name")
  if [ -f "$dir/metrics_target.json" ] && [ "$(cat "$dir/released.sha256" 2>/dev/null)" = "$sha" ]; then
    say "3/5 reusing the evaluation of the shipped $name checkpoint in $dir"; return
  fi
  say "3/5 evaluating the shipped $name checkpoint $ckpt (sha256 ${sha:0:12}...; --from-scratch trains it instead)"
  rm -f "$dir/released.sha256"
  "$PY" tools/make_results.py unpack "$ckpt" --run "$dir" > /dev/null
  timed "$dir" "$PY" tools/eval.py --config "$cfg" --checkpoint "$ckpt" --out-dir "$dir" "${ROOTS[@]}" "${EXTRA[@]}"
  echo "$sha" > "$dir/released.sha256"
}
for name in dt oracle dg; do
  if [ "$SCRATCH" = 1 ]; then train_run "$name" "${CFG}_$name.yaml"; else shipped_run "$name" "${CFG}_$name.yaml"; fi
done
BASE=$WORK/dg/latest.pt
[ "$SCRATCH" = 1 ] || BASE=$RELEASES/${TASK}_dg.pt

UDGA=$WORK/udga_5pct
if finished "$UDGA" && [ -f "$UDGA/adapter.pt" ]; then
  say "4/5 reusing the finished UDGA 5 % adaptation in $UDGA"
else
  say "4/5 adapting DG with 5 % of the target labels: python tools/adapt.py --config ${CFG}_udga.yaml --split 5pct"
  mkdir -p "$UDGA"
  timed "$UDGA" "$PY" tools/adapt.py --config "${CFG}_udga.yaml" --split 5pct --base "$BASE" \
    "train.work_dir=$UDGA" "${ROOTS[@]}" "${EXTRA[@]}" --auto-resume
fi

NOAD=$UDGA/eval_val_no_adapters
if [ -f "$NOAD/metrics_source.json" ]; then
  say "5/5 reusing the --no-adapters evaluation in $NOAD"
else
  say "5/5 evaluating the UDGA model with its adapters removed (the frozen DG base) on the source"
  "$PY" tools/eval.py --config "${CFG}_udga.yaml" --checkpoint "$UDGA/adapter.pt" --base "$BASE" \
    --no-adapters --domains source --out-dir "$NOAD" "${ROOTS[@]}" "${EXTRA[@]}"
fi

TABLE=$WORK/table_$TASK.json
rm -f "$TABLE"
meta=(--kind main --task "$TASK" --title "Quickstart: synthetic $SRC -> $TGT ($PRESET preset, CPU; $MODE)")
add_row() {  # add_row <row> <run dir> [extra args]
  local row=$1 dir=$2; shift 2
  "$PY" tools/make_results.py add "$TABLE" --row "$row" --run "$dir" --wall "$(cat "$dir/wall_s.txt" 2>/dev/null || echo 0)" "${meta[@]}" "$@" > /dev/null
}
add_row "Direct Transfer" "$WORK/dt"
add_row "Oracle" "$WORK/oracle"
add_row "DG" "$WORK/dg"
add_row "UDGA 5%" "$UDGA" --no-adapters "$NOAD"

echo
say "done ($MODE; stages reused from an earlier run say so above); every number below is from $WORK"
echo "Synthetic $SRC -> $TGT, val splits. The Source columns of 'UDGA 5%' are measured WITH its adapters;"
echo "the last column repeats the source with the adapters REMOVED (the frozen DG base). [lo, hi]: 95 % scene-bootstrap"
echo "intervals over the val scenes (Closed Gap: paired over the same draws); depth: expected depth against LiDAR."
"$PY" tools/make_results.py print "$TABLE"
echo "(table: $TABLE; per-run metrics: $WORK/*/metrics_*.json; total wall time of this invocation: $((SECONDS - T0)) s)"
