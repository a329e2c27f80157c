"""The quickstart's console: a screen a newcomer can read.

- One line per stage, when it ends, with the seconds since the start and how long the stage took
  (:meth:`Console.stage`); a stage that reuses an earlier call's result says so in one line.
- While a training or an evaluation runs: a tqdm bar on a terminal; without one (CI, notebooks) a one-line
  progress every :data:`PROGRESS_EVERY_S` seconds.
- Every line of every tool the stages run (per-step losses, metric dumps) goes to ``<work>/quickstart.log``, beside
  each run's own ``log.jsonl``; ``verbose`` shows them on the console too. A tool's WARNING or ERROR is shown
  either way, once.

:func:`setup_console` installs the handlers on the ``udga`` logger (the quickstart process's own log lines follow the
same rule: the file always, the console at WARNING unless ``verbose``); :class:`ConsoleSteps` is :class:`Steps` whose
tools run through the console.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Optional, TextIO

from tqdm import tqdm

from udga.experiments.steps import Steps, StepError
from udga.results.report import DT, ORACLE, aggregate, closed_gap_intervals, closed_gaps, table_cells
from udga.utils.logging import DATE_FORMAT, LOG_FORMAT, OnceFilter

__all__ = ["PROGRESS_EVERY_S", "Console", "ConsoleSteps", "Stage", "setup_console", "compact_table", "wide_table"]

PROGRESS_EVERY_S = 60.0  # without a terminal: one progress line per running stage this often
CONSOLE, TOOL = "udga.quickstart", "udga.quickstart.tool"  # the stage lines; the tools' lines
_STEP = re.compile(r"\bstep (\d+)/(\d+)\b")  # the trainer's progress line (udga.engine.runlog)
_DOMAIN = re.compile(r"udga\.engine\.evaluate: \w+ \w+ \(\d+ frames\):")  # one evaluated domain (udga.engine.evaluate)
_LEVEL = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d (WARNING|ERROR|CRITICAL) (.*)$")
_TAIL = 40  # lines of a failed tool's output shown on the console


class _Format(logging.Formatter):
    """The project's format, except for the console's own lines and the tools' lines (already formatted)."""

    def format(self, record: logging.LogRecord) -> str:
        return record.getMessage() if record.name.startswith(CONSOLE) else super().format(record)


class _BarSafeHandler(logging.StreamHandler):
    """A stream handler that writes above a running tqdm bar instead of through it."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=self.stream)
        except Exception:  # noqa: BLE001 - logging's own convention: never raise from a handler
            self.handleError(record)


def setup_console(log_file: Path, verbose: bool = False, stream: TextIO | None = None) -> None:
    """The ``udga`` logger's handlers for the quickstart: ``log_file`` gets every record (appended); the console
    (``stream``, default stderr) gets the stage lines, WARNING and above, and everything else when ``verbose``.
    A message is printed once (:class:`udga.utils.logging.OnceFilter`); the file keeps every line of the tools."""
    logger = logging.getLogger("udga")
    for handler in list(logger.handlers):
        logger.removeHandler(handler)
        handler.close()
    log_file.parent.mkdir(parents=True, exist_ok=True)
    to_file = logging.FileHandler(log_file, encoding="utf-8")
    console = _BarSafeHandler(stream or sys.stderr)
    for handler in (to_file, console):
        handler.setFormatter(_Format(LOG_FORMAT, DATE_FORMAT))
        logger.addHandler(handler)
    once = OnceFilter()  # the file keeps every line of the tools (their repeated lines too), the rest once
    to_file.addFilter(lambda r: r.name == TOOL or once.filter(r))
    console.addFilter(OnceFilter())
    if not verbose:
        console.addFilter(lambda r: r.levelno >= logging.WARNING or r.name == CONSOLE)
    logger.setLevel(logging.INFO)
    logger.propagate = False


@dataclass
class Stage:
    """One running stage: its label, its progress (``done`` of ``total``, in ``unit``) and the note of its end line."""

    label: str
    unit: str = ""
    total: Optional[int] = None
    done: int = 0
    note: str = ""
    t0: float = field(default_factory=time.monotonic)
    bar: Optional[tqdm] = None
    last_line: float = field(default_factory=time.monotonic)

    @property
    def short(self) -> str:
        """The label up to its first colon (``3/6 DT``): the progress lines' and the bar's name."""
        return self.label.split(":")[0]


class Console:
    """The stage lines and progress of one quickstart. ``tty``: draw bars (default: whether stderr is a terminal);
    ``name`` and ``t0``: the lines' prefix and the start of their seconds."""

    def __init__(self, tty: Optional[bool] = None, name: str = "quickstart", t0: Optional[float] = None) -> None:
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.name = name
        self.t0 = time.monotonic() if t0 is None else t0
        self.stage_now: Optional[Stage] = None
        self._log = logging.getLogger(CONSOLE)
        self._tool = logging.getLogger(TOOL)

    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self.t0

    def line(self, text: str) -> None:
        """A console line with the seconds since the start."""
        self._log.info("[%s %5ds] %s", self.name, self.elapsed(), text)

    @contextmanager
    def stage(self, label: str, unit: str = "", total: Optional[int] = None) -> Iterator[Stage]:
        """Run a stage: a bar (terminal) or periodic lines while it runs, then one line ``label (N s)`` plus the
        stage's ``note``. ``unit``: what its progress counts (``step``: the trainer's steps, ``domain``: evaluated
        domains of ``total``); empty: no progress, only the end line."""
        stage = Stage(label, unit, total)
        if self.tty and unit:
            stage.bar = tqdm(total=total, desc=f"  {stage.short}", unit=unit, leave=False, dynamic_ncols=True,
                             file=sys.stderr)
        self.stage_now = stage
        try:
            yield stage
        finally:
            self.stage_now = None
            if stage.bar is not None:
                stage.bar.close()
        self.line(f"{label} ({time.monotonic() - stage.t0:.0f} s){stage.note}")

    def progress(self, line: str) -> None:
        """Update the running stage from one line of its tool's output."""
        stage = self.stage_now
        if stage is None or not stage.unit:
            return
        step = _STEP.search(line) if stage.unit == "step" else None
        if step:
            stage.done, stage.total = int(step.group(1)), int(step.group(2))
        elif stage.unit == "domain" and _DOMAIN.search(line):
            stage.done += 1
        else:
            return
        if stage.bar is not None:
            if stage.bar.total != stage.total:
                stage.bar.reset(total=stage.total)
            stage.bar.update(stage.done - stage.bar.n)
        elif time.monotonic() - stage.last_line >= PROGRESS_EVERY_S:
            stage.last_line = time.monotonic()
            share = f" ({100 * stage.done / stage.total:.0f} %)" if stage.total else ""
            self.line(f"  ... {stage.short}: {stage.unit} {stage.done}/{stage.total or '?'}{share}, "
                      f"{time.monotonic() - stage.t0:.0f} s")

    def run(self, cmd: list[str], cwd: Path) -> tuple[int, list[str]]:
        """Run ``cmd`` with its output, line by line, into the log (a WARNING or ERROR line to the console too)
        and the running stage's progress; returns its exit status and its last lines."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self._tool.info("$ %s", " ".join(cmd))
        tail: list[str] = []
        with subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              bufsize=1, errors="replace") as proc:
            assert proc.stdout is not None
            for raw in proc.stdout:
                text = raw.rstrip("\n")
                tail = (tail + [text])[-_TAIL:]
                level = _LEVEL.match(text)
                if level:  # shown without its time stamp, so that a repeated warning is one console line
                    self._tool.log(getattr(logging, level.group(1)), "  %s %s", level.group(1), level.group(2))
                else:
                    self._tool.info("%s", text)
                self.progress(text)
        return proc.returncode, tail


@dataclass
class ConsoleSteps(Steps):
    """:class:`Steps` whose tools run through ``console`` (their output to the log, the stage's progress)."""

    console: Optional[Console] = None

    @classmethod
    def of(cls, steps: Steps, console: Console) -> "ConsoleSteps":
        """``steps``' settings with its tools run through ``console``."""
        return cls(steps.root, steps.data, steps.preset, list(steps.extra), steps.python, steps.name, steps.t0,
                   console=console)

    def say(self, message: str) -> None:
        """A console line (the stages of :mod:`udga.experiments.quickstart` use :meth:`Console.stage`)."""
        if self.console is None:
            super().say(message)
        else:
            self.console.line(message)

    def tool(self, tool: str, *args: str, quiet: bool = False) -> None:
        """Run ``python tools/<tool>.py args`` through the console; on failure its last lines are shown and
        :class:`StepError` names the command."""
        if self.console is None:
            return super().tool(tool, *args, quiet=quiet)
        cmd = [self.python, f"tools/{tool}.py", *args]
        rc, tail = self.console.run(cmd, self.root)
        if rc != 0:
            logging.getLogger(CONSOLE).error("tools/%s.py failed (status %d); its last lines:\n%s", tool, rc,
                                             "\n".join(tail))
            raise StepError(f"{' '.join(cmd[1:])} exited with status {rc}", rc)
        return None


def _fixed(head: list[str], cells: list[list[str]]) -> list[str]:
    """A fixed-width text table: header, rule, rows."""
    widths = [max(len(r[i]) for r in [head, *cells]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(head), "  ".join("-" * w for w in widths), *(line(r) for r in cells)]


def _ci(ms: Optional[tuple[float, float]], ci: Optional[list[float]], digits: int = 3) -> str:
    """``mean [lo, hi]`` (one seed: the mean is the value)."""
    if ms is None:
        return "-"
    return f"{ms[0]:.{digits}f}" + (f" [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]" if ci else "")


def compact_table(table: dict, order: list[str]) -> list[str]:
    """The quickstart's default table: method, source NDS*, target NDS* and Closed Gap with their intervals, target
    depth AbsRel, trainable parameters; rows in ``order``."""
    groups = {g["row"]: g for g in aggregate(table["rows"])}
    gaps, gap_ci = closed_gaps(list(groups.values())), closed_gap_intervals(list(groups.values()))
    head = ["Method", "Source NDS*", "Target NDS* [95% CI]", "Closed Gap [95% CI]", "Target AbsRel", "Trainable"]
    cells = []
    for name in (n for n in order if n in groups):
        g = groups[name]
        src, tgt = g.get("source", {}), g.get("target", {})
        gap, gci = gaps.get(name), gap_ci.get(name)
        gap_text = "-" if gap is None or name in (DT, ORACLE) else f"{gap:+.1f}%" + (
            f" [{gci[0]:+.1f}, {gci[1]:+.1f}]" if gci else "")
        params = g.get("params")
        cells.append([name, _ci(src.get("nds_star"), None), _ci(tgt.get("nds_star"), tgt.get("ci", {}).get("nds_star")),
                      gap_text, _ci(tgt.get("depth_abs_rel"), None),
                      "-" if params is None else (f"{params / 1e6:.2f}M" if params >= 1e5 else f"{params / 1e3:.1f}K")])
    return _fixed(head, cells)


def wide_table(table: dict, order: list[str]) -> list[str]:
    """Every column of a main results table (:func:`udga.results.report.table_cells`), rows in ``order``."""
    head, cells = table_cells(table)
    rank = {n: i for i, n in enumerate(order)}
    return _fixed(head, sorted(cells, key=lambda r: rank.get(r[0], len(rank))))
