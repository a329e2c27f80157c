"""The rows of ``tools/benchmark.py``: each benchmark of this package (and the op-level one beside its op), run and tabulated.

Every function takes :class:`BenchOptions` and returns ``[(benchmark, metric, value), ...]``
rows for :func:`udga.benchmarks.training.benchmark_markdown`.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from udga.benchmarks import gpu as bg
from udga.benchmarks.evaluation import benchmark_intervals, benchmark_vs_devkit
from udga.benchmarks.generation import benchmark_generation, benchmark_stages
from udga.benchmarks.index import benchmark_metadata_scale
from udga.benchmarks.loader import loader_throughput_rows
from udga.benchmarks.step import cpu_step_rows, select_levers
from udga.benchmarks.latency import build_case, latency_goal_rows, latency_rows
from udga.benchmarks.losses import benchmark_dg_losses, benchmark_photometric_error
from udga.benchmarks.model import benchmark_train_step
from udga.benchmarks.reader import benchmark_reader
from udga.benchmarks.training import (
    adapter_parameter_counts, benchmark_data_loading, benchmark_dg_overhead, benchmark_training_isolated,
)
from udga.config.overrides import quote
from udga.data.synthetic import generate
from udga.deploy.onnx_detector import import_onnxruntime
from udga.engine.schema import load_config
from udga.ops.benchmark import benchmark_deform_attn, benchmark_voxel_pool
from udga.utils import get_logger


@dataclass
class BenchOptions:
    """What ``tools/benchmark.py`` was asked for."""

    device: str = "cpu"  # cpu or cuda[:N]
    quick: bool = False  # fewer repeats and smaller cases (smoke run)
    presets: tuple[str, ...] = ("cpu_tiny", "cpu_small", "bevdepth_r50")  # model presets to time
    batch_size: Optional[int] = None  # training batch (default: the config's on CUDA, 1 on CPU)
    only: tuple[str, ...] = ()  # row groups to run (names of GROUPS); empty: every group of the device
    data_root: Optional[str] = None  # gpu group: a synthetic nusc root at 1600x900 (default: one is written to a temporary folder)
    latency_presets: tuple[str, ...] = ("cpu_tiny", "bevdepth_r50")  # latency groups: the presets (docs/benchmarks.md)
    latency_frames: int = 50  # latency groups: timed frames per backend, after 5 warm-up frames (quick: 5 after 1)
    threads: Optional[int] = None  # latency groups: PyTorch and ONNX Runtime intra-op threads (None: torch's count)
    latency_backends: tuple[str, ...] = ("eager", "eager_static", "onnxruntime")  # latency groups (udga.benchmarks.latency.BACKENDS)
    meta_fraction: float = 0.25  # index group: the fraction of nuScenes v1.0-trainval's metadata rows (quick: 1/64)
    step_levers: str = ""  # step group: lever names of udga.benchmarks.step.LEVERS, comma separated ("" = all)
    step_repeats: int = 1  # step group: runs per row (round robin), medians reported
    step_processes: int = 1  # step group: runs side by side per row (their samples/s summed)
    step_threads: int = 2  # step group: OMP threads of each run


ROOT = Path(__file__).resolve().parents[2]  # the repository (configs/ live there)
# the DG step of the real configs (configs/*_dg.yaml): L_ov (distribution form) + L_p, no L_d
DG = ["loss.depth_weight=0.0", "loss.overlap_weight=30.0", "loss.photometric_weight=2.0", "loss.overlap.form=distribution"]
PRESETS = {name: (f"configs/model/{name}.yaml", DG) for name in ("cpu_tiny", "cpu_small", "bevdepth_r50")}
log = get_logger(__name__)


def _rows(name: str, result: dict, keys: list[str]) -> list[tuple[str, str, object]]:
    return [(name, k, result[k]) for k in keys if k in result and result[k] is not None]


def training_rows(args: BenchOptions) -> list:
    rows = []
    for preset in args.presets:
        amp = ["train.amp=bf16"] if args.device.startswith("cuda") else []
        path, extra = PRESETS[preset]
        cfg = load_config(ROOT / path, [*extra, *amp])
        bs = args.batch_size or (cfg.data.batch_size if args.device.startswith("cuda") else 1)
        r = benchmark_training_isolated(ROOT / path, [*extra, *amp], device=args.device, steps=2 if args.quick else 5,
                                        warmup=1, batch_size=bs)  # a fresh process: this preset's peak memory
        name = f"train {preset} ({r['input'][0]}x{r['input'][1]}, {r['cameras']} cams, batch {bs}, amp {r['amp']})"
        rows += _rows(name + ", Eq. 8 step (fresh process)", r,
                      ["samples_per_s", "step_ms", "peak_mem_mib", "baseline_mem_mib", "params_m"])
        d = benchmark_train_step(cfg.model, cfg.data.input_size, batch_size=bs, steps=2 if args.quick else 5, device=args.device)
        rows.append((name + ", detector-only step", "step_ms", 1000 * d["step_s"]))
    return rows


MEMORY_SIZES = ((256, 704), (384, 704))  # the R50 inputs of the paper's configs and of the released code


def memory_rows(args: BenchOptions) -> list:
    """Peak memory of one R50 DG step (batch 1, a fresh process each) at the two input sizes, with and without
    activation checkpointing of the image trunk and the DepthNet's residual blocks (CPU: peak RSS; CUDA: the
    allocator's peak)."""
    rows = []
    path, extra = PRESETS["bevdepth_r50"]
    for H, W in MEMORY_SIZES:
        for on in (False, True):
            flag = str(on).lower()
            r = benchmark_training_isolated(ROOT / path, [*extra, f"data.input_size=[{H},{W}]", f"model.backbone.checkpointing={flag}",
                                                          f"model.depthnet.checkpointing={flag}"],
                                            device=args.device, steps=1 if args.quick else 2, warmup=1, batch_size=1)
            rows += _rows(f"memory bevdepth_r50 {H}x{W}, batch 1, checkpointing {'on' if on else 'off'} (fresh process)", r,
                          ["peak_mem_mib", "baseline_mem_mib", "step_ms"])
    return rows


def dg_overhead_rows(args: BenchOptions) -> list:
    path, extra = PRESETS["cpu_small"]
    cfg = load_config(ROOT / path, [*extra, *(["train.amp=bf16"] if args.device.startswith("cuda") else [])])
    r = benchmark_dg_overhead(cfg, args.device, repeats=3 if args.quick else 9, warmup=1, batch_size=1)
    name = (f"L_ov + L_p overhead, cpu_small step (λ_ov {cfg.loss.overlap_weight:g}, λ_p {cfg.loss.photometric_weight:g} "
            f"vs 0; interleaved, medians of {r['repeats']})")
    return _rows(name, r, ["step_ms_dg_on", "step_ms_dg_off", "dg_overhead_frac", "target_frac", "meets_target"])


PAPER_PARAMS = "8.8M trainable (Ours) / 51.7M total (Full FT)"


def adapter_rows(args: BenchOptions) -> list:  # noqa: ARG001 - the same for every device
    cfg = load_config(ROOT / PRESETS["bevdepth_r50"][0])
    rows = [("adapters bevdepth_r50 (paper)", "trainable / total", PAPER_PARAMS)]
    for variant, table in adapter_parameter_counts(cfg).items():
        for loc, r in table.items():
            if r["total"]:
                rows.append((f"adapters bevdepth_r50 {variant}", f"{loc} trainable / total (M)",
                             f"{r['trainable'] / 1e6:.2f} / {r['total'] / 1e6:.2f}"))
    return rows


FULL_NUSCENES = 34149  # samples of nuScenes v1.0-trainval


def reader_rows(args: BenchOptions) -> list:
    n = 1000 if args.quick else 10000  # ~1/3 of nuScenes: well under 30 s; scaled to the full set below
    r = benchmark_reader(num_samples=n)
    r["build_full_s"] = FULL_NUSCENES / r["frames_per_s"]
    r["load_and_build_full_s"] = (r["load_tables_s"] + r["frames_s"]) * FULL_NUSCENES / r["samples"]
    return _rows(f"nuScenes-schema reader ({int(r['samples'])} samples, {int(r['annotations'])} annotations; "
                 f"*_full_s extrapolated to {FULL_NUSCENES})", r,
                 ["frames_per_s", "load_tables_s", "frames_s", "build_full_s", "load_and_build_full_s"])


INDEX_KEYS = ["table_mib", "write_s"] + [f"{case}_{k}" for case in ("cold", "warm", "devkit")
                                         for k in ("s", "peak_mib", "base_mib", "full_s", "full_mib")] + ["cold_meets_goal", "warm_meets_goal"]


def index_rows(args: BenchOptions) -> list:
    """The frame index at metadata scale: cold / warm cache and the devkit, each in a fresh process (udga.benchmarks.index)."""
    fraction = 1 / 64 if args.quick else args.meta_fraction
    r = benchmark_metadata_scale(fraction)
    return _rows(f"frame index, {fraction:.4g} of nuScenes v1.0-trainval metadata ({int(r['rows_samples'])} samples, sweeps; "
                 "read_frames train + val; *_full_* extrapolated; goals cold <= 25 s / 3 GiB, warm <= 3 s / 1 GiB)", r, INDEX_KEYS)


def loader_rows(args: BenchOptions, tmp: str) -> list:
    """One DataLoader worker at 1600x900 with temporal pairs and reduced decoding off / on (udga.benchmarks.loader)."""
    root = Path(args.data_root) if args.data_root else bg.synthetic_root(Path(tmp) / "syn1600", scenes=2 if args.quick else 3,
                                                                         frames=3 if args.quick else 4, workers=2)
    return loader_throughput_rows(ROOT / PRESETS["bevdepth_r50"][0], root, samples=4 if args.quick else 24)


def step_rows(args: BenchOptions) -> list:
    """The synthetic tables' CPU training step (tools/train.py on the demo world, 2 threads or ``--step-threads``,
    ``--step-processes`` runs side by side) with each speed lever
    on its own (udga.benchmarks.step); the demo world is ``--data-root`` (holding lyft/ and nusc/) or data/synthetic."""
    root = Path(args.data_root) if args.data_root else ROOT / "data" / "synthetic"
    missing = [rig for rig in ("lyft", "nusc") if not (root / rig).is_dir()]
    if missing:
        raise FileNotFoundError(f"the step group needs the demo world's {missing} under {root} "
                                "(python tools/make_synthetic.py --out data/synthetic --preset demo --rigs nusc,lyft makes it, or pass --data-root)")
    roots = [f"data.source.root={quote(str(root / 'lyft'))}", f"data.target.root={quote(str(root / 'nusc'))}"]
    return cpu_step_rows(roots, iters=8 if args.quick else 40, threads=args.step_threads, levers=select_levers(args.step_levers),
                         repeats=args.step_repeats, processes=args.step_processes)


def data_rows(args: BenchOptions, tmp: str) -> list:
    generate(tmp, ["lyft"], scenes=2, frames=4 if args.quick else 8, seed=0, width=352, height=198)
    cfg = load_config(ROOT / PRESETS["cpu_small"][0], [f"data.source.root={quote(f'{tmp}/lyft')}", "data.batch_size=2"])
    batches = 6 if args.quick else 48
    r = benchmark_data_loading(cfg, workers=(0, 1, 2), batches=batches)
    return _rows(f"data loading (cpu_small input, batch 2, {batches} batches, persistent workers)", r, sorted(r))


def voxel_pool_rows(args: BenchOptions) -> list:
    r = benchmark_voxel_pool(args.device, repeats=3 if args.quick else 10)
    return _rows("voxel_pool vs QuickCumsum (BEVDepth size)", r,
                 ["voxel_pool_ms", "quick_cumsum_ms", "speedup", "voxel_pool_peak_mib", "memory_ratio", "max_abs_diff"])


def deform_attn_rows(args: BenchOptions) -> list:
    r = benchmark_deform_attn(args.device, repeats=3 if args.quick else 10, **({"Q": 400} if args.quick else {}))
    B, Q, M, Cd, L, P = r["shape_BQMCdLP"]
    return _rows(f"deformable attention, grid_sample vs plain reference (B*N {B}, {Q} queries, {M} heads x {Cd}, "
                 f"{L} level, {P} points; bevformer_tiny's spatial cross-attention)", r,
                 ["grid_sample_ms", "reference_ms", "speedup", "grid_sample_peak_mib", "memory_ratio", "max_abs_diff"])


def _gpu_sizes(args: BenchOptions) -> tuple[int, int, int]:
    return ((2, 1) if args.quick else (5, 2)) + (args.batch_size or 8,)


def gpu_step_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    """The bevdepth_r50 step per eager speed lever (udga.benchmarks.gpu.LEVERS) and at batch 1/4/8."""
    steps, warmup, batch = _gpu_sizes(args)
    preset = ROOT / PRESETS["bevdepth_r50"][0]
    rows, results = bg.lever_rows(preset, DG, args.device, bg.LEVERS[:-1], batch=batch, steps=steps, warmup=warmup)
    return rows + bg.batch_rows(preset, DG, args.device, sorted({1, 4, batch}), steps, warmup,
                                known={batch: results["+ amp bf16"]})


def gpu_data_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    """Loading (pinned memory, persistent workers) and JPEG decoding (CPU vs GPU) of 1600x900 images."""
    preset = ROOT / PRESETS["bevdepth_r50"][0]
    root = Path(args.data_root) if args.data_root else bg.synthetic_root(Path(tmp) / "syn1600", scenes=4 if args.quick else 16)
    rows = bg.loader_rows(preset, root, args.device, workers=4 if args.quick else 16, quick=args.quick)
    return rows + bg.decode_rows(root, args.device)


def gpu_compile_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    """The last lever, torch.compile of the backbone (inductor), on top of the others (speed-ups from ``done``)."""
    steps, warmup, batch = _gpu_sizes(args)
    speeds = bg.step_speeds(done)
    previous = speeds.get(bg.lever_label(bg.LEVERS[-2][0], batch))
    fp32 = speeds.get(bg.lever_label(bg.LEVERS[0][0], batch))
    return bg.lever_rows(ROOT / PRESETS["bevdepth_r50"][0], DG, args.device, bg.LEVERS[-1:], batch=batch, steps=steps,
                         warmup=warmup, previous=previous, fp32=fp32)[0]


def gpu_goal_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    return bg.goal_rows(done)


def other_rows(args: BenchOptions) -> list:
    rows = []
    r = benchmark_vs_devkit(n_frames=600 if args.quick else 6000, run_devkit=not args.quick)
    rows += _rows(f"evaluation ({r['n_frames']} frames)", r, ["ours_s", "devkit_s", "speedup", "max_abs_diff"])
    r = benchmark_intervals(draws=200 if args.quick else 1000)
    rows += _rows(f"depth metrics per frame (6 x 56 x 8 x 20) and scene bootstrap ({r['draws']} draws, "
                  f"{r['n_frames']} frames, {r['scenes']} scenes)", r, ["depth_ms_per_frame", "score_s", "bootstrap_s"])
    hw = (96, 256) if args.quick else (256, 704)
    r = benchmark_dg_losses(input_hw=hw, device=args.device, repeats=2 if args.quick else 5)
    rows += _rows(f"L_ov + L_p forward+backward ({hw[0]}x{hw[1]})", r, ["dg_ms", "pairs"])
    r = benchmark_photometric_error(repeats=3 if args.quick else 7)
    rows += _rows("L_p photometric error, 2 x 24 pair maps of 3 x 64 x 160, forward+backward: chunked vs one-pass reference",
                  r, ["chunked_ms", "reference_ms", "speedup", "identical"])
    r = benchmark_stages(scenes=1 if args.quick else 2, frames=3 if args.quick else 10)
    rows += _rows(f"synthetic generation CPU per frame ({r['width']}x{r['height']}, {r['cameras']} cams, 1 process)",
                  r, ["render_s", "jpeg_s", "lidar_s", "cpu_s_per_frame"])
    r = benchmark_generation(scenes=1 if args.quick else 4, frames=2 if args.quick else 6)
    rows += _rows(f"synthetic generation ({r['width']}x{r['height']}, {r['cameras']} cams + LiDAR, "
                  f"{r['workers']} workers)", r, ["frames_per_s", "steady_frames_per_s", "camera_images_per_s",
                                                  "target_frames_per_s", "meets_target"])
    return rows




def _latency(args: BenchOptions, tmp: str, device: str, backends: tuple[str, ...]) -> list:
    """Per latency preset: the rows of ``backends`` on ``device`` and the goal (ONNX Runtime <= eager)."""
    frames, warmup = (5, 1) if args.quick else (args.latency_frames, 5)
    rows = []
    for preset in args.latency_presets:
        onnx = Path(tmp) / f"latency_{preset}.onnx" if "onnxruntime" in backends else None
        case = build_case(preset, ROOT / PRESETS[preset][0], device=device, onnx_path=onnx)
        part, results = latency_rows(case, backends, frames, warmup, args.threads)
        rows += part + latency_goal_rows(case, results)
    return rows


def latency_cpu_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    """The latency protocol on the CPU: PyTorch eager (as trained, and with the export's static lift) and ONNX Runtime."""
    return _latency(args, tmp, "cpu", args.latency_backends)


def gpu_latency_rows(args: BenchOptions, tmp: str, done: list) -> list:  # noqa: ARG001 - group signature
    """The same rows on CUDA; ONNX Runtime only where onnxruntime-gpu gives the CUDA provider (else a row says so)."""
    cuda_ort = "CUDAExecutionProvider" in import_onnxruntime().get_available_providers()
    backends = tuple(b for b in args.latency_backends if cuda_ort or b != "onnxruntime")
    rows = _latency(args, tmp, args.device, backends)
    if not cuda_ort:
        rows.append(("latency onnxruntime on CUDA", "skipped", "no CUDAExecutionProvider (pip install onnxruntime-gpu)"))
    return rows


GROUPS = {  # name -> (args, temporary folder, rows so far) -> rows; in the order of the table; gpu_* on CUDA only
    "training": lambda args, tmp, done: training_rows(args),
    "dg_overhead": lambda args, tmp, done: dg_overhead_rows(args),
    "adapters": lambda args, tmp, done: adapter_rows(args),
    "data": lambda args, tmp, done: data_rows(args, tmp),
    "reader": lambda args, tmp, done: reader_rows(args),
    "index": lambda args, tmp, done: index_rows(args),
    "loader": lambda args, tmp, done: loader_rows(args, tmp),
    "step": lambda args, tmp, done: step_rows(args),
    "voxel_pool": lambda args, tmp, done: voxel_pool_rows(args),
    "deform_attn": lambda args, tmp, done: deform_attn_rows(args),
    "other": lambda args, tmp, done: other_rows(args),
    "latency": latency_cpu_rows,
    "memory": lambda args, tmp, done: memory_rows(args),
    "gpu_steps": gpu_step_rows,
    "gpu_data": gpu_data_rows,
    "gpu_compile": gpu_compile_rows,
    "gpu_goal": gpu_goal_rows,
    "gpu_latency": gpu_latency_rows,
}
ALIASES = {"gpu": ("gpu_steps", "gpu_data", "gpu_compile", "gpu_goal", "gpu_latency", "memory")}  # --only gpu (memory: the CUDA rows of the checkpointing table)
OPT_IN = ("latency", "memory", "index", "loader", "step")  # run only when asked for (--latency, --only latency / memory / index / loader / step): minutes each on a CPU


def selected_groups(args: BenchOptions) -> list[str]:
    """``args.only`` (checked; ``gpu`` stands for every gpu_* group) or every group that runs on ``args.device``."""
    cuda = args.device.startswith("cuda")
    if not args.only:
        return [g for g in GROUPS if (cuda or not g.startswith("gpu_")) and g not in OPT_IN]
    wanted = {g for name in args.only for g in ALIASES.get(name, (name,))}
    unknown = sorted(wanted - set(GROUPS))
    if unknown:
        raise ValueError(f"unknown benchmark group(s) {unknown}; available: {', '.join([*GROUPS, *ALIASES])}")
    gpu = sorted(g for g in wanted if g.startswith("gpu_"))
    if gpu and not cuda:
        raise ValueError(f"the benchmark group(s) {gpu} need --device cuda (got --device {args.device})")
    return [g for g in GROUPS if g in wanted]


def collect_rows(args: BenchOptions, progress: Optional[Callable[[list], None]] = None) -> list:
    """The rows of the selected groups, in the order of the table; ``progress(rows so far)`` after each group
    (``tools/benchmark.py --json`` rewrites its file, so a run stopped by a time limit keeps what it measured)."""
    groups = selected_groups(args)
    with tempfile.TemporaryDirectory() as tmp:
        rows: list = []
        for name in groups:
            log.info("benchmark group %s", name)
            rows += GROUPS[name](args, tmp, rows)
            if progress is not None:
                progress(rows)
        return rows
