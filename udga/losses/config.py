"""The ``loss`` config section (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional


@dataclass
class PairConfig:
    """How the view pairs (i, j) of L_ov and L_p are found from the calibration."""

    min_overlap: float = 0.02  # a pair is adjacent when this fraction of one camera's frustum samples lands inside the other image, in front of it
    depth_range: Optional[tuple[float, float]] = None  # (near, far) metres of the frustum samples; None: the model's depth-bin range
    grid: tuple[int, int, int] = (12, 24, 12)  # frustum samples per camera: (rows, columns, depths), depths log-spaced
    temporal: bool = True  # also pair every camera with itself in the previous key frame (needs batch["prev"]; L_ov needs the previous frame's depth, model.prev_depth)
    spatial: bool = True  # pair overlapping cameras of the same key frame; false leaves the temporal pairs only (an ablation)


@dataclass
class OverlapConfig:
    """Overlap depth constraint L_ov (Eq. 3-4)."""

    form: Literal["expected", "distribution", "logits"] = "expected"  # expected: distance of expected depths; distribution: BCE of reprojected depth distributions; logits: the released code's SmoothL1 of per-bin logits moved into the neighbour's frustum
    residual: Literal["abs", "rel"] = "abs"  # expected form: |D_j - D*| in metres, or the relative |D_j - D*| / D*
    occlusion_tolerance: float = 0.15  # drop a pixel when view j sees a surface closer than (1 - tol) * D*_{i->j} (occluded in j); <= 0 disables
    edge_tolerance: float = 0.03  # skip cells next to a depth edge in either view (bilinear samples there mix surfaces): |2nd difference of inverse depth| > tol * inverse depth; <= 0 disables
    max_rel_diff: float = 0.0  # also drop pixels with |D_j - D*| / D* above this, either sign (gross outliers); 0 disables
    far_tolerance: float = 0.0  # also drop a pixel when view j sees a surface farther than (1 + tol) * D*_{i->j} (j sees behind the point: a depth edge, a moving object); <= 0 disables
    static_temporal: bool = False  # temporal pairs: leave out cells whose ray hits an annotated object that moved between the key frames, in either view (batch["moving"], data.load_prev; labelled frames only)
    robust: Literal["none", "huber", "log", "truncated"] = "none"  # expected form: the residual r through a robust function of scale robust_scale c; huber: r^2 / 2c below c, r - c / 2 above; log: c log(1 + r / c), ~r below c; truncated: min(r, c) (outliers pay c instead of leaving the mean)
    robust_scale: float = 0.1  # c of robust (the residual's units: relative for residual rel, metres for abs)
    min_over_sources: bool = False  # per pixel of i keep only the smallest residual over its source views
    logits_beta: float = 1.0  # logits form: SmoothL1's beta (torch's; the released code's default 1)
    bce_eps: float = 1e-4  # distribution form: probabilities are clamped to [eps, 1 - eps] inside the log


@dataclass
class PhotometricConfig:
    """Photometric reprojection loss L_p (Eq. 5)."""

    scale: float = 0.25  # resolution of L_p as a fraction of the network input; depth is upsampled and images resized to it
    ssim_weight: float = 0.85  # alpha in alpha * (1 - SSIM) / 2 + (1 - alpha) * L1
    min_over_sources: bool = True  # per pixel of i keep only the smallest error over its source views (monodepth2-style)
    occlusion_mask: bool = False  # also drop pixels that L_ov's occlusion test rejects (uses both depths)
    auto_mask: bool = True  # monodepth2 auto-masking: drop a pixel whose unwarped error (same pixel of j) is not above its warped error (static scene, objects moving with the camera)
    mask_padding: bool = True  # drop pixels on the zero padding of crop / rotation, in i and where they land in j (needs batch["img_valid"])

    def __post_init__(self) -> None:
        if not 0 < self.scale <= 1:
            raise ValueError(f"loss.photometric.scale must be in (0, 1], got {self.scale}")


@dataclass
class LossConfig:
    """Weights of the total objective L = λ_det L_det + λ_d L_d + λ_ov L_ov + λ_p L_p (Eq. 8)."""

    det_weight: float = 1.0  # λ_det, detection (heatmap + box regression)
    depth_weight: float = 3.0  # λ_d, LiDAR depth BCE (Direct Transfer baseline; 0 turns it off)
    overlap_weight: float = 0.0  # λ_ov, multi-view overlap depth constraint (0 turns it off; ~1 for expected/abs, ~30 for distribution)
    photometric_weight: float = 0.0  # λ_p, SSIM photometric loss (0 turns it off; ~2)
    overlap: OverlapConfig = field(default_factory=OverlapConfig)  # form and masks of L_ov
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)  # resolution and masks of L_p
    pairs: PairConfig = field(default_factory=PairConfig)  # adjacency from calibration, temporal pairs
    no_overlap_policy: Literal["error", "warn"] = "error"  # rig without adjacent cameras while L_ov/L_p is on (no spatial pair in 5 consecutive batches, none before): raise, or warn once and skip the spatial term
    self_supervised_on_unlabelled: bool = False  # L_ov and L_p also use frames with labelled=False (L_det never does)
