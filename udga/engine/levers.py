"""GPU throughput levers of the ``train`` and ``optim`` sections, applied where the trainer and the
benchmark set up the model and the loader (docs/training.md, "Speed levers"). Every default
leaves a run as it was.

- ``train.channels_last``: :func:`apply_model_levers` puts every convolution's weight in
  channels-last memory format; cuDNN (and oneDNN on CPU) then keep the activations in it too.
  Only conv weights are converted, never a buffer (the frustum must stay contiguous).
- ``train.compile_backbone``: ``nn.Module.compile`` of ``model.image_encoder`` in place, so the
  parameter names (and the checkpoints) do not change.
- ``train.compile_losses``: :func:`apply_loss_levers`, ``torch.compile`` of the DG losses' fp32 body
  (``udga.losses.dg.DGLosses.compile``); inductor's fused kernels change the last bits of L_ov / L_p.
- ``optim.fused``: :func:`udga.engine.optim.build_optimizer`'s fused AdamW.
- ``train.pin_memory`` / ``train.persistent_workers``: :func:`loader_options`.
- ``train.amp``: the trainer's autocast. The voxel pooling accumulates in fp32 whatever the
  autocast (``udga.ops.voxel_pool`` leaves autocast for its sums).

GPU JPEG decoding (``torchvision.io.decode_jpeg`` on the device) is a benchmark comparison only
(``udga.benchmarks.gpu``): the dataset decodes, undistorts and augments each image in the
DataLoader workers, so it has no config switch.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["apply_model_levers", "apply_loss_levers", "loader_options", "BACKBONE"]

BACKBONE = "image_encoder"  # the detector's image backbone (ResNet + SECOND-FPN), what compile_backbone compiles
_CONVS = (nn.Conv2d, nn.ConvTranspose2d)


def apply_model_levers(model: nn.Module, train_cfg: Any) -> nn.Module:
    """``train.channels_last`` and ``train.compile_backbone`` applied to ``model`` in place; returns it.

    Raises:
        ValueError: ``compile_backbone`` on a model without an ``image_encoder`` module.
    """
    done = []
    if train_cfg.channels_last:
        convs = [m for m in model.modules() if isinstance(m, _CONVS)]
        for conv in convs:
            conv.to(memory_format=torch.channels_last)  # the weight (4-D); the bias is 1-D and unchanged
        done.append(f"channels_last ({len(convs)} convolutions)")
    if train_cfg.compile_backbone != "off":
        backbone = getattr(model, BACKBONE, None)
        if not isinstance(backbone, nn.Module):
            raise ValueError(f"train.compile_backbone={train_cfg.compile_backbone}: {type(model).__name__} has no "
                             f"'{BACKBONE}' module to compile; set train.compile_backbone=off")
        backbone.compile(backend=train_cfg.compile_backbone)
        done.append(f"torch.compile of {BACKBONE} ({train_cfg.compile_backbone})")
    if done:
        logger.info("speed levers: %s", ", ".join(done))
    return model


def apply_loss_levers(dg_losses: Any, train_cfg: Any) -> None:
    """``train.compile_losses`` applied to ``dg_losses`` (a ``udga.losses.dg.DGLosses``) in place.

    Raises:
        ValueError: ``compile_losses`` on without any DG loss on (λ_ov = λ_p = 0): nothing would be compiled.
    """
    backend = train_cfg.compile_losses
    if backend == "off":
        return
    if not dg_losses.active:
        raise ValueError(f"train.compile_losses={backend}: this config has no DG loss to compile (loss.overlap_weight "
                         "and loss.photometric_weight are 0); set train.compile_losses=off")
    dg_losses.compile(backend)
    logger.info("speed levers: torch.compile of the DG losses (%s)", backend)


def loader_options(train_cfg: Any, device: torch.device, num_workers: int) -> dict[str, bool]:
    """``pin_memory`` and ``persistent_workers`` of the training DataLoader.

    Raises:
        ValueError: ``train.pin_memory=on`` without a CUDA device, or ``train.persistent_workers``
            with ``data.num_workers`` 0 (neither is silently dropped).
    """
    if train_cfg.pin_memory == "on" and device.type != "cuda":
        raise ValueError(f"train.pin_memory=on needs a CUDA device (this run is on {device}); use auto or off")
    if train_cfg.persistent_workers and num_workers <= 0:
        raise ValueError("train.persistent_workers=true needs data.num_workers > 0 (it is 0)")
    pin = device.type == "cuda" if train_cfg.pin_memory == "auto" else train_cfg.pin_memory == "on"
    return {"pin_memory": pin, "persistent_workers": bool(train_cfg.persistent_workers)}
