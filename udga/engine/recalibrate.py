"""Label-free BatchNorm recalibration of a trained model on unlabelled target frames (AdaBN).

:func:`recalibrate_on_target` runs the base over frames of the target's train split with the
evaluation transform (no labels are read) and replaces its BatchNorm running statistics
(``udga.adapters.recal``). :func:`recalibrate_checkpoint` is ``tools/recalibrate.py``: it writes
a statistics-only file that ``tools/eval.py --checkpoint FILE --base BASE`` evaluates ("DT + recal",
zero labels); adaptation does the same first with ``adapters.recalibrate_frames``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch
from torch import nn

from udga.adapters.checkpoint import bnstats_state_dict
from udga.adapters.recal import recalibrate_batchnorm
from udga.data.build import build_dataloader, build_dataset
from udga.engine.checkpoint import load_checkpoint, load_model_state, save_checkpoint
from udga.engine.distributed import resolve_device
from udga.engine.build import build_model, check_consistency
from udga.engine.schema import load_config
from udga.engine.trainer import move_to_device
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["recalibrate_on_target", "recalibrate_checkpoint"]


def recalibrate_on_target(model: nn.Module, cfg: Any, frames: int, device: torch.device) -> int:
    """Recalibrate ``model``'s base BatchNorms on ``frames`` target train frames spread evenly over
    the split (evaluation transform, batches of ``data.batch_size``); returns the frames used."""
    if cfg.data.target is None:
        raise ValueError("recalibration needs data.target (its train split's frames, unlabelled)")
    dataset = build_dataset(cfg.data, "target", "train", train=False, depth_stride=cfg.model.backbone.out_stride)
    n = min(int(frames), len(dataset))
    if n < 1:
        raise ValueError(f"recalibration: {frames} frames asked, the target train split has {len(dataset)}")
    index = np.unique(np.linspace(0, len(dataset) - 1, n).round().astype(int)).tolist()
    loader = build_dataloader(torch.utils.data.Subset(dataset, index), cfg.data.batch_size, cfg.data.num_workers)
    batches = recalibrate_batchnorm(model, loader, lambda m, b: m(move_to_device(b, device)))
    logger.info("BatchNorm statistics re-estimated on %d unlabelled target frames (%d batches)", len(index), batches)
    return len(index)


def recalibrate_checkpoint(config: str, base: str, frames: int, out: str, overrides: Sequence[str] = (),
                           device: Optional[str] = None) -> Path:
    """``tools/recalibrate.py``: load ``base``, recalibrate on ``frames`` target frames, write the
    statistics-only file ``out`` (with the base's SHA-256 and fingerprint) atomically."""
    cfg = load_config(config, overrides)
    check_consistency(cfg, training=False)
    dev = resolve_device(device or cfg.train.device)
    model = build_model(cfg, torch.device("cpu"), init=False)
    load_model_state(model, load_checkpoint(base), base)
    model.to(dev)
    used = recalibrate_on_target(model, cfg, frames, dev)
    path = save_checkpoint(bnstats_state_dict(model, base, used), Path(out))
    logger.info("recalibrated BatchNorm statistics (%d target frames) written to %s", used, path)
    return path
