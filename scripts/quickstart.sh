#!/usr/bin/env bash
# The whole method on a CPU, on the synthetic world (synthetic Lyft rig -> nuScenes rig):
#   bash scripts/quickstart.sh [--from-scratch] [--fresh] [--verbose] [--wide] [--no-install | --install-only]
# 1. installs udga into the current Python (quietly: pip's output in work_dirs/quickstart_install.log);
# 2. generates the synthetic `demo` worlds;  3. Direct Transfer (BEVDepth + L_d), Oracle (trained on the target),
#    DG in the recipe the source val split chose (the released recipe) and DG in the paper text's recipe: by default
#    the shipped checkpoints of results/synthetic/checkpoints (SHA-256 checked) are evaluated; --from-scratch trains
#    all four here, each at 360 steps (about 17 min on 2 cores);  4. adapts the chosen DG with 5 % of the target
#    labels (UDGA: LEDA adapters on the frozen base);  5. evaluates every model on source val and target val and
#    prints the table (Closed Gap against DT and Oracle; --wide: every column);  6. your own rig in miniature: one
#    target val scene as a rig log (tools/convert.py) and tools/infer.py over it with an adapter bank holding the
#    UDGA 5 % adapter (pictures and an MP4 under work/infer/<rig>/).
# The console shows one line per stage (bars on a terminal, a progress line a minute without one); every tool's
# output goes to $WORK/quickstart.log (--verbose: to the console too). Reruns reuse every finished stage (and say
# so); --fresh deletes $WORK and redoes everything.
# Environment: PYTHON, WORK (work_dirs/quickstart_shipped, or work_dirs/quickstart_scratch with --from-scratch), DATA
# (data/synthetic), PRESET (demo; tiny for tests), TASK (lyft2nusc), RELEASES (results/synthetic/checkpoints),
# EXTRA (config overrides for every run, e.g. "train.max_iters=2"). Steps 2-6: `python tools/reproduce.py quickstart`.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
INSTALL=1; INSTALL_ONLY=0; ARGS=()
for arg in "$@"; do
  case "$arg" in
    --no-install) INSTALL=0 ;;
    --install-only) INSTALL_ONLY=1 ;;
    --fresh|--from-scratch|--verbose|--wide) ARGS+=("$arg") ;;
    -h|--help) sed -n 2,18p "$0"; exit 0 ;;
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
  echo "[quickstart] 1/6 installing udga into $("$PY" -c 'import sys; print(sys.executable)') (pip's output: $LOG)" >&2
  install_udga "$LOG"
else
  echo "[quickstart] 1/6 --no-install: using the udga importable from $PY" >&2
fi
[ "$INSTALL_ONLY" = 1 ] && exit 0
exec "$PY" tools/reproduce.py quickstart --task "${TASK:-lyft2nusc}" --data "${DATA:-data/synthetic}" --preset "${PRESET:-demo}" \
  --releases "${RELEASES:-results/synthetic/checkpoints}" ${WORK:+--work "$WORK"} --extra "${EXTRA:-}" ${ARGS[@]+"${ARGS[@]}"}
