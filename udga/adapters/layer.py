"""The LEDA bottleneck adapter (Sec. 3.4, Eq. 6-7) and the wrapper that puts it beside a block.

For a pre-trained block ``B`` (a convolution, a linear layer, or a whole block such as a
ResNet bottleneck) the wrapper computes ``y = B(x) + A(x)`` with

    A(x) = φ_up(σ(φ_down(BN(x)) ⊕ skip(BN(x))))

**Conv blocks** (``x`` is ``[N, C_in, H, W]``, ``B(x)`` is ``[N, C_out, H_o, W_o]``):

- ``BN``: ``BatchNorm2d(C_in)``, trainable, part of the adapter.
- ``φ_down`` compresses to ``[hidden, H/r, W/r]`` (``hidden = C_in // reduction``):
  ``conv``: a ``k x k`` convolution with stride ``r``; ``linear``: an ``r x r`` average
  pool followed by a 1x1 (per-cell linear) projection.
- The down path is resampled to ``B``'s output size ``[H_o, W_o]`` (bilinear; exact average
  pooling when ``B`` strides further), so a block that changes stride is matched.
- **Skip connection.** The paper: "we fuse each outputs from B, and Adapter by exploiting
  skip-connections that directly link between the downsampling and upsampling paths. By
  doing so, these extensible modules allow to capture high-resolution spatial details".
  We read it as a U-Net style skip inside the adapter: the full-resolution normalised input,
  brought to ``B``'s output size and projected 1x1 to ``hidden`` channels, is added to the
  upsampled down path before ``σ``. The low-resolution path gives context, the skip the
  high-resolution detail; both feed ``φ_up`` (``skip: false`` turns it off).
- ``φ_up`` restores ``C_out`` channels at ``[H_o, W_o]``: ``linear``: a 1x1 projection;
  ``conv``: a ``k x k`` convolution. Its weight and bias start at **zero**, so a freshly
  injected model computes exactly what the base model computes.

**Linear blocks** (``x`` is ``[..., C_in]``, e.g. the DepthNet camera MLP): there are no
spatial axes, so ``r``, the skip and the conv/linear kinds do not apply; the adapter is the
appendix's linear bottleneck (Eq. 8): ``φ_up(σ(φ_down(Norm(x))))`` with ``Linear``
projections and a LayerNorm (or BatchNorm over the flattened leading axes, or none). Wrapped around a
transformer FFN (a composite of Linear layers, ``C_in`` from the first, ``C_out`` from the last) with the
LayerNorm this is the appendix's Eq. 11, ``y = ffn(x) + φ_up(σ(φ_down(LN(x))))``: the LEDA adapter of a
query-based detector, on any module whose input is ``[..., C]``.
"""

from __future__ import annotations

from typing import Any, Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from udga.adapters.wrapper import WrappedModule

__all__ = [
    "ConvAdapter",
    "LinearAdapter",
    "AdapterLayer",
    "block_channels",
    "build_adapter_branch",
    "hidden_width",
    "match_device_dtype",
    "resize_to",
    "ACTIVATIONS",
]

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {"relu": nn.ReLU, "gelu": nn.GELU, "silu": nn.SiLU}
_CONV_TYPES = (nn.Conv2d, nn.ConvTranspose2d)


def resize_to(x: Tensor, size: tuple[int, int]) -> Tensor:
    """Resample ``[N, C, H, W]`` to ``[N, C, *size]``: identity, exact average pool, or bilinear."""
    h, w = x.shape[-2:]
    th, tw = int(size[0]), int(size[1])
    if (h, w) == (th, tw):
        return x
    if th <= h and tw <= w and h % th == 0 and w % tw == 0 and h // th == w // tw:
        return F.avg_pool2d(x, kernel_size=h // th)  # [N, C, th, tw]
    return F.interpolate(x, size=(th, tw), mode="bilinear", align_corners=False)  # [N, C, th, tw]


def block_channels(block: nn.Module) -> tuple[str, int, int]:
    """``(kind, C_in, C_out)`` of a block: ``kind`` is ``"conv"`` or ``"linear"``.

    Leaves report their own channels. For a composite block, ``C_in`` comes from the first
    Conv2d / ConvTranspose2d / Linear in registration order and ``C_out`` from the last one
    (right for torchvision ResNet blocks); the wrapper checks the real output shape at the
    first forward and raises if the rule was wrong for the block.
    """
    if isinstance(block, _CONV_TYPES):
        return "conv", block.in_channels, block.out_channels
    if isinstance(block, nn.Linear):
        return "linear", block.in_features, block.out_features
    leaves = [m for m in block.modules() if isinstance(m, _CONV_TYPES + (nn.Linear,))]
    if not leaves:
        raise ValueError(f"cannot infer the channels of a {type(block).__name__}: it holds no Conv2d or Linear layer")
    first, last = leaves[0], leaves[-1]
    kind = "linear" if isinstance(first, nn.Linear) else "conv"
    c_in = first.in_features if isinstance(first, nn.Linear) else first.in_channels
    c_out = last.out_features if isinstance(last, nn.Linear) else last.out_channels
    return kind, c_in, c_out


def hidden_width(name: str, c_in: int, c_out: int, reduction: int, multiplier: int) -> int:
    """Bottleneck width ``C_in // reduction * multiplier`` (φ_down reduces its input's channels); an error if 0."""
    if reduction > c_in:
        raise ValueError(
            f"adapter for {name!r}: reduction {reduction} is larger than the block's channels "
            f"(in {c_in}, out {c_out}); lower adapters.reduction or exclude the module"
        )
    return (c_in // reduction) * multiplier


class ConvAdapter(nn.Module):
    """The bottleneck branch for conv blocks: ``[N, C_in, H, W] -> [N, C_out, H_o, W_o]``."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        hidden: int,
        r: int,
        down: str,
        up: str,
        kernel_size: int,
        activation: str,
        skip: bool,
    ) -> None:
        super().__init__()
        if down not in ("conv", "linear") or up not in ("conv", "linear"):
            raise ValueError(f"adapter projections must be 'conv' or 'linear', got down={down!r} up={up!r}")
        self.r, self.down_kind, self.up_kind = r, down, up
        self.norm = nn.BatchNorm2d(in_channels)
        k = kernel_size if down == "conv" else 1
        stride = r if down == "conv" else 1
        self.down = nn.Conv2d(in_channels, hidden, k, stride=stride, padding=k // 2)
        self.skip = nn.Conv2d(in_channels, hidden, 1) if skip else None
        self.act = ACTIVATIONS[activation]()
        k_up = kernel_size if up == "conv" else 1
        self.up = nn.Conv2d(hidden, out_channels, k_up, padding=k_up // 2)
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, x: Tensor, out_size: tuple[int, int]) -> Tensor:
        """``x`` ``[N, C_in, H, W]`` -> ``[N, C_out, *out_size]``."""
        z = self.norm(x)  # [N, C_in, H, W]
        if self.down_kind == "linear" and self.r > 1:
            z_low = F.avg_pool2d(z, self.r, ceil_mode=True)  # [N, C_in, H/r, W/r]
        else:
            z_low = z
        d = resize_to(self.down(z_low), out_size)  # [N, hidden, H/r, W/r] -> [N, hidden, H_o, W_o]
        if self.skip is not None:
            d = d + self.skip(resize_to(z, out_size))  # + [N, hidden, H_o, W_o]
        return self.up(self.act(d))  # [N, C_out, H_o, W_o]


class LinearAdapter(nn.Module):
    """The bottleneck branch for linear blocks: ``[..., C_in] -> [..., C_out]``."""

    def __init__(self, in_features: int, out_features: int, hidden: int, activation: str, norm: str) -> None:
        super().__init__()
        if norm == "layer":
            self.norm: nn.Module = nn.LayerNorm(in_features)
        elif norm == "batch":
            self.norm = nn.BatchNorm1d(in_features)
        elif norm == "none":
            self.norm = nn.Identity()
        else:
            raise ValueError(f"linear adapter norm must be layer, batch or none, got {norm!r}")
        self.down = nn.Linear(in_features, hidden)
        self.act = ACTIVATIONS[activation]()
        self.up = nn.Linear(hidden, out_features)
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, x: Tensor, out_size: Any = None) -> Tensor:
        """``x`` ``[..., C_in]`` -> ``[..., C_out]`` (``out_size`` unused)."""
        if isinstance(self.norm, nn.BatchNorm1d):
            z = self.norm(x.reshape(-1, x.shape[-1])).reshape(x.shape)  # BN over all leading axes
        else:
            z = self.norm(x)  # [..., C_in]
        return self.up(self.act(self.down(z)))  # [..., C_out]


class AdapterLayer(WrappedModule):
    """``y = base_layer(x, ...) + adapter(x)``; the adapter sees the first positional input."""

    def __init__(self, base_layer: nn.Module, adapter: nn.Module, name: str) -> None:
        super().__init__(base_layer, name)
        self.adapter = adapter

    def forward(self, x: Tensor, *args: Any, **kwargs: Any) -> Tensor:
        """Same signature and output shape as ``base_layer``."""
        y = self.base_layer(x, *args, **kwargs)
        if not isinstance(y, Tensor):
            raise TypeError(f"adapter on {self.wrapped_name!r}: the block returned {type(y).__name__}, not a tensor")
        a = self.adapter(x, tuple(y.shape[-2:]))
        if a.shape != y.shape:
            raise RuntimeError(
                f"adapter on {self.wrapped_name!r}: adapter output {tuple(a.shape)} does not match the block's "
                f"output {tuple(y.shape)}; the block's channels were inferred wrongly, target its conv layers instead"
            )
        return y + a.to(y.dtype)

    def extra_repr(self) -> str:
        return f"wraps={self.wrapped_name!r}"


def build_adapter_branch(
    name: str,
    block: nn.Module,
    *,
    reduction: int,
    multiplier: int,
    r: int,
    down: str,
    up: str,
    kernel_size: int,
    activation: str,
    skip: bool,
    linear_norm: str,
) -> nn.Module:
    """The adapter branch ``A`` for ``block`` (named ``name`` in the model, for errors)."""
    kind, c_in, c_out = block_channels(block)
    hidden = hidden_width(name, c_in, c_out, reduction, multiplier)
    if kind == "linear":
        return LinearAdapter(c_in, c_out, hidden, activation, linear_norm)
    return ConvAdapter(c_in, c_out, hidden, r, down, up, kernel_size, activation, skip)


def match_device_dtype(module: nn.Module, like: nn.Module) -> nn.Module:
    """Move ``module`` to the device and floating dtype of ``like``'s first parameter."""
    ref = next(iter(like.parameters()), None)
    if ref is None:
        return module
    return module.to(device=ref.device, dtype=ref.dtype if ref.is_floating_point() else torch.float32)
