"""The training loop: one plain loop, readable in one sitting.

Per optimizer step: ``accumulate_steps`` micro-batches, each ``forward -> loss terms ->
NaN guard -> backward`` (under autocast when ``train.amp`` asks: CUDA, or bf16 on the CPU), then unscale,
clip, AdamW step, schedule step, EMA update. Rank 0 logs every term, checkpoints every
``checkpoint_interval`` steps (atomically) and at the end, and calls the evaluation.
"""

from __future__ import annotations

import contextlib
import itertools
import signal
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import torch
from torch import nn
from torch.utils.data import Dataset

from udga.data.build import build_dataloader
from udga.engine.checkpoint import (
    capture_rng_state, keep_copy, load_model_state, restore_rng_state, save_checkpoint, unwrap_model,
)
from udga.engine.config import OptimConfig, TrainConfig
from udga.engine.distributed import DistContext, all_gather_objects, all_reduce_flag
from udga.engine.ema import ModelEMA
from udga.engine.levers import apply_model_levers, loader_options
from udga.engine.losses import grad_shares
from udga.engine.optim import build_optimizer, build_scheduler
from udga.engine.runlog import RunLogger, Throughput, log_steps
from udga.engine.sampler import EpochSeededDataset, ResumableSampler
from udga.utils import get_logger
from udga.utils.files import write_json

logger = get_logger(__name__)

__all__ = ["Trainer", "NonFiniteLossError", "TrainingInterrupted", "LoopState", "move_to_device"]

LossFn = Callable[[nn.Module, dict], Mapping[str, torch.Tensor]]
EvalFn = Callable[[nn.Module, int], Mapping[str, Any]]
VisFn = Callable[[nn.Module, int], Mapping[str, Any]]


class NonFiniteLossError(RuntimeError):
    """A loss term (or the gradient norm) became NaN/inf; the message names it and the step."""


STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGUSR1") if hasattr(signal, name))


class TrainingInterrupted(RuntimeError):
    """Ctrl-C, SIGTERM or SIGUSR1 (a cluster's preemption notice, SLURM ``--signal``): a checkpoint was saved;
    ``checkpoint`` is its path, ``signum`` the signal (the tools exit with 128 + signum: 130, 143, 138 on Linux)."""

    def __init__(self, message: str, checkpoint: Optional[Path], signum: int = int(signal.SIGINT)) -> None:
        super().__init__(message)
        self.checkpoint, self.signum = checkpoint, int(signum)


@dataclass
class LoopState:
    """Progress that a checkpoint restores: optimizer steps done, epoch, micro-batches of it consumed."""

    step: int = 0
    epoch: int = 0
    batches_in_epoch: int = 0


def mean_over_ranks(record: Mapping[str, float]) -> dict[str, float]:
    """Every rank's value of each key averaged (``lr`` and ``samples_per_s`` are rank 0's)."""
    records = all_gather_objects(dict(record))
    out = dict(record)
    for key in {k for r in records for k in r} - {"lr", "samples_per_s", "skipped_steps"}:
        values = [r[key] for r in records if key in r]
        out[key] = sum(values) / len(values)
    return out


def move_to_device(obj: Any, device: torch.device) -> Any:
    """Tensors anywhere inside dicts/lists/tuples moved to ``device`` (other values unchanged)."""
    if isinstance(obj, torch.Tensor):
        return obj.to(device, non_blocking=True)
    if isinstance(obj, dict):
        return {k: move_to_device(v, device) for k, v in obj.items()}
    if isinstance(obj, list):
        return [move_to_device(v, device) for v in obj]
    if isinstance(obj, tuple):
        return tuple(move_to_device(v, device) for v in obj)
    return obj


class Trainer:
    """Train ``model`` on ``dataset`` with ``loss_fn``; see the module docstring.

    Args:
        model: the module, already on ``ctx.device`` with its trainable parameters marked.
        loss_fn: ``(model, batch) -> {name: scalar}``; the total is the sum of the ``loss*`` terms
            (already weighted); other keys are diagnostics, logged only.
        dataset: the training dataset; ``collate_fn`` turns samples into a batch dict.
        work_dir: the run folder (rank 0 writes it).
        train_cfg, optim_cfg: the ``train`` and ``optim`` sections.
        ctx: the distributed context.
        batch_size, num_workers: per-process DataLoader settings.
        config_tree: the resolved config, stored in every checkpoint.
        evaluate_fn: ``(model, step) -> metrics`` (called on every rank); optional.
        visualize_fn: ``(model, step) -> {name: uint8 HxWx3}`` (rank 0); optional.
        model_state_fn: ``module -> state dict`` saved as the checkpoint's ``model`` (default: the
            full state dict; adaptation saves the adapters only).
        load_state_fn: ``(module, checkpoint, path) -> None`` inverse of ``model_state_fn``.
        lr_scale: multiplier of ``optim_cfg.lr`` applied when the optimizer is built (adaptation's
            ``adapters.lr_scaling``); the config itself stays unscaled. ``lr_effective`` is the product.
    """

    def __init__(self, model: nn.Module, loss_fn: LossFn, dataset: Dataset, collate_fn: Optional[Callable],
                 work_dir: str | Path, train_cfg: TrainConfig, optim_cfg: OptimConfig, ctx: DistContext,
                 batch_size: int = 1, num_workers: int = 0, config_tree: Optional[dict] = None,
                 evaluate_fn: Optional[EvalFn] = None, visualize_fn: Optional[VisFn] = None,
                 model_state_fn: Optional[Callable[[nn.Module], dict]] = None,
                 load_state_fn: Optional[Callable[[nn.Module, Mapping[str, Any], str], None]] = None,
                 lr_scale: float = 1.0) -> None:
        self.cfg, self.ocfg, self.ctx = train_cfg, optim_cfg, ctx
        self.work_dir = Path(work_dir)
        self.loss_fn, self.evaluate_fn, self.visualize_fn = loss_fn, evaluate_fn, visualize_fn
        self.config_tree = config_tree or {}
        self.model_state_fn = model_state_fn or (lambda m: m.state_dict())
        self.load_state_fn = load_state_fn or load_model_state
        self.accum = max(1, train_cfg.accumulate_steps)
        self.sampler = ResumableSampler(len(dataset), batch_size, ctx.world_size, ctx.rank, seed=train_cfg.seed)
        self.loader = build_dataloader(EpochSeededDataset(dataset, train_cfg.seed), batch_size, num_workers,
                                       seed=self._epoch_seed(0), sampler=self.sampler, drop_last=True, collate_fn=collate_fn,
                                       **loader_options(train_cfg, ctx.device, num_workers))  # pin_memory, persistent_workers
        self._gen = self.loader.generator  # re-seeded every epoch (_run_epoch): the workers' seeds
        self.iters_per_epoch = self.sampler.batches_per_epoch() // self.accum
        if self.iters_per_epoch == 0:
            raise ValueError(f"the training set ({len(dataset)} frames) is smaller than one step "
                             f"(batch {batch_size} x accumulate {self.accum} x {ctx.world_size} processes)")
        self.total_iters = train_cfg.max_iters or train_cfg.epochs * self.iters_per_epoch
        self.samples_per_step = batch_size * self.accum * ctx.world_size
        self.throughput = Throughput()  # samples_per_s of each record: over its logging window
        self.model = self._wrap_ddp(apply_model_levers(model, train_cfg))  # channels_last, compile_backbone
        self.lr_effective = optim_cfg.lr * lr_scale  # peak lr of the schedule
        self.optimizer = build_optimizer(unwrap_model(self.model), self.lr_effective, optim_cfg.weight_decay, optim_cfg.betas,
                                         fused=optim_cfg.fused)
        self.scheduler = build_scheduler(self.optimizer, self.total_iters, optim_cfg.schedule, optim_cfg.warmup_iters,
                                         optim_cfg.warmup_ratio, optim_cfg.min_lr_ratio, optim_cfg.step_milestones,
                                         optim_cfg.step_gamma)
        self.amp_dtype = self._amp_dtype()
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp_dtype is torch.float16)
        self.ema = ModelEMA(unwrap_model(self.model), train_cfg.ema_decay) if train_cfg.ema_decay > 0 else None
        self.state = LoopState()
        self._rng_to_restore: Optional[dict] = None
        self.skipped_steps = 0
        self._stop_requested = False
        self._share_module = self._find_share_module(unwrap_model(self.model))
        self._entropy: list[float] = []  # this epoch's logged depth_entropy_frac values

    # ------------------------------------------------------------------ setup helpers

    def _find_share_module(self, model: nn.Module) -> Optional[nn.Module]:
        """The module of ``train.grad_share_module`` (None when empty; a warning when the model lacks it)."""
        name = self.cfg.grad_share_module
        if not name:
            return None
        try:
            return model.get_submodule(name)
        except AttributeError:
            logger.warning("train.grad_share_module %r is not a submodule of %s: no grad_share_* logged",
                           name, type(model).__name__)
            return None

    def _epoch_seed(self, epoch: int) -> int:
        """Seed of the loader's generator in ``epoch`` (the DataLoader workers' seeds)."""
        return self.cfg.seed * 100003 + epoch

    def _wrap_ddp(self, model: nn.Module) -> nn.Module:
        if not self.ctx.distributed:
            return model
        ids = [self.ctx.device.index] if self.ctx.device.type == "cuda" else None
        return nn.parallel.DistributedDataParallel(model, device_ids=ids,
                                                   find_unused_parameters=self.cfg.find_unused_parameters)

    def _amp_dtype(self) -> Optional[torch.dtype]:
        """The autocast dtype: fp16 or bf16 on CUDA, bf16 on the CPU (oneDNN's bf16 kernels, fast where
        the CPU has AVX-512 BF16 or AMX); None when off. fp16 on the CPU is ignored with a warning."""
        if self.cfg.amp == "off":
            return None
        if self.ctx.device.type == "cuda":
            return torch.bfloat16 if self.cfg.amp == "bf16" else torch.float16
        if self.cfg.amp == "bf16":
            return torch.bfloat16
        logger.warning("train.amp=fp16 ignored: fp16 autocast runs on CUDA only (this run is on %s; "
                       "train.amp=bf16 runs on the CPU)", self.ctx.device)
        return None

    def _autocast(self):
        if self.amp_dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.ctx.device.type, dtype=self.amp_dtype)

    # ------------------------------------------------------------------ checkpoints

    def checkpoint_state(self, finished: bool = False) -> dict[str, Any]:
        """Everything needed to continue: weights, optimizer, schedule, scaler, EMA, progress, RNG, config."""
        return {
            "model": self.model_state_fn(unwrap_model(self.model)),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            "ema": self.ema.state_dict() if self.ema is not None else None,
            "step": self.state.step, "epoch": self.state.epoch, "batches_in_epoch": self.state.batches_in_epoch,
            "total_iters": self.total_iters, "world_size": self.ctx.world_size,
            "rng": capture_rng_state(), "config": self.config_tree, "finished": finished,
        }

    def save(self, finished: bool = False, keep: bool = True) -> Optional[Path]:
        """Rank 0: write ``latest.pt`` atomically (and a kept ``iter_*.pt``); ``status.json``."""
        if not self.ctx.is_main:
            return None
        latest = save_checkpoint(self.checkpoint_state(finished), self.work_dir / "latest.pt")
        if keep:
            keep_copy(latest, self.state.step, self.cfg.keep_checkpoints)
        write_json({"step": self.state.step, "total_iters": self.total_iters, "finished": finished,
                    "epoch": self.state.epoch}, self.work_dir / "status.json")
        logger.info("checkpoint saved at step %d: %s", self.state.step, latest)
        return latest

    def resume_from(self, ckpt: Mapping[str, Any], path: str = "latest.pt") -> None:
        """Restore weights, optimizer, schedule, scaler, EMA, progress and (at the start of fit) RNG."""
        self.load_state_fn(unwrap_model(self.model), ckpt, path)
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.scaler.load_state_dict(ckpt["scaler"])
        if self.ema is not None and ckpt.get("ema"):
            self.ema.load_state_dict(ckpt["ema"])
        if ckpt.get("world_size", 1) != self.ctx.world_size:
            logger.warning("resuming a %s-process run with %d processes: the data order differs from here on",
                           ckpt.get("world_size"), self.ctx.world_size)
        self.state = LoopState(int(ckpt["step"]), int(ckpt["epoch"]), int(ckpt["batches_in_epoch"]))
        self._rng_to_restore = ckpt.get("rng")
        logger.info("resumed %s at step %d (epoch %d, %d batches of it done)", path, self.state.step,
                    self.state.epoch, self.state.batches_in_epoch)

    # ------------------------------------------------------------------ the loop

    def fit(self) -> dict[str, Any]:
        """Train to ``total_iters``; returns the last evaluation's metrics (``{}`` without evaluation).

        Ctrl-C / SIGTERM / SIGUSR1 ask the loop to stop at the end of the current step: it saves
        ``latest.pt`` (a consistent state) and raises :class:`TrainingInterrupted`. A second
        signal stops at once without saving.
        """
        if self._rng_to_restore is not None:
            restore_rng_state(self._rng_to_restore)
        log = RunLogger(self.work_dir, self.total_iters, self.state.step, self.cfg.log_interval,
                        self.cfg.progress, enabled=self.ctx.is_main)
        metrics: dict[str, Any] = {}
        previous = self._install_stop_handlers()
        try:
            while self.state.step < self.total_iters:
                metrics = self._run_epoch(log) or metrics
            if self.evaluate_fn is not None and not self._evaluated_at(self.state.step):
                metrics = self._evaluate(log)
            self.save(finished=True)
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            log.close()
        return metrics

    def _install_stop_handlers(self) -> dict:
        """SIGINT / SIGTERM / SIGUSR1 set a stop flag (main thread only); the second signal raises KeyboardInterrupt."""
        self._stop_requested, self._stop_signal = False, int(signal.SIGINT)
        if threading.current_thread() is not threading.main_thread():
            return {}

        def handler(signum, frame):  # noqa: ARG001 - signal handler signature
            if self._stop_requested:
                raise KeyboardInterrupt
            self._stop_requested, self._stop_signal = True, int(signum)
            logger.warning("signal %d: stopping after this step and saving a checkpoint (again to stop at once)", signum)
        return {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}

    def _check_stop(self) -> None:
        """At a step boundary: when a stop was asked (on any rank), save and raise TrainingInterrupted."""
        if all_reduce_flag(self._stop_requested, self.ctx.device) if self.ctx.distributed else self._stop_requested:
            path = self.save(keep=False)
            raise TrainingInterrupted(f"interrupted at step {self.state.step} (signal {self._stop_signal}); checkpoint saved",
                                      path, self._stop_signal)

    def _evaluated_at(self, step: int) -> bool:
        return self.cfg.eval_interval > 0 and step % self.cfg.eval_interval == 0

    def _run_epoch(self, log: RunLogger) -> dict[str, Any]:
        st = self.state
        self.sampler.set_epoch(st.epoch, st.batches_in_epoch)
        self._gen.manual_seed(self._epoch_seed(st.epoch))
        left = self.iters_per_epoch * self.accum - st.batches_in_epoch  # micro-batches left in this epoch
        batches = iter(itertools.islice(self.loader, max(0, left)))
        metrics: dict[str, Any] = {}
        self.throughput.reset()  # the workers' start and the previous epoch's end are not in a window
        while st.step < self.total_iters:
            group = list(itertools.islice(batches, self.accum))
            if len(group) < self.accum:
                break
            self.throughput.start_step()
            record = self.optimizer_step(group)
            st.step += 1
            st.batches_in_epoch += self.accum
            self.throughput.end_step(self.samples_per_step)
            logged = log_steps(st.step, self.total_iters, self.cfg.log_interval)
            if logged:
                record["samples_per_s"] = self.throughput.rate()  # over the steps since the previous record
                if self.ctx.distributed:
                    record = mean_over_ranks(record)
            log.log_step(st.step, st.epoch, record)
            if "depth_entropy_frac" in record:
                self._entropy.append(record["depth_entropy_frac"])
            self._check_stop()
            metrics = self._after_step(log) or metrics
            if logged:
                self.throughput.reset()  # the next window starts at the next step: no checkpoint or evaluation in it
        if st.batches_in_epoch >= self.iters_per_epoch * self.accum:
            self._check_depth_collapse()
            st.epoch, st.batches_in_epoch = st.epoch + 1, 0
        return metrics

    def _check_depth_collapse(self) -> None:
        """At an epoch end: warn when the epoch's mean depth entropy is above ``train.depth_collapse_frac`` of uniform."""
        values, self._entropy = self._entropy, []
        frac = self.cfg.depth_collapse_frac
        if frac > 0 and values and sum(values) / len(values) > frac:
            logger.warning("depth collapse: in epoch %d the depth distributions' mean entropy is %.1f %% of uniform "
                           "(above train.depth_collapse_frac = %.0f %%); the depth net is not learning depth (see "
                           "depth_entropy_frac in log.jsonl and the depth metrics of the evaluation)",
                           self.state.epoch, 100 * sum(values) / len(values), 100 * frac)

    def _after_step(self, log: RunLogger) -> dict[str, Any]:
        step = self.state.step
        if step % max(1, self.cfg.checkpoint_interval) == 0 and step < self.total_iters:
            self.save()
        if self.visualize_fn is not None and self.cfg.tb_image_interval > 0 and step % self.cfg.tb_image_interval == 0 \
                and self.ctx.is_main:
            log.log_images(step, self.visualize_fn(self.eval_model(), step))
        if self.evaluate_fn is not None and self._evaluated_at(step):
            return self._evaluate(log)
        return {}

    def eval_model(self) -> nn.Module:
        """The weights evaluation uses: the EMA copy when enabled, else the model itself."""
        return self.ema.module if self.ema is not None else unwrap_model(self.model)

    def _evaluate(self, log: RunLogger) -> dict[str, Any]:
        model = self.eval_model()
        was_training = model.training
        model.eval()
        metrics = dict(self.evaluate_fn(model, self.state.step))
        model.train(was_training)
        log.log_metrics(self.state.step, metrics)
        return metrics

    def optimizer_step(self, group: list[dict]) -> dict[str, float]:
        """One optimizer step over the micro-batches of ``group`` (collated batches); returns the
        logged record. The phases carry ``torch.profiler`` labels (``udga.forward_loss``,
        ``udga.backward``, ``udga.optimizer``) for ``tools/profile_step.py``."""
        self.model.train()
        sums: dict[str, float] = {}
        skip = False
        for i, batch in enumerate(group):
            batch = move_to_device(batch, self.ctx.device)
            sync = i == len(group) - 1 or not self.ctx.distributed
            with (contextlib.nullcontext() if sync else self.model.no_sync()):
                with self._autocast(), torch.profiler.record_function("udga.forward_loss"):
                    out = dict(self.loss_fn(self.model, batch))
                terms = {k: v for k, v in out.items() if k.startswith("loss")}  # summed; the rest is logged
                total = sum(terms.values())
                bad = self._non_finite(terms)
                if all_reduce_flag(bad is not None, self.ctx.device):
                    skip = self._on_non_finite(bad or "on another rank")
                    break
                if i == 0 and self._share_module is not None and log_steps(self.state.step + 1, self.total_iters,
                                                                           self.cfg.log_interval):
                    with torch.profiler.record_function("udga.grad_shares"):
                        out.update({k: torch.tensor(v) for k, v in grad_shares(terms, self._share_module).items()})
                with torch.profiler.record_function("udga.backward"):
                    self.scaler.scale(total / len(group)).backward()
            names = [*out, "loss"]
            values = torch.stack([torch.as_tensor(v).detach().float().mean().to(self.ctx.device)
                                  for v in [*out.values(), total]]).tolist()  # one device sync
            for name, value in zip(names, values):
                sums[name] = sums.get(name, 0.0) + value / len(group)
        record = {"lr": self.optimizer.param_groups[0]["lr"], **sums}
        if not skip:
            with torch.profiler.record_function("udga.optimizer"):
                record.update(self._apply_gradients())
        else:
            self.optimizer.zero_grad(set_to_none=True)
            self.skipped_steps += 1
        record["skipped_steps"] = float(self.skipped_steps)
        self.scheduler.step()
        return record

    def _non_finite(self, terms: Mapping[str, torch.Tensor]) -> Optional[str]:
        """``"<term> = <value>"`` of the first non-finite term, or None (one device sync)."""
        if not terms:
            return None
        values = torch.stack([v.detach().float().mean() for v in terms.values()])  # [T]
        finite = torch.isfinite(values)
        if bool(finite.all()):
            return None
        name = list(terms)[int((~finite).nonzero()[0])]
        return f"{name} = {float(values[list(terms).index(name)])}"

    def _on_non_finite(self, what: str) -> bool:
        step = self.state.step + 1
        if self.cfg.nan_policy == "skip":
            logger.warning("non-finite loss %s at step %d: step skipped (train.nan_policy=skip)", what, step)
            return True
        raise NonFiniteLossError(
            f"non-finite loss {what} at step {step} (epoch {self.state.epoch}); the last good checkpoint "
            f"{self.work_dir / 'latest.pt'} is kept (step <= {self.state.step}); set train.nan_policy=skip to skip such steps")

    def _apply_gradients(self) -> dict[str, float]:
        """Unscale, clip, step (skipped by the fp16 scaler on overflow), EMA update."""
        self.scaler.unscale_(self.optimizer)
        params = [p for p in self.model.parameters() if p.requires_grad]
        out: dict[str, float] = {}
        if self.ocfg.grad_clip > 0:
            norm = torch.nn.utils.clip_grad_norm_(params, self.ocfg.grad_clip)
            out["grad_norm"] = float(norm)
            if not torch.isfinite(norm) and not self.scaler.is_enabled():
                if self._on_non_finite(f"grad_norm = {float(norm)}"):
                    self.optimizer.zero_grad(set_to_none=True)
                    self.skipped_steps += 1
                    return out
        self.scaler.step(self.optimizer)  # fp16: skipped when the gradients overflowed (the scale then drops)
        self.scaler.update()
        if self.scaler.is_enabled():
            out["amp_scale"] = float(self.scaler.get_scale())
        self.optimizer.zero_grad(set_to_none=True)
        if self.ema is not None:
            self.ema.update(unwrap_model(self.model))
        return out
