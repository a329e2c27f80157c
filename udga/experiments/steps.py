"""The steps every stage of the reproduction is made of: run a tool in a fresh process, skip a
finished run, time it, generate a missing synthetic world.

Each training, adaptation and evaluation runs as its command-line tool (``tools/train.py``, ...)
in its own Python process, exactly as a user would type it and as the results files record it
(``argv`` in ``env.json``); a run that finished (``status.json`` says so) is reused, and one that
stopped half way resumes (``--auto-resume``).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

from udga.engine.workdir import read_status
from udga.utils import get_logger

__all__ = ["Steps", "StepError", "RIGS_OF", "finished", "wall", "world_ready"]

logger = get_logger("udga.experiments")
RIGS_OF = {"lyft2nusc": ("lyft", "nusc"), "nusc2nusc_height": ("nusc", "nusc_height")}  # task -> (source, target) rig


class StepError(RuntimeError):
    """A tool run by a stage exited with an error: the message names the command, ``returncode`` is its status."""

    def __init__(self, message: str, returncode: int) -> None:
        super().__init__(message)
        self.returncode = returncode


def finished(run_dir: str | os.PathLike) -> bool:
    """Whether the training run in ``run_dir`` completed (its ``status.json`` says ``finished``)."""
    status = read_status(run_dir)
    return bool(status and status.get("finished"))


def wall(run_dir: str | os.PathLike) -> float:
    """The wall time in seconds that :meth:`Steps.timed` stored for ``run_dir`` (0 when none)."""
    path = Path(run_dir) / "wall_s.txt"
    return float(path.read_text(encoding="utf-8").strip()) if path.is_file() else 0.0


def world_ready(data: str | os.PathLike, rig: str) -> bool:
    """Whether the synthetic world of ``rig`` under ``data`` has been written (its sample table exists)."""
    return (Path(data) / rig / "v1.0-trainval" / "sample.json").is_file()


@dataclass
class Steps:
    """Runs the tools of one reproduction.

    ``root``: the repository (``tools/`` and ``configs/`` live there; commands run in it);
    ``data``: the synthetic worlds' folder; ``preset``: their size (``demo``; ``tiny`` for tests);
    ``extra``: config overrides appended to every training, adaptation and evaluation;
    ``python``: the interpreter of the tools; ``name``: the prefix of the progress lines.
    """

    root: Path
    data: Path
    preset: str = "demo"
    extra: list[str] = field(default_factory=list)
    python: str = sys.executable
    name: str = "reproduce"
    t0: float = field(default_factory=time.monotonic)

    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self.t0

    def say(self, message: str) -> None:
        """A progress line with the seconds since the start."""
        logger.info("[%s %6ds] %s", self.name, self.elapsed(), message)

    def tool(self, tool: str, *args: str, quiet: bool = False) -> None:
        """Run ``python tools/<tool>.py args`` in :attr:`root` (the caller places :attr:`extra` where it
        belongs); ``quiet`` drops its standard output (its log lines on stderr stay). Raises :class:`StepError`."""
        cmd = [self.python, f"tools/{tool}.py", *args]
        rc = subprocess.run(cmd, cwd=self.root, stdout=subprocess.DEVNULL if quiet else None).returncode
        if rc != 0:
            raise StepError(f"{shlex.join(cmd[1:])} exited with status {rc}", rc)

    def timed(self, run_dir: str | os.PathLike, tool: str, *args: str) -> None:
        """:meth:`tool`, storing its wall time (whole seconds) in ``<run_dir>/wall_s.txt``."""
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        start = time.monotonic()
        self.tool(tool, *args)
        (Path(run_dir) / "wall_s.txt").write_text(f"{int(time.monotonic() - start)}\n", encoding="utf-8")

    def train(self, run_dir: str | os.PathLike, config: str, *overrides: str) -> None:
        """Train ``config`` into ``run_dir`` with ``overrides`` and then :attr:`extra` (a stopped run
        resumes), timed."""
        self.timed(run_dir, "train", config, f"train.work_dir={run_dir}", *overrides, *self.extra, "--auto-resume")

    def train_unless_finished(self, run_dir: str | os.PathLike, config: str, *overrides: str, say: str) -> None:
        """:meth:`train` ``config`` into ``run_dir`` unless that run finished; ``say`` is the progress line
        (the command is appended)."""
        if not finished(run_dir):
            self.say(f"{say} (python tools/train.py {config} {' '.join(overrides)})")
            self.train(run_dir, config, *overrides)

    def eval_without_adapters(self, out: Path, config: str, adapter: Path, base: Path, *overrides: str,
                              quiet: bool = True) -> None:
        """Evaluate the adapter checkpoint ``adapter`` with its adapters removed (the frozen ``base``) on
        the source val split into ``out``; ``overrides`` (data roots, :attr:`extra`, ...) in the caller's order."""
        self.tool("eval", "--config", config, "--checkpoint", str(adapter), "--base", str(base), "--no-adapters",
                  "--domains", "source", "--out-dir", str(out), *overrides, quiet=quiet)

    def adapt_unless_finished(self, run: Path, config: str, split: str, base: Path, *overrides: str, say: str) -> Optional[Path]:
        """Adapt the checkpoint ``base`` with ``config`` on the target's ``split`` labels into ``run`` unless that run
        finished, then evaluate it with its adapters removed on the source (unless done); ``overrides`` (data roots,
        :attr:`extra`, ...) in the caller's order go to both. Returns the ``--no-adapters`` folder (None without an
        ``adapter.pt``: a method that trains the whole model)."""
        if finished(run):
            self.say(f"reusing {run}")
        else:
            self.say(f"{say} (python tools/adapt.py --config {config} --split {split} --base {base})")
            self.timed(run, "adapt", "--config", config, "--split", split, "--base", str(base), f"train.work_dir={run}",
                       *overrides, "--auto-resume")
        if not (run / "adapter.pt").is_file():
            return None
        noad = run / "eval_val_no_adapters"
        if not (noad / "metrics_source.json").is_file():
            self.eval_without_adapters(noad, config, run / "adapter.pt", base, *overrides)
        return noad

    def recalibrated_eval(self, out: Path, config: str, base: Path, frames: int, *overrides: str, say: str) -> None:
        """BatchNorm statistics of the checkpoint ``base`` recalibrated on ``frames`` unlabelled target train frames
        (``out/bnstats.pt``), then evaluated into ``out``, unless ``out`` holds its target metrics; ``overrides``
        (data roots, :attr:`extra`, ...) in the caller's order go to both tools."""
        if (out / "metrics_target.json").is_file():
            return
        self.say(f"{say} (python tools/recalibrate.py --config {config} --base {base} --frames {frames} {' '.join(overrides)})")
        self.tool("recalibrate", "--config", config, "--base", str(base), "--frames", str(frames),
                  "--out", str(out / "bnstats.pt"), *overrides, quiet=True)
        self.tool("eval", "--config", config, "--checkpoint", str(out / "bnstats.pt"), "--base", str(base),
                  "--out-dir", str(out), *overrides, quiet=True)

    def with_extra(self, *first: str, name: str | None = None) -> "Steps":
        """The same steps with ``first`` put before :attr:`extra` (e.g. a seed), under another ``name``."""
        return Steps(self.root, self.data, self.preset, [*first, *self.extra], self.python, name or self.name, self.t0)

    def world(self, rig: str, data: Optional[Path] = None, fresh: bool = False, options: Sequence[str] = ()) -> bool:
        """Generate the synthetic world of ``rig`` under ``data`` (default :attr:`data`) unless it
        exists (``fresh``: regenerate); ``options``: more ``tools/make_synthetic.py`` arguments.
        Returns whether it was generated."""
        data = data or self.data
        if world_ready(data, rig) and not fresh:
            return False
        self.tool("make_synthetic", "--out", str(data), "--preset", self.preset, "--rigs", rig, "--workers", "2", *options)
        return True

    def roots(self, task: str) -> list[str]:
        """The ``data.source.root`` / ``data.target.root`` overrides of ``task``'s two rigs."""
        src, tgt = RIGS_OF[task]
        return [f"data.source.root={self.data / src}", f"data.target.root={self.data / tgt}"]
