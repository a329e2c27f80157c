"""Profile training steps of a config with torch.profiler: where a step's time goes.

    python tools/profile_step.py configs/synthetic/lyft2nusc_dg.yaml [--steps 20] [--warmup 5]
        [--top 25] [--out profile.json] [key=value ...]

Builds the run exactly as ``tools/train.py`` does (same model, loss, data loader; a temporary
work dir, no evaluation), runs ``--warmup`` steps unprofiled, then ``--steps`` steps under
``torch.profiler``, and prints (1) the step's phases: waiting for the data loader, forward + loss,
backward, the optimizer and the gradient-share diagnostic (the trainer's ``udga.*`` labels), in ms
per step; (2) the ``--top`` operators by self CPU time. ``--out`` writes both as JSON
(docs/benchmarks.md records them). Set the threads as the runs use them (OMP_NUM_THREADS).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from udga.config.overrides import quote  # noqa: E402
from udga.engine.cli import add_config_arguments, config_and_overrides, run_cli  # noqa: E402
from udga.utils import setup_logging  # noqa: E402

PHASES = ("udga.data", "udga.forward_loss", "udga.det_loss", "udga.dg_losses", "udga.backward", "udga.optimizer",
          "udga.grad_shares")


def label_children(model: torch.nn.Module) -> list[str]:
    """Give each direct child module's forward a profiler label ``model.<name>`` (forward hooks)."""
    names = []
    for name, child in model.named_children():
        def pre(mod, args, label=f"model.{name}"):  # noqa: ARG001 - hook signature
            mod._udga_rf = torch.profiler.record_function(label)
            mod._udga_rf.__enter__()

        def post(mod, args, out):  # noqa: ARG001 - hook signature
            mod._udga_rf.__exit__(None, None, None)
        child.register_forward_pre_hook(pre)
        child.register_forward_hook(post)
        names.append(f"model.{name}")
    return names


def profile(config: str, overrides: list[str], steps: int, warmup: int, top: int) -> dict:
    """Phase times (ms per step) and the top operators of ``steps`` profiled optimizer steps."""
    from udga.engine.build import build_model
    from udga.engine.run import build_trainer, setup

    with tempfile.TemporaryDirectory() as work:
        cfg, ctx, work_dir, _ = setup(config, [*overrides, f"train.work_dir={quote(str(work))}", "train.eval_interval=0",
                                               "train.tb_image_interval=0"], resume=False)
        model = build_model(cfg, ctx.device)
        children = label_children(model)
        trainer = build_trainer(cfg, ctx, work_dir, model)
        trainer.evaluate_fn = None
        batches = iter(trainer.loader)

        def step() -> None:
            nonlocal batches
            with torch.profiler.record_function("udga.data"):
                group = list(itertools.islice(batches, trainer.accum))
                if len(group) < trainer.accum:  # next epoch
                    batches = iter(trainer.loader)
                    group = list(itertools.islice(batches, trainer.accum))
            trainer.optimizer_step(group)

        for _ in range(warmup):
            step()
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            t0 = time.perf_counter()
            for _ in range(steps):
                step()
            wall = time.perf_counter() - t0
    events = prof.key_averages()
    phases = {e.key: e.cpu_time_total / 1e3 / steps for e in events if e.key in PHASES}
    modules = {e.key: e.cpu_time_total / 1e3 / steps for e in events if e.key in children}
    ops = sorted((e for e in events if not e.key.startswith(("udga.", "model."))), key=lambda e: e.self_cpu_time_total, reverse=True)
    return {
        "config": config, "overrides": overrides, "steps": steps, "batch_size": cfg.data.batch_size,
        "threads": torch.get_num_threads(), "ms_per_step": 1e3 * wall / steps,
        "samples_per_s": steps * trainer.samples_per_step / wall, "phases_ms": phases, "forward_ms": modules,
        "top_ops": [{"op": e.key, "self_cpu_ms_per_step": e.self_cpu_time_total / 1e3 / steps, "calls_per_step": e.count / steps}
                    for e in ops[:top]],
    }


def format_report(r: dict) -> str:
    lines = [f"{r['config']} {' '.join(r['overrides'])}: {r['ms_per_step']:.1f} ms per step "
             f"({r['samples_per_s']:.2f} samples/s, batch {r['batch_size']}, {r['threads']} threads, {r['steps']} steps)",
             "phase                 ms/step  share"]
    for name in PHASES:
        if name in r["phases_ms"]:
            ms = r["phases_ms"][name]
            lines.append(f"{name:<20} {ms:8.1f}  {100 * ms / r['ms_per_step']:5.1f} %")
    lines += [f"  forward of {name:<20} {ms:8.1f}" for name, ms in r["forward_ms"].items()]
    lines.append("operator (self CPU)                         ms/step  calls/step")
    lines += [f"{o['op'][:42]:<42} {o['self_cpu_ms_per_step']:8.2f}  {o['calls_per_step']:8.1f}" for o in r["top_ops"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p)
    p.add_argument("--steps", type=int, default=20, help="profiled optimizer steps")
    p.add_argument("--warmup", type=int, default=5, help="unprofiled steps first")
    p.add_argument("--top", type=int, default=25, help="operators listed")
    p.add_argument("--out", default=None, help="also write the report as JSON here")
    args = p.parse_intermixed_args(argv)
    if args.steps < 1 or args.warmup < 0:
        p.error("--steps must be >= 1 and --warmup >= 0")
    config, overrides = config_and_overrides(p, args)
    setup_logging()
    report = profile(config, overrides, args.steps, args.warmup, args.top)
    print(format_report(report))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
