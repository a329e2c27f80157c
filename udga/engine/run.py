"""What the tools run: ``train`` (pre-training: DT, DG or Oracle) and ``adapt`` (few-label
adaptation on a frozen base); model-mode evaluation is :mod:`udga.engine.evaluate`.

Each builds the pieces through :mod:`udga.engine.build` (the model, the training set),
``build_dg_losses(cfg.loss, ...)`` and ``setup_adaptation``, and hands them to
:class:`udga.engine.trainer.Trainer`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import torch
from torch import nn
from torch.utils.data import Dataset

from udga.adapters.checkpoint import adapter_state_dict, load_adapter_state_dict, save_adapter_checkpoint
from udga.adapters.freeze import lr_scale, setup_adaptation
from udga.config import config_to_dict
from udga.config.overrides import quote
from udga.data.build import prepare_frame_indexes, read_domain_frames
from udga.data.dataset import collate
from udga.drawing.frame import render_sample
from udga.engine.build import build_model, check_base, check_consistency, check_data_roots, split_file, train_dataset
from udga.engine.checkpoint import CheckpointError, load_checkpoint, unwrap_model
from udga.engine.distributed import DistContext, barrier, cleanup_distributed, init_distributed
from udga.engine.evaluate import build_eval_sets, make_evaluate_fn
from udga.engine.levers import apply_loss_levers
from udga.engine.losses import make_detector_loss_fn
from udga.engine.recalibrate import recalibrate_on_target
from udga.engine.rig_bank import rig_fingerprint
from udga.engine.schema import RETIRED_KEYS, load_config
from udga.engine.trainer import Trainer, move_to_device
from udga.engine.workdir import (
    default_work_dir, lock_work_dir, prepare_work_dir, read_status, record_environment, resolve_work_dir, write_resolved_config,
)
from udga.losses.dg import build_dg_losses
from udga.losses.objective import loss_weights
from udga.utils import get_logger, seed_everything
from udga.utils.files import sha256_file
from udga.utils.tensors import parameter_counts

logger = get_logger(__name__)

__all__ = ["train", "adapt", "setup", "build_trainer", "resume_trainer", "adapt_work_dir"]


def setup(config: str, overrides: Sequence[str], resume: bool | str,
          check_roots: bool = False, lock: bool = True) -> tuple[Any, DistContext, Path, bool]:
    """Load the config, join the process group, check, lock and prepare the work dir (rank 0), seed.

    ``resume="auto"`` resumes when the work dir holds a ``latest.pt`` and starts fresh otherwise.
    ``check_roots``: also :func:`check_data_roots` (before the work dir is made). ``lock``: hold the work dir's
    lock for the rest of the process (:func:`udga.engine.workdir.lock_work_dir`; a dry run takes none).
    Returns ``(cfg, ctx, work_dir, resume)`` with ``resume`` resolved to a bool.
    """
    cfg = load_config(config, overrides)
    check_consistency(cfg)
    if check_roots:
        check_data_roots(cfg)
    ctx = init_distributed(cfg.train.device, cfg.train.dist_backend)
    work_dir = resolve_work_dir(cfg, config)
    if resume == "auto":
        resume = (work_dir / "latest.pt").is_file()
        logger.info("auto-resume: %s", f"continuing {work_dir / 'latest.pt'}" if resume else "starting a new run")
    if ctx.is_main:
        if lock:
            lock_work_dir(work_dir)  # one run per work dir: a second process refuses, naming the holder's PID
        prepare_work_dir(work_dir, bool(resume), cfg.train.overwrite)
        if ctx.distributed:  # rank 0 writes the frame-index cache; after the barrier the other ranks load it
            prepare_frame_indexes(cfg.data)
    barrier()
    seed_everything(cfg.train.seed, cfg.train.deterministic)
    return cfg, ctx, work_dir, bool(resume)


def build_trainer(cfg: Any, ctx: DistContext, work_dir: Path, model: nn.Module, few_label_split: Optional[str] = None,
                  **hooks: Any) -> Trainer:
    """The trainer over the configured training domain (the ``few_label_split`` of the target, see
    :func:`train_dataset`) with the Eq. 8 loss and periodic evaluation; ``hooks`` go to the Trainer."""

    weights = loss_weights(cfg.loss)
    dg = build_dg_losses(cfg.loss, depth_bins=tuple(cfg.model.depth_bins))
    apply_loss_levers(dg, cfg.train)  # train.compile_losses
    loss_fn = make_detector_loss_fn(dg, weights, cfg.data.img_mean, cfg.data.img_std)
    dataset = train_dataset(cfg, work_dir, few_label_split)
    unknown = [d for d in cfg.train.eval_domains if d not in ("source", "target")]
    if unknown:
        raise ValueError(f"train.eval_domains: unknown domain(s) {unknown}; use source and/or target")
    domains = [d for d in cfg.train.eval_domains if getattr(cfg.data, d) is not None]
    for d in sorted(set(cfg.train.eval_domains) - set(domains)):
        logger.warning("train.eval_domains names '%s' but data.%s is not configured: not evaluated", d, d)
    eval_sets = build_eval_sets(cfg, domains) if domains else []
    evaluate_fn = make_evaluate_fn(cfg, ctx, work_dir, eval_sets, cfg.train.eval_max_frames) if eval_sets else None
    visualize_fn = None
    if cfg.train.tb_image_interval > 0 and ctx.is_main:
        visualize_fn = make_visualize_fn(cfg, eval_sets[0].dataset if eval_sets else dataset, ctx.device)
    return Trainer(model, loss_fn, dataset, collate, work_dir, cfg.train, cfg.optim, ctx,
                   batch_size=cfg.data.batch_size, num_workers=cfg.data.num_workers, config_tree=config_to_dict(cfg),
                   evaluate_fn=evaluate_fn, visualize_fn=visualize_fn, **hooks)


def make_visualize_fn(cfg: Any, dataset: Dataset, device: torch.device) -> Callable[[nn.Module, int], dict]:
    """``(model, step) -> {name: image}``: the pictures of the dataset's first frame (TensorBoard)."""

    def visualize_fn(model: nn.Module, step: int) -> dict:
        batch = move_to_device(collate([dataset[0]]), device)
        was_training = model.training
        model.eval()
        images = render_sample(model, batch, cfg.data.classes, cfg.data.img_mean, cfg.data.img_std, cfg.model.bev_range)
        model.train(was_training)
        return {k: v for k, v in images.items() if not k.startswith("_")}
    return visualize_fn


def train(config: str, overrides: Sequence[str] = (), resume: bool | str = False, dry_run: bool = False) -> dict:
    """``tools/train.py``: pre-train per ``config``; returns the final metrics (``{}`` without eval).

    ``dry_run``: resolve and check the config and the dataset roots, prepare the work dir, write
    ``config.yaml``, stop.
    """
    cfg, ctx, work_dir, resume = setup(config, overrides, resume, check_roots=dry_run, lock=not dry_run)
    try:
        if ctx.is_main:
            write_resolved_config(cfg, work_dir)
        if dry_run:
            logger.info("dry run: config resolved and written to %s; nothing trained", work_dir / "config.yaml")
            return {}
        status = read_status(work_dir)
        if resume and status and status.get("finished"):
            logger.info("%s holds a finished run (step %d): nothing to resume", work_dir, status["step"])
            metrics = work_dir / "metrics.json"
            return json.loads(metrics.read_text(encoding="utf-8")) if metrics.is_file() else {}
        model = build_model(cfg, ctx.device, init=not resume)
        trainer = build_trainer(cfg, ctx, work_dir, model)
        if resume:
            resume_trainer(trainer, cfg, work_dir)
        if ctx.is_main:
            record_environment(work_dir, sys.argv, ctx.world_size, _split_files(work_dir),
                               extra={"parameters": parameter_counts(model), **_lr_record(cfg, trainer)})
        metrics = trainer.fit()
        log_summary(metrics, work_dir)
        return metrics
    finally:
        cleanup_distributed()


def _lr_record(cfg: Any, trainer: Trainer) -> dict[str, float]:
    """env.json's learning rates: the config's ``optim.lr``, the scale applied and the optimizer's peak lr."""
    return {"lr_config": cfg.optim.lr, "lr_scale": trainer.lr_effective / cfg.optim.lr if cfg.optim.lr else 1.0,
            "lr_effective": trainer.lr_effective}


def log_summary(metrics: dict, work_dir: Path) -> None:
    """The final evaluation of every domain as one table (source and target side by side)."""
    rows = [(d, m) for d, m in metrics.items() if isinstance(m, dict) and "nds_star" in m]
    if not rows:
        return
    keys = ("nds_star", "mAP", "mATE", "mASE", "mAOE")
    lines = ["domain  " + "  ".join(f"{k:>8}" for k in ("NDS*", "mAP", "mATE", "mASE", "mAOE"))]
    lines += [f"{d:<7} " + "  ".join(f"{m[k]:8.4f}" for k in keys) for d, m in rows]
    logger.info("final evaluation (%s):\n%s", work_dir, "\n".join(lines))


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [k for key in sorted(set(a) | set(b)) for k in _diff_keys(a.get(key), b.get(key), f"{prefix}{key}.")]
    return [] if a == b else [prefix.rstrip(".")]


def newest_loadable_checkpoint(work_dir: Path) -> tuple[Path, dict[str, Any]]:
    """``latest.pt``, or when it does not load (truncated by a full disk or a killed copy) the newest ``iter_*.pt``
    that does, with a warning naming each file skipped. Raises the latest's error when none loads."""
    candidates = [work_dir / "latest.pt", *sorted(work_dir.glob("iter_*.pt"), reverse=True)]
    first: Optional[CheckpointError] = None
    for path in candidates:
        try:
            ckpt = load_checkpoint(path)
        except CheckpointError as err:
            first = first or err
            if path.exists():
                logger.warning("skipping %s: it does not load (%s)", path, err)
            continue
        return path, ckpt
    raise first if first is not None else CheckpointError(f"nothing to resume in {work_dir}")


def resume_trainer(trainer: Trainer, cfg: Any, work_dir: Path) -> None:
    """Load the newest loadable checkpoint of ``work_dir`` into ``trainer`` (:func:`newest_loadable_checkpoint`);
    warn about config keys that changed since."""
    path, ckpt = newest_loadable_checkpoint(work_dir)
    changed = [k for k in _diff_keys(ckpt.get("config") or {}, config_to_dict(cfg))
               if not k.startswith("train.") and k not in RETIRED_KEYS]  # an older run recorded the retired keys
    if changed:
        logger.warning("resuming %s with a config that differs from the checkpoint's in: %s", path, ", ".join(changed[:20]))
    trainer.resume_from(ckpt, str(path))


def _split_files(work_dir: Path, split: Optional[str] = None) -> dict[str, str]:
    """The few-label split files of the run: the drawn one (``<work_dir>/splits``) or the file ``split`` names."""
    files = {p.stem: str(p) for p in sorted((work_dir / "splits").glob("*"))} if (work_dir / "splits").is_dir() else {}
    file = split_file(split) if split is not None else None
    if file is not None:
        files["few_label_file"] = str(file)
    return files


def _adapt_overrides(config: str, split: str, base: Optional[str], overrides: Sequence[str]) -> tuple[list[str], Path]:
    """The overrides that make ``config`` an adaptation run on ``split``, and the checked base file."""
    split_file(split)  # a missing split file is an error before anything is loaded
    base_keys = [f"train.init_checkpoint={quote(str(base))}"] if base else []
    pre = load_config(config, [*base_keys, *overrides])
    if not pre.train.init_checkpoint:
        raise CheckpointError("adaptation needs a base checkpoint: pass --base or set train.init_checkpoint")
    base_path = check_base(pre.train.init_checkpoint, pre.train.init_config)  # before any work dir is made
    work = adapt_work_dir(pre, config, split)
    return ["data.train_domain=target", *base_keys, *overrides, f"train.work_dir={quote(str(work))}"], base_path


def adapt_work_dir(cfg: Any, config: str, split: str) -> Path:
    """The adaptation run's folder: ``train.work_dir`` exactly as given, else the config's default
    folder with the split's name appended (``work_dirs/lyft2nusc_udga_5pct``), so that the splits of
    one config do not share a folder."""
    if cfg.train.work_dir:
        return Path(cfg.train.work_dir)
    default = default_work_dir(config)
    return default.with_name(f"{default.name}_{Path(split).stem}")


def _adapter_hooks(base_path: Path, base_sha: str, ignore_base_mismatch: bool = False) -> dict[str, Callable]:
    """Trainer hooks that save / load the adapters only (with the base file's SHA-256)."""

    def state_fn(m: nn.Module) -> dict:
        state = adapter_state_dict(m)
        state["base_sha256"] = base_sha
        return state

    def load_fn(m: nn.Module, ckpt: dict, path: str) -> None:  # noqa: ARG001 - hook signature
        load_adapter_state_dict(m, ckpt["model"], base_path, ignore_base_mismatch=ignore_base_mismatch)
    return {"model_state_fn": state_fn, "load_state_fn": load_fn}


def adapt(config: str, split: str, base: Optional[str] = None, overrides: Sequence[str] = (),
          resume: bool | str = False, ignore_base_mismatch: bool = False) -> dict:
    """``tools/adapt.py``: fine-tune on the ``split`` few-label target split from a base checkpoint.

    Adapters / SSF (``adapters.method``) train on a frozen base whose file is never written;
    every checkpoint holds the adapters only (plus optimizer state) and the final
    ``adapter.pt`` is an adapters-package checkpoint carrying the base file's SHA-256 and the
    target rig's calibration fingerprint (:mod:`udga.adapters.bank`, for ``--bank``).
    ``full_ft`` trains and saves the whole model. The work dir gets a ``_<split>`` suffix.
    ``ignore_base_mismatch``: on resume, load adapters saved against another base (a warning).
    """

    keys, base_path = _adapt_overrides(config, split, base, overrides)
    cfg, ctx, work_dir, resume = setup(config, keys, resume)
    try:
        base_sha = sha256_file(base_path)
        model = build_model(cfg, torch.device("cpu"), init=True)  # the frozen base, then the adapters
        if cfg.adapters.recalibrate_frames > 0 and not resume:  # AdaBN before adapting; a resumed run reloads them

            recalibrate_on_target(model, cfg, cfg.adapters.recalibrate_frames, torch.device("cpu"))
        setup_adaptation(model, cfg.adapters)
        model.to(ctx.device)
        # adapters.lr_scaling: fewer trainable parameters, larger steps. Applied to the optimizer only:
        # the resolved config keeps the unscaled optim.lr, so a rerun / resume from it scales once.
        scale = lr_scale(cfg.adapters, parameter_counts(model)["trainable"])
        if scale != 1.0:
            logger.info("optim.lr %.3g x %.3g = %.3g (adapters.lr_scaling=%s)", cfg.optim.lr, scale,
                        cfg.optim.lr * scale, cfg.adapters.lr_scaling)
        with_adapters = cfg.adapters.method in ("adapter", "ssf")
        trainer = build_trainer(cfg, ctx, work_dir, model, few_label_split=split, lr_scale=scale,
                                **(_adapter_hooks(base_path, base_sha, ignore_base_mismatch) if with_adapters else {}))
        if resume:
            resume_trainer(trainer, cfg, work_dir)
        if ctx.is_main:
            write_resolved_config(cfg, work_dir)
            record_environment(work_dir, sys.argv, ctx.world_size, _split_files(work_dir, split),
                               extra={"few_label_split": split, "base_checkpoint": str(base_path), "base_sha256": base_sha,
                                      "parameters": parameter_counts(model), **_lr_record(cfg, trainer)})
        metrics = trainer.fit()
        log_summary(metrics, work_dir)
        if ctx.is_main and with_adapters:
            rig = rig_fingerprint(read_domain_frames(cfg.data, cfg.data.train_domain, "train"), cfg.data.input_size)
            out = save_adapter_checkpoint(unwrap_model(trainer.model), work_dir / "adapter.pt", base_path,
                                          rig_fingerprint=rig.to_dict())
            if sha256_file(base_path) != base_sha:
                raise RuntimeError(f"the base checkpoint {base_path} changed during adaptation")
            logger.info("adapter-only checkpoint %s (base %s, SHA-256 %s...; rig of %d cameras %s)", out, base_path,
                        base_sha[:16], len(rig), ", ".join(rig.names))
        return metrics
    finally:
        cleanup_distributed()
