"""The root configuration schema: one typed section per subsystem.

Each section's dataclass lives next to the code that uses it (``udga/<package>/config.py``,
standard library only) and is turned into constructor arguments by that package's
``build`` function. This module only assembles them; no module receives the whole
``Config`` except the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from udga.adapters.config import AdapterConfig
from udga.data.config import DataConfig
from udga.engine.config import OptimConfig, TrainConfig
from udga.evaluation.config import EvalConfig
from udga.losses.config import LossConfig
from udga.models.config import ModelConfig

__all__ = ["Config", "RETIRED_KEYS"]

# keys that existed once: an error in a user's config, dropped (and logged) from an older run's resolved config
RETIRED_KEYS = {
    "model.depth_loss": "λ_d is loss.depth_weight; Eq. 8's four λ are applied in one place (udga.losses.objective)",
    "model.input_size": "the network input size is data.input_size alone (the model is built for it); set that key",
    "data.few_label.fraction": "the few-label split is tools/adapt.py --split (1pct ... 100pct or a token-list file)",
    "data.few_label.file": "a saved split is tools/adapt.py --split <file.json|file.txt>",
    "data.depth_stride": "the LiDAR depth maps are made on the model's depth-map cells: model.backbone.out_stride",
}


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
