"""Small tensor helpers several layers share: image de-normalisation, parameter counts."""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

__all__ = ["denormalize", "parameter_counts"]


def denormalize(imgs: torch.Tensor, mean: Sequence[float], std: Sequence[float]) -> torch.Tensor:
    """Network-input images ``[..., 3, H, W]`` (normalised with ``data.img_mean`` / ``data.img_std``)
    back to RGB in [0, 1], same shape and dtype."""
    m = imgs.new_tensor(list(mean)).view(3, 1, 1)
    s = imgs.new_tensor(list(std)).view(3, 1, 1)
    return (imgs * s + m).clamp(0.0, 1.0)


def parameter_counts(model: nn.Module) -> dict[str, int]:
    """``total`` and ``trainable`` (``requires_grad``) parameter counts of ``model``."""
    params = list(model.parameters())
    return {"total": sum(p.numel() for p in params), "trainable": sum(p.numel() for p in params if p.requires_grad)}
