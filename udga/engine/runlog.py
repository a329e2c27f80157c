"""What a run writes while it trains: log.jsonl, TensorBoard events, metrics.json, progress.

Only rank 0 writes (``enabled=False`` elsewhere). Progress is a tqdm bar (ETA, current
loss) when stderr is a TTY, else one log line every ``log_interval`` iterations.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np

from udga.utils import get_logger
from udga.utils.files import write_json

logger = get_logger(__name__)

__all__ = ["RunLogger", "Throughput", "log_steps"]


def log_steps(step: int, total: int, interval: int) -> bool:
    """Whether optimizer step ``step`` (1-based) of ``total`` gets a log record."""
    return step % max(1, interval) == 0 or step == total


class Throughput:
    """Samples per second over a logging window: from the start of the window's first step to the end of its
    last, so the data loader's waits between its steps and the log-step diagnostics (``grad_share_*``) count,
    as they do in a run's wall time. The trainer resets it after each record and at each epoch's start, so
    evaluation, checkpoints and epoch ends are not in it.

    Args:
        clock: seconds, monotonic (``time.perf_counter``; a test passes its own).
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self.reset()

    def reset(self) -> None:
        """Start a new window (at the next :meth:`start_step`)."""
        self._t0: Optional[float] = None
        self._samples = 0

    def start_step(self) -> None:
        """A step begins (after its batch was fetched); the first one starts the window."""
        if self._t0 is None:
            self._t0 = self._clock()

    def end_step(self, samples: int) -> None:
        """A step of ``samples`` samples (all ranks) ended."""
        self._samples += samples

    def rate(self) -> float:
        """Samples per second since the window started.

        Raises:
            RuntimeError: no step started in this window.
        """
        if self._t0 is None:
            raise RuntimeError("Throughput.rate: no step in this window")
        return self._samples / max(self._clock() - self._t0, 1e-9)


class RunLogger:
    """log.jsonl + TensorBoard + progress for one run.

    Args:
        work_dir: the run folder.
        total_iters: iterations of the whole run (for ETA).
        start_iter: iterations already done (resume).
        log_interval: iterations between records.
        progress: ``auto``, ``bar`` or ``lines``.
        enabled: False on ranks other than 0 (everything becomes a no-op).
    """

    def __init__(self, work_dir: str | os.PathLike, total_iters: int, start_iter: int = 0, log_interval: int = 50,
                 progress: str = "auto", enabled: bool = True) -> None:
        self.work_dir = Path(work_dir)
        self.total = total_iters
        self.log_interval = max(1, log_interval)
        self.enabled = enabled
        self._tb = None
        self._bar = None
        self._start_iter = start_iter
        self._t0 = time.perf_counter()
        if not enabled:
            return
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self._jsonl = open(self.work_dir / "log.jsonl", "a", encoding="utf-8")
        from torch.utils.tensorboard import SummaryWriter

        self._tb = SummaryWriter(log_dir=str(self.work_dir / "tb"), purge_step=start_iter if start_iter else None)
        use_bar = progress == "bar" or (progress == "auto" and sys.stderr.isatty())
        if use_bar:
            from tqdm import tqdm

            self._bar = tqdm(total=total_iters, initial=start_iter, desc="train", dynamic_ncols=True, file=sys.stderr)

    def should_log(self, step: int) -> bool:
        """Whether iteration ``step`` (1-based) gets a record."""
        return log_steps(step, self.total, self.log_interval)

    def log_step(self, step: int, epoch: int, record: Mapping[str, float]) -> None:
        """Advance progress; at log steps write the record (step, epoch, lr, samples/s over the window
        since the previous record (:class:`Throughput`), loss terms)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(step - self._bar.n)
            if "loss" in record:
                self._bar.set_postfix(loss=f"{record['loss']:.4f}", refresh=False)
        if not self.should_log(step):
            return
        row = {"step": step, "epoch": epoch, **{k: float(v) for k, v in record.items()}, "time": time.time()}
        self._jsonl.write(json.dumps(row) + "\n")
        self._jsonl.flush()
        for key, value in record.items():
            if math.isfinite(float(value)):
                self._tb.add_scalar(f"train/{key}", float(value), step)
        if self._bar is None:
            logger.info("step %d/%d epoch %d %s eta %s", step, self.total, epoch,
                        " ".join(f"{k} {v:.4g}" for k, v in record.items()), self._eta(step))

    def _eta(self, step: int) -> str:
        done = step - self._start_iter
        if done <= 0:
            return "?"
        left = (time.perf_counter() - self._t0) / done * (self.total - step)
        return time.strftime("%H:%M:%S", time.gmtime(left))

    def log_images(self, step: int, images: Mapping[str, np.ndarray]) -> None:
        """TensorBoard images: name -> uint8 ``[H, W, 3]`` RGB."""
        if not self.enabled:
            return
        for name, img in images.items():
            self._tb.add_image(f"vis/{name}", img, step, dataformats="HWC")

    def log_metrics(self, step: int, metrics: Mapping[str, Any], name: str = "metrics.json") -> Path | None:
        """Write ``metrics.json`` (plus ``eval/metrics_<step>.json``), TensorBoard eval scalars and a
        log.jsonl row ``{"step", "eval": {domain: {metric: value}}, "time"}``."""
        if not self.enabled:
            return None
        write_json({"step": step, **metrics}, self.work_dir / "eval" / f"metrics_{step:07d}.json")
        path = write_json({"step": step, **metrics}, self.work_dir / name)
        scalars = {}
        for domain, values in metrics.items():
            if isinstance(values, Mapping):
                scalars[domain] = {k: float(v) for k, v in values.items()
                                   if isinstance(v, (int, float)) and math.isfinite(float(v))}
                for key, value in scalars[domain].items():
                    self._tb.add_scalar(f"eval_{domain}/{key}", value, step)
        self._jsonl.write(json.dumps({"step": step, "eval": scalars, "time": time.time()}) + "\n")  # eval rows carry "eval"
        self._jsonl.flush()
        return path

    def close(self) -> None:
        """Flush and close everything."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.close()
        self._jsonl.close()
        if self._tb is not None:
            self._tb.flush()
            self._tb.close()
