"""The ``adapters`` config section (standard library only).

Methods (the paper's Tab. 1 rows, Sec. 3.4):

- ``adapter``: LEDA bottleneck adapters in parallel with the targeted blocks; only they train.
  The paper's "Adapter" baseline is this method with ``loss.overlap_weight = loss.photometric_weight = 0``
  (a loss-weight difference only); "Ours" is this method with the depth losses on.
- ``ssf``: SSF (Liu et al. 2022), a per-channel scale and shift after each targeted op.
- ``full_ft``: no injection, everything trainable: the "Full FT" baseline, and the default (source
  pre-training, which never injects). An older ``none`` did the same; it is retired
  (``udga.engine.schema.RETIRED_VALUES``).

Structure presets (appendix table "Comparison with various adapter structures"); the
letters read as size versions (the paper: "Adapter-B, and Adapter-S denotes base, and small
version"; H and T as the larger and the smaller ends of the table's parameter column):

| preset | project down | project up | hidden width |
| --- | --- | --- | --- |
| adapter_h | conv | conv | 2 x (channels / reduction) |
| adapter_b | conv | linear | 2 x (channels / reduction) |
| adapter_s | linear | conv | channels / reduction |
| adapter_t | linear | linear | channels / reduction |
| udga | conv | linear | channels / reduction |

On a ``Linear`` block or a composite block of Linear layers (a transformer FFN, ``[..., C]`` inputs) the
projections are linear whatever the preset, with the ``linear_norm`` in front: with ``layer`` it is the
appendix's LayerNorm adapter (Eq. 11), ``y = ffn(x) + φ_up(σ(φ_down(LN(x))))``, ``φ_up`` zero-initialised.
``hidden_multiplier`` overrides the preset's width multiplier (the BEVFormer configs: 10, reduction 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional

# preset -> (project down kind, project up kind, hidden width multiplier)
ADAPTER_PRESETS: dict[str, tuple[str, str, int]] = {
    "adapter_h": ("conv", "conv", 2),
    "adapter_b": ("conv", "linear", 2),
    "adapter_s": ("linear", "conv", 1),
    "adapter_t": ("linear", "linear", 1),
    "udga": ("conv", "linear", 1),
}

# the BEVDepth locations, then the transformer ones (a query-based detector's BEV encoder and object decoder)
LOCATIONS: tuple[str, ...] = ("backbone", "depthnet", "bev_encoder", "head", "encoder", "decoder")


@dataclass
class LocationTargets:
    """Which modules of one location are wrapped (all conditions must hold)."""

    types: list[str] = field(default_factory=lambda: ["Conv2d"])  # module class names to wrap (Conv2d, Linear, ConvTranspose2d, Bottleneck, ...)
    patterns: list[str] = field(default_factory=lambda: ["*"])  # fnmatch patterns on the name relative to the location prefix; each must match
    exclude: list[str] = field(default_factory=list)  # fnmatch patterns (relative names) never wrapped
    kernel_sizes: list[int] = field(default_factory=list)  # convolutions only: allowed kernel sizes (empty: any); other types unaffected


def _conv3(types: list[str]) -> LocationTargets:
    return LocationTargets(types=types, kernel_sizes=[3])


@dataclass
class AdapterTargets:
    """method=adapter: what is wrapped in each location (defaults: the 3x3 convolutions, plus the DepthNet's Linear layers)."""

    backbone: LocationTargets = field(default_factory=lambda: _conv3(["Conv2d"]))  # image backbone + neck
    depthnet: LocationTargets = field(default_factory=lambda: _conv3(["Conv2d", "Linear"]))  # view transform: DepthNet convs and camera MLP
    bev_encoder: LocationTargets = field(default_factory=lambda: _conv3(["Conv2d"]))  # BEV encoder
    head: LocationTargets = field(default_factory=lambda: _conv3(["Conv2d"]))  # detection head
    encoder: LocationTargets = field(default_factory=lambda: LocationTargets(types=["Linear"]))  # transformer BEV encoder (a config narrows it, e.g. to the FFNs)
    decoder: LocationTargets = field(default_factory=lambda: LocationTargets(types=["Linear"]))  # transformer object decoder


def _ops() -> LocationTargets:
    return LocationTargets(types=["Conv2d", "ConvTranspose2d", "Linear"])


@dataclass
class SSFTargets:
    """method=ssf: what gets a scale and shift in each location (defaults: every conv and linear op)."""

    backbone: LocationTargets = field(default_factory=_ops)  # image backbone + neck
    depthnet: LocationTargets = field(default_factory=_ops)  # view transform (DepthNet)
    bev_encoder: LocationTargets = field(default_factory=_ops)  # BEV encoder
    head: LocationTargets = field(default_factory=_ops)  # detection head
    encoder: LocationTargets = field(default_factory=_ops)  # transformer BEV encoder
    decoder: LocationTargets = field(default_factory=_ops)  # transformer object decoder


@dataclass
class LocationPrefixes:
    """Module-name prefixes of each location in the detector (a module belongs to the first location that matches)."""

    backbone: list[str] = field(default_factory=lambda: ["image_encoder."])  # image backbone (trunk) and neck
    depthnet: list[str] = field(default_factory=lambda: ["depthnet.", "lift_splat."])  # view transform: camera-aware DepthNet (+ lift-splat)
    bev_encoder: list[str] = field(default_factory=lambda: ["bev_encoder."])  # BEV backbone + neck
    head: list[str] = field(default_factory=lambda: ["head."])  # CenterPoint head (BEVFormer: the classification / regression branches)
    encoder: list[str] = field(default_factory=lambda: ["encoder."])  # transformer BEV encoder (BEVFormer: TSA, SCA, FFNs)
    decoder: list[str] = field(default_factory=lambda: ["decoder."])  # transformer object decoder (BEVFormer: DETR decoder layers)


@dataclass
class AdapterConfig:
    """Label-efficient domain adaptation: which parameter-efficient method, and where."""

    method: Literal["adapter", "ssf", "full_ft"] = "full_ft"  # full_ft: no injection, all trainable (pre-training, the Full FT baseline)
    preset: str = "udga"  # adapter structure preset (udga, adapter_h, adapter_b, adapter_s, adapter_t)
    reduction: int = 4  # channel reduction of the bottleneck: hidden = C_in // reduction (x preset multiplier)
    hidden_multiplier: Optional[int] = None  # override the preset's hidden width multiplier (None: the preset's; e.g. 10 with reduction 1: hidden = 10 C_in)
    r: int = 2  # spatial rescale ratio of φ_down: the bottleneck runs at [H/r, W/r]
    targets: list[str] = field(default_factory=lambda: ["backbone", "depthnet", "bev_encoder", "head"])  # locations to inject into
    project_down: Optional[Literal["conv", "linear"]] = None  # override the preset's φ_down kind (conv: strided kxk; linear: avg-pool r + 1x1)
    project_up: Optional[Literal["conv", "linear"]] = None  # override the preset's φ_up kind (conv: kxk at output size; linear: 1x1)
    kernel_size: int = 3  # kernel of the conv projections (odd)
    activation: Literal["relu", "gelu", "silu"] = "relu"  # σ between φ_down and φ_up
    skip: bool = True  # full-resolution skip (1x1, C_in -> hidden) from the adapter input to the up path
    linear_norm: Literal["layer", "batch", "none"] = "layer"  # norm of adapters on Linear blocks ([.., C] inputs); conv blocks use BN (Eq. 6)
    location_prefixes: LocationPrefixes = field(default_factory=LocationPrefixes)  # location -> module-name prefixes in the detector
    adapter_targets: AdapterTargets = field(default_factory=AdapterTargets)  # method=adapter: what is wrapped per location
    ssf_targets: SSFTargets = field(default_factory=SSFTargets)  # method=ssf: what is wrapped per location
    lr_scaling: Literal["none", "inverse_sqrt", "inverse"] = "none"  # lr hint: multiply the base lr by (reference / trainable)^p, p=0.5 or 1
    lr_reference_params: float = 8.8e6  # trainable-parameter count at which the base lr was tuned (the paper's 8.8M)
    recalibrate_frames: int = 0  # beyond the paper: re-estimate the frozen base's BatchNorm statistics on this many unlabelled target train frames before adapting (AdaBN; stored in adapter.pt); 0: off

    def __post_init__(self) -> None:
        if self.preset not in ADAPTER_PRESETS:
            raise ValueError(f"adapters.preset: unknown preset {self.preset!r}; choose one of {sorted(ADAPTER_PRESETS)}")
        if self.reduction < 1:
            raise ValueError(f"adapters.reduction must be >= 1, got {self.reduction}")
        if self.hidden_multiplier is not None and self.hidden_multiplier < 1:
            raise ValueError(f"adapters.hidden_multiplier must be >= 1 (or null), got {self.hidden_multiplier}")
        if self.r < 1:
            raise ValueError(f"adapters.r must be >= 1, got {self.r}")
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ValueError(f"adapters.kernel_size must be a positive odd number, got {self.kernel_size}")
        if self.recalibrate_frames < 0:
            raise ValueError(f"adapters.recalibrate_frames must be >= 0, got {self.recalibrate_frames}")
        if self.lr_reference_params <= 0:
            raise ValueError(f"adapters.lr_reference_params must be > 0, got {self.lr_reference_params}")
        for loc in self.targets:
            if loc not in LOCATIONS:
                raise ValueError(f"adapters.targets: unknown location {loc!r}; known locations: {list(LOCATIONS)}")
