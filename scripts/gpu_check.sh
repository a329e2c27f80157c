#!/usr/bin/env bash
# The prepared device check (issue 16, docs/benchmarks.md "GPU check"): on a machine with one
# CUDA GPU it runs in at most 8 minutes, prints one table and writes gpu_check.json.
#
#   bash scripts/gpu_check.sh [--out DIR] [--quick] [--keep-work] [-h|--help]
#
#   --out DIR    folder of gpu_check.json (default: $OUT when set, else the current folder)
#   --quick      smoke sizes (to check the check itself; its figures are not for the docs)
#   --keep-work  keep the work folder (step logs, JUnit XML, benchmark JSON, the torchrun run)
#
# Steps, each under its own time limit (a failed or timed-out step is reported; the next still run):
#   1. pytest -m gpu: the CUDA tests (voxel_pool, AMP steps of the detector, adapters, evaluation,
#      a CUDA checkpoint on the CPU, ...)
#   2. synthetic: a nuScenes-format root at 1600x900 (16 scenes x 3 frames, 16 processes)
#   3. benchmark: tools/benchmark.py --device cuda --only gpu,voxel_pool (the speed levers,
#      bevdepth_r50 at batch 1/4/8 against 50 samples/s, loading, JPEG decode CPU vs GPU, voxel_pool)
#   4. torchrun: torchrun --nproc_per_node 1, 20 NCCL DDP steps of bevdepth_r50 on that root
# The environment (torch, CUDA, cuDNN, the GPU and its memory) heads the table.
# Exit codes: 0 every step passed, 1 a step failed, 2 no CUDA device (nothing run), 64 bad arguments.
# GPU_CHECK_LIMITS="PYTEST SYNTHETIC BENCHMARK TORCHRUN" sets the limits in seconds (default 110 40 230 70).
set -uo pipefail

ARGS="$*"
HERE=$PWD
OUT_DIR=${OUT:-$HERE}
QUICK=0
KEEP=0
while [ $# -gt 0 ]; do
    case "$1" in
        --out) [ $# -ge 2 ] || { echo "gpu_check: --out needs a folder (see --help)" >&2; exit 64; }
               OUT_DIR=$2; shift 2 ;;
        --out=*) OUT_DIR=${1#--out=}; shift ;;
        --quick) QUICK=1; shift ;;
        --keep-work) KEEP=1; shift ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) echo "gpu_check: unknown argument '$1' (see --help)" >&2; exit 64 ;;
    esac
done
case "$OUT_DIR" in /*) ;; *) OUT_DIR=$HERE/$OUT_DIR ;; esac
cd "$(dirname "$0")/.." || exit 1
ROOT=$PWD
PY=${PYTHON:-python3}
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"

# Before anything slow: without a CUDA device, one line and exit 2.
"$PY" -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 2)' >/dev/null 2>&1
rc=$?
if [ "$rc" -eq 2 ]; then
    echo "gpu_check: no CUDA device (torch.cuda.is_available() is false with $PY); nothing was run" >&2
    exit 2
elif [ "$rc" -ne 0 ]; then
    echo "gpu_check: $PY cannot import torch (rc $rc)" >&2
    exit 1
fi

read -r L_PYTEST L_SYN L_BENCH L_TR <<< "${GPU_CHECK_LIMITS:-110 40 230 70}"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu_check.XXXXXX")
if [ "$KEEP" -eq 0 ]; then trap 'rm -rf "$WORK"' EXIT; fi

step() {  # step NAME LIMIT_S COMMAND...: output to WORK/NAME.log, exit status and seconds beside it
    local name=$1 limit=$2 t0=$SECONDS rc
    shift 2
    echo "gpu_check: $name (limit $limit s) ..." >&2
    timeout -k 5 "$limit" "$@" >"$WORK/$name.log" 2>&1
    rc=$?
    echo "$rc" >"$WORK/$name.rc"
    echo $((SECONDS - t0)) >"$WORK/$name.seconds"
    echo "gpu_check: $name rc $rc in $((SECONDS - t0)) s" >&2
}

"$PY" tools/gpu_check.py env >"$WORK/env.json" 2>"$WORK/env.log"
step pytest "$L_PYTEST" "$PY" -m pytest -m gpu -q -p no:cacheprovider --junitxml="$WORK/pytest.xml" tests

if [ "$QUICK" -eq 1 ]; then SCENES=4; FRAMES=2; QUICK_ARG=(--quick); else SCENES=16; FRAMES=3; QUICK_ARG=(); fi
step synthetic "$L_SYN" "$PY" tools/make_synthetic.py --out "$WORK/syn" --rigs nusc --scenes "$SCENES" \
    --frames "$FRAMES" --width 1600 --height 900 --workers 16
DATA=$WORK/syn/nusc
DATA_ARG=()
if [ -d "$DATA" ]; then DATA_ARG=(--data-root "$DATA"); fi
step benchmark "$L_BENCH" "$PY" tools/benchmark.py --device cuda --only gpu,voxel_pool --no-append \
    --json "$WORK/benchmark.json" ${DATA_ARG[@]+"${DATA_ARG[@]}"} ${QUICK_ARG[@]+"${QUICK_ARG[@]}"}

step torchrun "$L_TR" "$PY" -m torch.distributed.run --standalone --nproc_per_node 1 tools/train.py \
    configs/model/bevdepth_r50.yaml "data.source.root=$DATA" "train.work_dir=$WORK/torchrun" train.max_iters=20 \
    train.device=cuda train.amp=bf16 train.dist_backend=nccl 'train.eval_domains=[source]' train.eval_max_frames=8 \
    train.log_interval=1 train.progress=lines train.checkpoint_interval=1000 data.batch_size=4 data.num_workers=8 \
    optim.warmup_iters=5

"$PY" tools/gpu_check.py report --work "$WORK" --out "$OUT_DIR" --command "bash scripts/gpu_check.sh $ARGS"
rc=$?
if [ "$KEEP" -eq 1 ]; then echo "gpu_check: work folder kept: $WORK" >&2; fi
exit "$rc"
