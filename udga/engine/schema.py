"""The root configuration: one typed section per subsystem, owned by the engine that consumes it.

Each section's dataclass lives next to the code that uses it (``udga/<package>/config.py``,
standard library only) and is turned into constructor arguments by that package's
``build`` function. This module assembles them into :class:`Config`, names the keys and
values retired from it, and binds the generic loader of :mod:`udga.config` to it. No module
but the engine receives the whole ``Config``.

Importing this module imports no torch: the engine's ``__init__`` and the ``__init__`` of
every package with a section hold no imports (docs/ARCHITECTURE.md, "Package ``__init__``").
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Sequence

from udga.adapters.config import AdapterConfig
from udga.config import Retired, from_dict, load
from udga.data.config import DataConfig
from udga.engine.config import OptimConfig, TrainConfig
from udga.evaluation.config import EvalConfig
from udga.losses.config import LossConfig
from udga.models.config import ModelConfig

__all__ = ["Config", "RETIRED_KEYS", "RETIRED_VALUES", "load_config", "config_from_dict"]

# keys that existed once: an error in a user's config, dropped (and logged) from an older run's resolved config
RETIRED_KEYS = {
    "model.depth_loss": "λ_d is loss.depth_weight; Eq. 8's four λ are applied in one place (udga.losses.objective)",
    "model.input_size": "the network input size is data.input_size alone (the model is built for it); set that key",
    "data.few_label.fraction": "the few-label split is tools/adapt.py --split (1pct ... 100pct or a token-list file)",
    "data.few_label.file": "a saved split is tools/adapt.py --split <file.json|file.txt>",
    "data.depth_stride": "the LiDAR depth maps are made on the model's depth-map cells: model.backbone.out_stride",
}

# values that existed once, with the value that now does the same: an error in a user's config, replaced
# (and logged) in an older run's resolved config
RETIRED_VALUES = {
    "adapters.method": {"none": "full_ft"},  # both injected nothing and trained everything
}

_RETIRED = Retired(keys=RETIRED_KEYS, values=RETIRED_VALUES)


@dataclass
class Config:
    """A whole experiment. Every field is a section; see each section for its keys."""

    data: DataConfig = field(default_factory=DataConfig)  # datasets, rigs, input size, augmentation, splits
    model: ModelConfig = field(default_factory=ModelConfig)  # the BEVDepth-style detector
    adapters: AdapterConfig = field(default_factory=AdapterConfig)  # LEDA adapters / SSF / full fine-tuning
    loss: LossConfig = field(default_factory=LossConfig)  # weights of L_det, L_d, L_ov, L_p
    optim: OptimConfig = field(default_factory=OptimConfig)  # optimiser and schedule
    train: TrainConfig = field(default_factory=TrainConfig)  # loop, work dir, checkpoints, seed
    eval: EvalConfig = field(default_factory=EvalConfig)  # NDS* protocol


def load_config(path: str | os.PathLike, overrides: Sequence[str] | None = None, history: bool = False) -> Config:
    """Load a YAML config (merged onto its ``base:`` files) and dotted overrides onto :class:`Config`.

    Args:
        path: the YAML file.
        overrides: ``["optim.lr=1e-4", "data.source.root=/data/nuscenes"]``.
        history: the file is an older run's resolved ``config.yaml``: keys retired since
            (:data:`RETIRED_KEYS`) are dropped and retired values (:data:`RETIRED_VALUES`) replaced,
            with a log line, instead of being an error.
    Raises:
        udga.config.ConfigError: a missing file, a YAML syntax error (file and line), a base with a
            ``base:`` of its own (naming both files), a bad override, an unknown or retired key or a
            wrong type.
    """
    return load(Config, path, overrides, history=history, retired=_RETIRED)


def config_from_dict(tree: dict[str, Any], origin: str = "<dict>", history: bool = True) -> Config:
    """Rebuild a :class:`Config` from :func:`udga.config.config_to_dict` output (e.g. from a checkpoint); a
    stored config is history by default: keys retired since it was written are dropped and retired values
    replaced (and logged)."""
    return from_dict(Config, tree, origin, history=history, retired=_RETIRED)
