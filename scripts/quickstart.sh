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
INSTALL=1; INSTALL_ONLY=0; ARGS=()
for arg in "$@"; do
  case "$arg" in
    --no-install) INSTALL=0 ;;
    --install-only) INSTALL_ONLY=1 ;;
    --fresh|--from-scratch|--verbose|--wide) ARGS+=("$arg") ;;
    -h|--help) sed -n 2,19p "$0"; exit 0 ;;
    *) echo "quickstart: unknown argument $arg (use --from-scratch, --fresh, --verbose, --wide, --no-install, --install-only)" >&2; exit 2 ;;
  esac
done
install_udga() {
  # One `pip install -e .`, quiet: its output goes to $LOG and is printed only if it fails. Where the interpreter
  # already has a setuptools that builds editable wheels (>= 64 with a bdist_wheel command: its own, >= 70.1, or wheel's) it builds with that one
  # (--no-build-isolation: nothing to download for the build); otherwise pip fetches the build backend itself
  # (a fresh venv). The other way is tried, silently, only if the first fails.
  local log=$1 first=() second=(--no-build-isolation)
  if "$PY" - <<'PYEOF' 2>/dev/null
import importlib, sys, setuptools
if tuple(int(x) for x in setuptools.__version__.split(".")[:2]) < (64, 0):
    sys.exit(1)
for name in ("setuptools.command.bdist_wheel", "wheel.bdist_wheel"):  # setuptools >= 70.1, or the wheel package's
    try:
        importlib.import_module(name)
        sys.exit(0)
    except ImportError:
        pass
sys.exit(1)
PYEOF
  then first=(--no-build-isolation); second=(); fi
  mkdir -p "$(dirname "$log")"
  local pip=("$PY" -m pip install --disable-pip-version-check --no-input -e .)
  if "${pip[@]}" ${first[@]+"${first[@]}"} >"$log" 2>&1; then return 0; fi
  echo "--- first attempt (${first[*]:-with build isolation}) failed; trying ${second[*]:-with build isolation}" >>"$log.1"
  cat "$log" >>"$log.1"
  if "${pip[@]}" ${second[@]+"${second[@]}"} >"$log" 2>&1; then rm -f "$log.1"; return 0; fi
  echo "[quickstart] pip install -e . failed both ways; its output:" >&2
  cat "$log.1" "$log" >&2
  rm -f "$log.1"
  return 1
}
if [ "$INSTALL" = 1 ]; then
  LOG=${QUICKSTART_INSTALL_LOG:-work_dirs/quickstart_install.log}
  echo "[quickstart] 1/6 installing udga into $("$PY" -c 'import sys; print(sys.executable)') (pip's output: $LOG)"
  install_udga "$LOG"
else
  echo "[quickstart] 1/6 --no-install: using the udga importable from $PY"
fi
[ "$INSTALL_ONLY" = 1 ] && exit 0
exec "$PY" tools/reproduce.py quickstart --task "${TASK:-lyft2nusc}" --data "${DATA:-data/synthetic}" --preset "${PRESET:-demo}" \
  --releases "${RELEASES:-results/synthetic/checkpoints}" ${WORK:+--work "$WORK"} --extra "${EXTRA:-}" ${ARGS[@]+"${ARGS[@]}"}
