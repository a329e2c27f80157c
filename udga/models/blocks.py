"""Shared building blocks: conv-BN-ReLU, a SECOND-FPN style neck, residual stages, activation checkpointing."""

from __future__ import annotations

from contextlib import contextmanager, nullcontext
from typing import Iterator, Sequence

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint
from torchvision.models.resnet import BasicBlock

__all__ = ["conv_bn_relu", "SecondFPN", "residual_stage", "run_checkpointed"]


@contextmanager
def _batchnorm_stats_kept(module: nn.Module) -> Iterator[None]:
    """Within: every BatchNorm of ``module`` normalises with its batch statistics as in training but leaves its
    running statistics unchanged (momentum 0; ``num_batches_tracked`` restored on exit)."""
    bns = [m for m in module.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    saved = [(m.momentum, None if m.num_batches_tracked is None else m.num_batches_tracked.clone()) for m in bns]
    for m in bns:
        m.momentum = 0.0
    try:
        yield
    finally:
        for m, (momentum, tracked) in zip(bns, saved):
            m.momentum = momentum
            if tracked is not None:
                m.num_batches_tracked.copy_(tracked)


def run_checkpointed(module: nn.Module, x: torch.Tensor, enabled: bool = True) -> torch.Tensor:
    """``module(x)``, with activation checkpointing when ``enabled`` and a backward pass will follow (training, grad
    on): the block's inner activations are recomputed during backward instead of kept. Values and gradients are
    those of ``module(x)`` (dropout's random state is replayed), and the recomputation leaves BatchNorm's running
    statistics as the forward pass set them, so one step updates them once, as without checkpointing."""
    if not (enabled and module.training and torch.is_grad_enabled()):
        return module(x)
    return checkpoint(module, x, use_reentrant=False, context_fn=lambda: (nullcontext(), _batchnorm_stats_kept(module)))


def conv_bn_relu(cin: int, cout: int, kernel: int = 3, stride: int = 1, padding: int | None = None, dilation: int = 1) -> nn.Sequential:
    """Conv (no bias) + BatchNorm + ReLU; 'same' padding by default."""
    pad = dilation * (kernel - 1) // 2 if padding is None else padding
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=pad, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _resample(cin: int, cout: int, in_stride: int, out_stride: int) -> nn.Sequential:
    """Bring a level from ``in_stride`` to ``out_stride``: strided conv, 1x1 conv or transposed conv."""
    if in_stride < out_stride:
        if out_stride % in_stride:
            raise ValueError(f"neck: stride {out_stride} is not a multiple of level stride {in_stride}")
        k = out_stride // in_stride
        return conv_bn_relu(cin, cout, kernel=k, stride=k, padding=0)
    if in_stride > out_stride:
        if in_stride % out_stride:
            raise ValueError(f"neck: level stride {in_stride} is not a multiple of stride {out_stride}")
        k = in_stride // out_stride
        return nn.Sequential(
            nn.ConvTranspose2d(cin, cout, k, stride=k, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
        )
    return conv_bn_relu(cin, cout, kernel=1, padding=0)


class SecondFPN(nn.Module):
    """SECOND-FPN style neck: every level resampled to one stride, then concatenated.

    Input: a list of ``[B, C_l, H / s_l, W / s_l]``; output ``[B, len * out_channels, H / s, W / s]``.
    """

    def __init__(self, in_channels: Sequence[int], in_strides: Sequence[int], out_channels: int, out_stride: int) -> None:
        super().__init__()
        if len(in_channels) != len(in_strides):
            raise ValueError(f"neck: {len(in_channels)} channel counts for {len(in_strides)} strides")
        self.blocks = nn.ModuleList(
            [_resample(c, out_channels, s, out_stride) for c, s in zip(in_channels, in_strides)]
        )
        self.out_channels = out_channels * len(in_channels)

    def forward(self, levels: Sequence[torch.Tensor]) -> torch.Tensor:
        outs = [block(x) for block, x in zip(self.blocks, levels)]
        size = outs[0].shape[-2:]
        for i, o in enumerate(outs):
            if o.shape[-2:] != size:
                raise ValueError(f"neck: level {i} resampled to {tuple(o.shape[-2:])}, level 0 to {tuple(size)}; input size must be divisible by the largest stride")
        return torch.cat(outs, dim=1)  # [B, L * C, h, w]


def residual_stage(cin: int, cout: int, blocks: int, stride: int = 1) -> nn.Sequential:
    """``blocks`` torchvision BasicBlocks; the first changes channels / stride with a 1x1 shortcut."""
    layers = []
    for i in range(blocks):
        down = None
        if i == 0 and (stride != 1 or cin != cout):
            down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout))
        block = BasicBlock(cin if i == 0 else cout, cout, stride=stride if i == 0 else 1, downsample=down)
        layers.append(block)
    return nn.Sequential(*layers)
