"""Measure the system and append a table with the machine description to docs/benchmarks.md.

    python tools/benchmark.py                  # CPU figures
    python tools/benchmark.py --device cuda    # GPU figures (the paper's R50 256x704 6-camera DG step is the headline)
    python tools/benchmark.py --quick --no-append
    python tools/benchmark.py --device cuda --only gpu,voxel_pool --json bench.json   # what scripts/gpu_check.sh runs
    python tools/benchmark.py --latency [--threads 1] [--frames 50]   # the latency protocol (docs/benchmarks.md)

Figures: training samples/s + peak memory per model preset (each in a fresh process); the
L_ov + L_p overhead of a cpu_small step (same config, DG losses on vs off); the bevdepth_r50
adapter parameter table (trainable / total per location, vs the paper's 8.8M / 51.7M); data
loading samples/s by worker count; nuScenes-schema reader speed; voxel_pool vs QuickCumsum;
deformable attention (grid_sample) vs its plain reference;
evaluation speed; DG-loss time; synthetic generation frames/s. On CUDA also the ``gpu`` group
(udga.benchmarks.gpu): the bevdepth_r50 step per speed lever and at batch 1/4/8 against the
50 samples/s goal, data loading and JPEG decoding (CPU vs GPU) at nuScenes' 1600x900, and the latency rows on CUDA.
--only memory: peak memory of the bevdepth_r50 DG step at 256x704 and 384x704 with and without activation
checkpointing (only when asked for; on CUDA part of ``--only gpu``).
--latency (the ``latency`` group, only when asked for): batch-1 latency of cpu_tiny and bevdepth_r50 (256x704),
network / post-processing / total, median and p90 over --frames frames after 5 warm-up, PyTorch eager and
ONNX Runtime on the CPU (udga.benchmarks.latency; ONNX Runtime is the deploy extra).
--only step: the synthetic tables' CPU step, ``tools/train.py configs/synthetic/lyft2nusc_{dt,dg}.yaml
train.max_iters=40`` on the demo world (--data-root, default data/synthetic) at 2 threads, with each speed lever on
its own (udga.benchmarks.step; only when asked for: about a minute per row). --step-levers picks levers by name
(comma separated), --step-repeats N runs each row N times round robin and reports medians; --step-processes P
runs P copies side by side (their samples/s summed: what the machine trains when the tables run P at a time)
with --step-threads T threads each (default 1 x 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from udga.engine.cli import run_cli  # noqa: E402
from udga.utils import get_logger, setup_logging  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
log = get_logger("tools.benchmark")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    parser.add_argument("--presets", default="cpu_tiny,cpu_small,bevdepth_r50", help="model presets, comma separated")
    parser.add_argument("--batch-size", type=int, default=None, help="training batch (default: config on CUDA, 1 on CPU)")
    parser.add_argument("--quick", action="store_true", help="fewer repeats and smaller cases (smoke run)")
    parser.add_argument("--no-append", action="store_true", help="print only; do not append to --out")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"), help="markdown file to append to")
    parser.add_argument("--only", default="", help="row groups, comma separated (training, dg_overhead, adapters, data, "
                        "reader, voxel_pool, deform_attn, other, gpu; latency, memory, index, loader and step only when named); default: every group of the device")
    parser.add_argument("--data-root", default=None, help="gpu and loader groups: a synthetic nusc root at 1600x900 (default: written to a temporary folder); "
                        "step group: the demo world holding lyft/ and nusc/ (default data/synthetic)")
    parser.add_argument("--latency", action="store_true", help="the latency protocol (adds the latency group to --only)")
    parser.add_argument("--latency-presets", default="cpu_tiny,bevdepth_r50", help="latency: model presets, comma separated")
    parser.add_argument("--latency-backends", default="eager,eager_static,onnxruntime",
                        help="latency: eager (as trained), eager_static (the export's graph in PyTorch), onnxruntime, "
                             "runtime (the torch-free udga.deploy.runtime)")
    parser.add_argument("--frames", type=int, default=50, help="latency: timed frames per backend (>= 50 for the protocol)")
    parser.add_argument("--threads", type=int, default=None, help="latency: PyTorch and ONNX Runtime threads (default torch's)")
    parser.add_argument("--meta-fraction", type=float, default=0.25, help="index group: fraction of nuScenes trainval's metadata")
    parser.add_argument("--step-levers", default="", help="step group: lever names, comma separated (default: every lever)")
    parser.add_argument("--step-repeats", type=int, default=1, help="step group: runs per row, round robin; medians reported")
    parser.add_argument("--step-processes", type=int, default=1, help="step group: identical runs side by side per row; their samples/s summed")
    parser.add_argument("--step-threads", type=int, default=2, help="step group: OMP threads of each run")
    parser.add_argument("--json", default=None, help="also write the machine and the rows to this JSON file")
    args = parser.parse_args(argv)
    setup_logging()
    from udga.benchmarks.training import benchmark_markdown, machine_description
    from udga.benchmarks.rows import PRESETS, BenchOptions, collect_rows, selected_groups
    from udga.benchmarks.step import select_levers
    from udga.engine.distributed import resolve_device
    from udga.utils.files import write_json

    resolve_device(args.device)  # --device cuda without CUDA is a clear error
    unknown = (set(args.presets.split(",")) | set(args.latency_presets.split(","))) - set(PRESETS)
    if unknown:
        parser.error(f"unknown preset(s) {sorted(unknown)}; available: {', '.join(PRESETS)}")
    from udga.benchmarks.latency import BACKENDS

    if set(args.latency_backends.split(",")) - set(BACKENDS):
        parser.error(f"unknown latency backend(s) in {args.latency_backends!r}; available: {', '.join(BACKENDS)}")
    if args.frames < 1 or (args.threads is not None and args.threads < 1):
        parser.error("--frames and --threads must be >= 1")
    only = tuple(g for g in args.only.split(",") if g) + (("latency",) if args.latency else ())
    opts = BenchOptions(args.device, args.quick, tuple(args.presets.split(",")), args.batch_size, only, args.data_root,
                        tuple(args.latency_presets.split(",")), args.frames, args.threads,
                        tuple(args.latency_backends.split(",")), meta_fraction=args.meta_fraction,
                        step_levers=args.step_levers, step_repeats=args.step_repeats,
                        step_processes=args.step_processes, step_threads=args.step_threads)
    selected_groups(opts)  # an unknown group is an error before anything runs
    try:
        select_levers(opts.step_levers)  # and so is an unknown step lever
    except ValueError as err:
        parser.error(str(err))
    if min(args.step_repeats, args.step_processes, args.step_threads) < 1:
        parser.error("--step-repeats, --step-processes and --step-threads must be >= 1")
    machine = machine_description(args.device)
    title = f"tools/benchmark.py --device {args.device}" + (" --quick" if args.quick else "") + (f" --only {args.only}" if args.only else "") \
        + (f" --step-levers '{args.step_levers}'" if args.step_levers else "") \
        + (f" --step-repeats {args.step_repeats}" if args.step_repeats > 1 else "") \
        + (f" --step-processes {args.step_processes}" if args.step_processes > 1 else "") \
        + (f" --step-threads {args.step_threads}" if args.step_threads != 2 else "") \
        + (f" --latency --threads {args.threads or 'default'} --frames {args.frames}" if args.latency else "")

    def save_rows(rows: list) -> None:  # after every group: a run stopped by a time limit keeps its rows
        write_json({"title": title, "machine": machine, "rows": [list(r) for r in rows]}, args.json)
    rows = collect_rows(opts, save_rows if args.json else None)
    table = benchmark_markdown(rows, machine, title)
    sys.stdout.write(table)
    if not args.no_append:
        out = Path(args.out)
        if not out.exists():
            out.write_text("# Benchmarks\n\nTables appended by `python tools/benchmark.py`; newest last.\n\n")
        with open(out, "a", encoding="utf-8") as f:
            f.write("\n" + table)
        log.info("appended to %s", out)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
