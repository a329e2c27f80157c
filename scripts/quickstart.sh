#!/usr/bin/env bash
# The whole method on a CPU, on the synthetic world (synthetic Lyft rig -> nuScenes rig):
#   bash scripts/quickstart.sh [--from-scratch] [--fresh] [--no-install]
# 1. installs udga into the current Python;  2. generates the synthetic `demo` worlds;
# 3. Direct Transfer (BEVDepth + L_d), Oracle (trained on the target) and DG (L_ov + L_p +
#    extrinsic aug), same budget: by default the shipped checkpoints of results/synthetic/checkpoints
#    (made by scripts/reproduce_synthetic.sh, SHA-256 checked) are evaluated; --from-scratch trains
#    all three here (about 20 min more on 2 cores);  4. adapts DG with 5 % of the target labels
#    (UDGA: LEDA adapters on the frozen DG base);  5. evaluates every model on source val and
#    target val and prints the table (Closed Gap against DT and Oracle);  6. your own rig in miniature:
#    one target val scene converted to a rig log (tools/convert.py) and tools/infer.py over it with an
#    adapter bank holding the UDGA 5 % adapter (work/bank), printing where the pictures and the MP4 went
#    (work/infer/<rig>/pictures, work/infer/<rig>/videos; about 20 s).
# Reruns reuse every finished stage (and say so); --fresh deletes $WORK and redoes everything.
# Environment: PYTHON, WORK (work_dirs/quickstart_shipped, or work_dirs/quickstart with
# --from-scratch), DATA (data/synthetic), PRESET (demo; tiny for tests), TASK (lyft2nusc),
# RELEASES (results/synthetic/checkpoints), EXTRA (config overrides for every run, e.g. "train.max_iters=2").
# Steps 2-6 are `python tools/reproduce.py quickstart` (udga/experiments/quickstart.py).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
INSTALL=1; ARGS=()
for arg in "$@"; do
  case "$arg" in
    --no-install) INSTALL=0 ;;
    --fresh|--from-scratch) ARGS+=("$arg") ;;
    -h|--help) sed -n 2,19p "$0"; exit 0 ;;
    *) echo "quickstart: unknown argument $arg (use --from-scratch, --fresh, --no-install)" >&2; exit 2 ;;
  esac
done
if [ "$INSTALL" = 1 ]; then
  echo "[quickstart] 1/6 installing udga into $("$PY" -c 'import sys; print(sys.executable)')"
  "$PY" -m pip install --quiet --disable-pip-version-check --no-build-isolation -e . \
    || "$PY" -m pip install --quiet --disable-pip-version-check -e .
else
  echo "[quickstart] 1/6 --no-install: using the udga importable from $PY"
fi
exec "$PY" tools/reproduce.py quickstart --task "${TASK:-lyft2nusc}" --data "${DATA:-data/synthetic}" --preset "${PRESET:-demo}" \
  --releases "${RELEASES:-results/synthetic/checkpoints}" ${WORK:+--work "$WORK"} --extra "${EXTRA:-}" ${ARGS[@]+"${ARGS[@]}"}
