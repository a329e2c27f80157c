#!/usr/bin/env bash
# Do seeds pair across CPUs? Train the tiny preset's DT for 20 steps twice, as the CPU sees fit and with
# UDGA_PORTABLE=1 (udga/portable.py), and print for each the SHA-256 of the weights, the wall time and the CPU:
#   bash scripts/portable_hash.sh [WORK]      (WORK: work_dirs/portable; about 2 minutes on 2 cores)
# Run it on each CPU kind and compare the portable hashes (docs/benchmarks.md keeps them). Not a CI test.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
WORK=${1:-work_dirs/portable}
mkdir -p "$WORK"
[ -d "$WORK/data/lyft" ] || "$PY" tools/make_synthetic.py --out "$WORK/data" --preset tiny --rigs lyft,nusc >"$WORK/make.log" 2>&1
cpu=$(grep -m1 "model name" /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'); flags=$(grep -m1 -o -w "avx512_bf16\|avx512f\|avx2" /proc/cpuinfo | sort -u | tr '\n' ' ' || true)
for mode in native portable; do
  run="$WORK/$mode"; rm -rf "$run"
  t0=$(date +%s.%N)
  env $([ "$mode" = portable ] && echo UDGA_PORTABLE=1) OMP_NUM_THREADS=1 "$PY" tools/train.py configs/synthetic/lyft2nusc_dt.yaml \
    "train.work_dir=$run" "data.source.root=$WORK/data/lyft" "data.target.root=$WORK/data/nusc" train.max_iters=20 \
    "train.eval_domains=[]" train.seed=0 >"$run.log" 2>&1 || { echo "$mode: training failed, see $run.log"; exit 1; }
  t1=$(date +%s.%N)
  sha=$("$PY" -c "import hashlib,sys,torch; m=torch.load(sys.argv[1],map_location='cpu',weights_only=False)['model']; h=hashlib.sha256(); [h.update(k.encode()+m[k].detach().contiguous().numpy().tobytes()) for k in sorted(m)]; print(h.hexdigest())" "$run/latest.pt")
  printf '%-9s sha256 %s  %.1f s  torch %s  CPU %s [%s]\n' "$mode" "$sha" "$(echo "$t1 - $t0" | bc)" \
    "$("$PY" -c 'import torch; print(torch.__version__)')" "$cpu" "$flags"
done
