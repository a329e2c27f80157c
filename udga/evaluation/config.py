"""The ``eval`` config section (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass
class EvalConfig:
    """The NDS* protocol (DG-BEV's: car class within 50 m)."""

    classes: list[str] = field(default_factory=lambda: ["car"])  # classes scored; NDS* is their mean
    range: Literal["square", "radial"] = "square"  # square: |x|,|y| <= max_dist; radial: ego distance < max_dist
    max_dist: float = 50.0  # metres
    class_max_dist: dict[str, float] = field(default_factory=dict)  # per-class max_dist overrides (devkit class_range style)
    filter_empty_gt: bool = True  # drop GT boxes with zero LiDAR points where counts exist
    max_boxes_per_frame: int = 500  # keep the highest-scoring predictions per frame
    dist_ths: list[float] = field(default_factory=lambda: [0.5, 1.0, 2.0, 4.0])  # centre-distance matching thresholds, metres
    dist_th_tp: float = 2.0  # threshold whose matches give ATE/ASE/AOE/AVE/AAE
    min_recall: float = 0.1  # AP and TP errors use recall above this
    min_precision: float = 0.1  # precision offset of AP
    bootstrap_draws: int = 1000  # scene-bootstrap resamples for the 95 % intervals (NDS*, mAP, depth AbsRel); 0: none
    bootstrap_seed: int = 0  # seed of the resamples: the same seed and split give every model the same draws (paired)
    depth_metrics: bool = True  # model mode: expected depth against LiDAR (AbsRel, RMSE, delta1, entropy)
