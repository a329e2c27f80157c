"""Image encoder: torchvision ResNet-18/34/50 trunk (all four stages, or the first 1-3) + SECOND-FPN neck."""

from __future__ import annotations

import os
from typing import Optional

import torch
from torch import nn
from torchvision.models import resnet18, resnet34, resnet50

from udga.models.blocks import SecondFPN, run_checkpointed
from udga.utils import get_logger

__all__ = ["ImageEncoder", "load_backbone_weights", "stage_channels"]

logger = get_logger(__name__)

_RESNETS = {18: (resnet18, (64, 128, 256, 512)), 34: (resnet34, (64, 128, 256, 512)), 50: (resnet50, (256, 512, 1024, 2048))}
_LEVEL_STRIDES = (4, 8, 16, 32)


def stage_channels(depth: int) -> tuple[int, int, int, int]:
    """Output channels of the four ResNet stages of ``depth`` (18, 34 or 50)."""
    if depth not in _RESNETS:
        raise ValueError(f"model.backbone.depth must be one of {sorted(_RESNETS)}, got {depth}")
    return _RESNETS[depth][1]
# torchvision classifier keys an ImageNet file carries that the trunk does not use
_IGNORED_PREFIXES = ("fc.",)


def load_backbone_weights(trunk: nn.Module, path: str) -> None:
    """Load a torchvision-style ResNet state dict from a local file into ``trunk``.

    A truncated trunk (``num_stages`` < 4) takes the stages it has; the file's deeper stages are
    dropped (and logged), never the other way round.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file holds no state dict, or keys are missing / unexpected / mis-shaped
            (all of them listed).
    """
    if not os.path.isfile(path):
        raise FileNotFoundError(f"model.backbone.pretrained: file not found: {path}")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"model.backbone.pretrained: {path} does not hold a state dict of tensors")
    state = {k: v for k, v in state.items() if not k.startswith(_IGNORED_PREFIXES)}
    absent = tuple(f"layer{i}." for i in range(getattr(trunk, "num_stages", 4) + 1, 5))
    if absent:
        dropped = [k for k in state if k.startswith(absent)]
        state = {k: v for k, v in state.items() if not k.startswith(absent)}
        logger.info("truncated trunk: ignoring %d tensors of %s in %s", len(dropped), "/".join(a[:-1] for a in absent), path)
    own = trunk.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(f"{k}: file {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
                    for k in set(own) & set(state) if state[k].shape != own[k].shape)
    if missing or unexpected or shapes:
        raise ValueError(
            f"model.backbone.pretrained: {path} does not match the ResNet trunk;\n"
            f"  missing keys ({len(missing)}): {missing}\n  unexpected keys ({len(unexpected)}): {unexpected}\n"
            f"  shape mismatches ({len(shapes)}): {shapes}"
        )
    trunk.load_state_dict(state, strict=True)
    logger.info("loaded backbone weights from %s (%d tensors)", path, len(state))


class _Trunk(nn.Module):
    """ResNet stem and the first ``num_stages`` stages; returns C2..C(1+num_stages) (strides 4, 8, 16, 32)."""

    def __init__(self, depth: int, num_stages: int = 4, checkpointing: bool = False) -> None:
        super().__init__()
        net = _RESNETS[depth][0](weights=None)
        self.num_stages, self.checkpointing = num_stages, checkpointing
        self.conv1, self.bn1, self.relu, self.maxpool = net.conv1, net.bn1, net.relu, net.maxpool
        for i in range(1, num_stages + 1):
            setattr(self, f"layer{i}", getattr(net, f"layer{i}"))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.relu(self.bn1(self.conv1(x)))  # [B*N, 64, H/2, W/2]
        # the pooling in channels-last memory: the same values and gradients, 8x faster on the CPU than NCHW
        # (torch 2.x's NCHW max_pool2d is not vectorised; tools/profile_step.py, docs/benchmarks.md)
        x = self.maxpool(x.contiguous(memory_format=torch.channels_last)).contiguous()  # [B*N, 64, H/4, W/4]
        outs = []
        for i in range(1, self.num_stages + 1):
            x = run_checkpointed(getattr(self, f"layer{i}"), x, self.checkpointing)  # [B*N, C_i, H/2^(i+1), W/2^(i+1)]
            outs.append(x)
        return outs


class ImageEncoder(nn.Module):
    """ResNet + SECOND-FPN: images ``[B*N, 3, H, W]`` -> features ``[B*N, L*neck_channels, H/s, W/s]``.

    Args:
        depth: 18, 34 or 50.
        out_stride: the one stride the neck brings the levels to (4, 8, 16 or 32).
        neck_channels: channels per level; the output has ``L = num_stages`` times this.
        frozen_stages: -1 none, 0 the stem, k the stem and stages 1..k (no grads, BN in eval mode).
        pretrained: local torchvision ResNet ``.pth`` (None: random init).
        neck: the neck over the trunk's list of stage outputs (None: the SECOND-FPN of ``neck_channels`` at
            ``out_stride``); it must have ``out_channels``. The BEVFormer detector passes its FPN.
        num_stages: ResNet stages kept (4: the whole trunk; 2: stem + layer1 + layer2, strides 4 and 8,
            0.68M parameters for ResNet-18, the CPU presets' choice).
        checkpointing: recompute each ResNet stage's activations in backward instead of keeping them
            (``model.backbone.checkpointing``; the same values and gradients, less memory, a slower step).
    """

    def __init__(self, depth: int, out_stride: int, neck_channels: int, frozen_stages: int = -1,
                 pretrained: Optional[str] = None, num_stages: int = 4, neck: Optional[nn.Module] = None,
                 checkpointing: bool = False) -> None:
        super().__init__()
        if depth not in _RESNETS:
            raise ValueError(f"model.backbone.depth must be one of {sorted(_RESNETS)}, got {depth}")
        if not 1 <= num_stages <= 4:
            raise ValueError(f"model.backbone.num_stages must be in [1, 4], got {num_stages}")
        if not -1 <= frozen_stages <= num_stages:
            raise ValueError(f"model.backbone.frozen_stages must be in [-1, num_stages={num_stages}], got {frozen_stages}")
        self.trunk = _Trunk(depth, num_stages, checkpointing)
        if pretrained is not None:
            load_backbone_weights(self.trunk, pretrained)
        if neck is None:
            neck = SecondFPN(_RESNETS[depth][1][:num_stages], _LEVEL_STRIDES[:num_stages], neck_channels, out_stride)
        self.neck = neck
        self.out_channels = self.neck.out_channels
        self.out_stride = out_stride
        self.frozen_stages = frozen_stages
        for module in self._frozen_modules():
            for p in module.parameters():
                p.requires_grad_(False)

    def _frozen_modules(self) -> list[nn.Module]:
        if self.frozen_stages < 0:
            return []
        t = self.trunk
        return [t.conv1, t.bn1] + [getattr(t, f"layer{i}") for i in range(1, self.frozen_stages + 1)]

    def train(self, mode: bool = True) -> "ImageEncoder":
        super().train(mode)
        for module in self._frozen_modules():
            module.eval()  # frozen BN keeps its statistics
        return self

    def forward(self, imgs: torch.Tensor) -> torch.Tensor:
        """[B*N, 3, H, W] normalised RGB -> [B*N, out_channels, H/s, W/s] (a custom ``neck``: what it returns)."""
        return self.neck(self.trunk(imgs))
