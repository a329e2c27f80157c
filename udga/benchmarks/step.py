"""The CPU training step of the synthetic tables (issue 26, item 5): ``tools/train.py`` itself on the demo world.

:func:`train_speed` runs ``python tools/train.py <config> train.max_iters=<iters>`` in a fresh process with
``OMP_NUM_THREADS=<threads>`` and a temporary work dir (no evaluation), and reads from its ``log.jsonl``:

- ``samples_per_s``: the trainer's own figure at the last record (what the issue's goal is stated in), over the
  record's logging window (``udga.engine.runlog.Throughput``: its data waits and the log step's ``grad_share_*``
  diagnostic included). Before commit 882503b it was the log step alone, which that
  diagnostic's extra backward passes slow by about 30 % on DG;
- ``step_ms``: the wall time per step over the last logging window;
- ``cpu_s_per_sample``: the process's and its DataLoader workers' CPU seconds over the whole run per sample
  (``RUSAGE_CHILDREN``; start-up and the first steps included): much less sensitive than the wall time to other work
  on the machine, so an A/B of a lever on a busy machine reads this column.

:func:`cpu_step_rows` does so for DT and DG (temporal pairs on, the synthetic DG config) with each lever of
:data:`LEVERS` on its own, then all of them together (the issue's goal is stated with the fastest options on). Goals on the idle 2-core machine at 2 threads: >= 16 samples/s DT and >= 8 DG.
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Optional, Sequence

from udga.benchmarks.loader import children_cpu_s
from udga.config.errors import ConfigError
from udga.config.overrides import quote
from udga.engine.schema import load_config

__all__ = ["CASES", "GOALS", "LEVERS", "case_overrides", "cpu_step_rows", "select_levers", "train_speed"]

ROOT = Path(__file__).resolve().parents[2]
CASES = (("DT", "configs/synthetic/lyft2nusc_dt.yaml"), ("DG", "configs/synthetic/lyft2nusc_dg.yaml"))
GOALS = {"DT": 16.0, "DG": 8.0}  # samples/s on the idle 2-core machine, 2 threads (the goal)
NO_GRAD_SHARES = "train.grad_share_module="  # the log steps' grad_share_* diagnostic off: logging only, the run's numbers stay
COMPILE_LOSSES = "train.compile_losses=inductor"  # the DG losses compiled; DT has none to compile (its rows leave it out)
LEVERS = (  # name, overrides: each against the defaults (the tables' numbers come from the defaults)
    ("defaults", ()),
    ("1 loader worker", ("data.num_workers=1",)),
    ("channels_last", ("train.channels_last=true",)),
    ("fused AdamW", ("optim.fused=true",)),
    ("compile_backbone inductor", ("train.compile_backbone=inductor",)),
    ("AMP bf16 (changes numbers)", ("train.amp=bf16",)),
    ("grad-share diagnostic off", (NO_GRAD_SHARES,)),
    ("compile_losses inductor (DG)", (COMPILE_LOSSES,)),
    ("all of them (the fastest options on)", ("train.channels_last=true", "optim.fused=true",
                                              "train.compile_backbone=inductor", "train.amp=bf16", NO_GRAD_SHARES,
                                              COMPILE_LOSSES)),
    ("all but inductor", ("train.channels_last=true", "optim.fused=true", "train.amp=bf16", NO_GRAD_SHARES)),
)


def train_speed(config: str | os.PathLike, roots: Sequence[str], overrides: Sequence[str] = (), iters: int = 40,
                threads: int = 2, timeout_s: float = 900.0, processes: int = 1) -> dict[str, Any]:
    """Speed of ``iters`` training steps of ``config`` (``roots``: the data root overrides) in a fresh process, or in
    ``processes`` identical ones side by side (each with ``threads`` threads and its own work dir), as the synthetic
    tables' runs share the machine (``tools/reproduce.py`` runs two at a time with one thread each).

    Returns ``samples_per_s`` (summed over the processes: what the machine trains), ``per_process`` (each one's
    samples/s), ``step_ms`` (the median process's), ``cpu_s_per_sample``, ``threads``, ``iters`` and ``processes``.

    Raises:
        ConfigError: an override the config does not have (checked here, before any process starts).
        ValueError: ``processes`` < 1.
        RuntimeError: a training process failed (its last output lines in the message).
    """
    if processes < 1:
        raise ValueError(f"processes must be >= 1, got {processes}")
    batch = load_config(config, [*roots, *overrides]).data.batch_size
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    with contextlib.ExitStack() as stack:
        works = [Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="udga_step_"))) for _ in range(processes)]
        cmds = [[sys.executable, str(ROOT / "tools" / "train.py"), str(config), *roots, *overrides,
                 f"train.max_iters={iters}", f"train.log_interval={max(iters // 4, 1)}", "train.eval_domains=[]",
                 f"train.work_dir={quote(str(work / 'run'))}"] for work in works]
        cpu0 = children_cpu_s()
        outs = [stack.enter_context(open(work / "output.txt", "w+", encoding="utf-8")) for work in works]  # files, not pipes: no process blocks on a full pipe
        procs = [subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT) for cmd, out in zip(cmds, outs)]
        try:
            for proc in procs:
                proc.wait(timeout=timeout_s)
        finally:
            for proc in procs:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
        cpu = children_cpu_s() - cpu0
        for proc, cmd, work in zip(procs, cmds, works):
            if proc.returncode != 0:
                tail = "\n".join((work / "output.txt").read_text(encoding="utf-8").splitlines()[-8:])
                raise RuntimeError(f"train_speed: {' '.join(cmd[1:])} exited with {proc.returncode}:\n{tail}")
        speeds = [_logged_speed(work / "run" / "log.jsonl", config) for work in works]
    return {"samples_per_s": sum(r["samples_per_s"] for r in speeds), "per_process": [r["samples_per_s"] for r in speeds],
            "step_ms": float(statistics.median(r["step_ms"] for r in speeds)),
            "cpu_s_per_sample": cpu / (processes * iters * batch), "threads": float(threads), "iters": float(iters),
            "processes": float(processes)}


def _logged_speed(log: Path, config: str | os.PathLike) -> dict[str, float]:
    """``samples_per_s`` of a run's last record and its ``step_ms`` over the last logging window (log.jsonl)."""
    records = [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines() if line.strip()]
    steps = [r for r in records if "samples_per_s" in r and "step" in r]
    if len(steps) < 2:
        raise RuntimeError(f"train_speed: {config} logged fewer than two steps ({log})")
    last, before = steps[-1], steps[-2]
    return {"samples_per_s": float(last["samples_per_s"]),
            "step_ms": 1000.0 * (last["time"] - before["time"]) / (last["step"] - before["step"])}


def select_levers(names: str) -> tuple[tuple[str, Sequence[str]], ...]:
    """The levers of :data:`LEVERS` named in ``names`` (comma separated, in :data:`LEVERS`' order); "" is all.

    Raises:
        ValueError: a name that is not a lever (the known names listed).
    """
    if not names.strip():
        return LEVERS
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = [name for name, _ in LEVERS]
    unknown = [n for n in wanted if n not in known]
    if unknown:
        raise ValueError(f"unknown step lever(s) {unknown}; the levers are {known}")
    return tuple(lever for lever in LEVERS if lever[0] in wanted)


def case_overrides(case: str, overrides: Sequence[str]) -> Optional[tuple[str, ...]]:
    """A lever's overrides for ``case``: DT has no DG loss, so ``train.compile_losses`` is left out of its runs
    (``train.compile_losses`` without a DG loss is an error); None when nothing of the lever is left (no DT row)."""
    if case == "DG" or COMPILE_LOSSES not in overrides:
        return tuple(overrides)
    rest = tuple(o for o in overrides if o != COMPILE_LOSSES)
    return rest or None


def cpu_step_rows(roots: Sequence[str], iters: int = 40, threads: int = 2,
                  levers: Sequence[tuple[str, Sequence[str]]] = LEVERS, repeats: int = 1,
                  processes: int = 1) -> list[tuple[str, str, Any]]:
    """(name, metric, value) rows: :func:`train_speed` of every case of :data:`CASES` with each lever on its own;
    a lever that fails (e.g. no C++ compiler for inductor) gives a row with its error instead of numbers.

    ``repeats`` > 1 runs every row that many times, round robin over the rows (so a drift of the machine's load spreads
    over all of them), and reports each metric's median with the spread of ``step_ms`` (min, max). ``processes`` > 1
    runs that many copies side by side (:func:`train_speed`): ``samples_per_s`` is then their sum, and the goal row says
    so (the issue's goal is one process's figure)."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    runs: dict[tuple[str, str], list[dict[str, float]]] = {}
    errors: dict[tuple[str, str], str] = {}
    for _ in range(repeats):
        for case, config in CASES:
            for lever, overrides in levers:
                todo = case_overrides(case, overrides)
                if (case, lever) in errors or todo is None:
                    continue
                try:
                    runs.setdefault((case, lever), []).append(train_speed(ROOT / config, roots, todo, iters, threads,
                                                                         processes=processes))
                except (RuntimeError, ConfigError) as err:
                    errors[(case, lever)] = str(err).splitlines()[-1]
    rows: list[tuple[str, str, Any]] = []
    for case, config in CASES:
        for lever, overrides in levers:
            if case_overrides(case, overrides) is None:
                continue
            layout = f"{threads} threads" if processes == 1 else f"{processes} runs side by side x {threads} threads, summed"
            name = f"CPU step {case} ({config}, {layout}, {iters} steps{_runs(repeats)}): {lever}"
            if (case, lever) in errors:
                rows.append((name, "error", errors[(case, lever)]))
                continue
            got = runs[(case, lever)]
            med = {k: float(statistics.median(r[k] for r in got)) for k in ("samples_per_s", "step_ms", "cpu_s_per_sample")}
            rows += [(name, k, round(v, 4)) for k, v in med.items()]
            if repeats > 1:
                # the same rounding as the median's, so that min <= median <= max holds in the printed figures too
                lo, hi = (round(f(r["step_ms"] for r in got), 4) for f in (min, max))
                rows.append((name, "step_ms min / max", f"{lo} / {hi}"))
            goal = f"meets goal >= {GOALS[case]:g} samples/s" if processes == 1 else f"sum meets goal >= {GOALS[case]:g} samples/s"
            rows.append((name, goal, med["samples_per_s"] >= GOALS[case]))
    return rows


def _runs(repeats: int) -> str:
    return f", median of {repeats} runs" if repeats > 1 else ""
