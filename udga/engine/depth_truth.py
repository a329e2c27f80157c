"""The truth test of the self-supervised depth losses: does the true depth score lowest?

A loss that trains depth without labels (L_ov, L_p) is only as good as its minimum. This feeds the
trainer's own loss function (:func:`udga.engine.losses.make_detector_loss_fn`, with ``DGLosses`` built
from the run config) with depth logits that encode a known depth map, on real batches of the dataset:

- the truth: the synthetic world's rendered depth (``make_synthetic.py --save-depth``), sampled at the
  rays of the depth-cell centres through each view's image augmentation
  (:func:`udga.data.depth.true_depth_cells`), for the key frame and its previous frame;
- wrong hypotheses: the truth scaled by a factor, a flat map, and the truth scaled per camera.

Each term (L_ov and L_p, all pairs, spatial pairs only, temporal pairs only) is evaluated unweighted on
every hypothesis; ``ratio = term(hypothesis) / term(truth)`` must exceed 1 for the loss to prefer the
truth. ``python tools/depth_truth.py CONFIG`` prints the table; ``tests/test_losses_truth.py`` asserts it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
import torch
from torch import nn

from udga.data.build import build_dataset
from udga.data.dataset import DetectionDataset, collate
from udga.data.depth import true_depth_cells
from udga.data.records import FrameRecord
from udga.engine.losses import make_detector_loss_fn
from udga.engine.schema import load_config
from udga.losses.dg import build_dg_losses
from udga.losses.objective import loss_weights
from udga.models.view_transform import depth_bin_centres

__all__ = ["TERMS", "hypotheses", "encode_logits", "true_depth_of", "DepthOracle", "truth_table", "TruthRow"]

SCALES = (0.6, 0.8, 0.9, 1.1, 1.25, 1.6)
FLATS = (10.0, 20.0, 30.0)
# term -> (λ_ov on, λ_p on, spatial pairs, temporal pairs)
TERMS = {
    "ov": (True, False, True, True), "ov_spatial": (True, False, True, False), "ov_temporal": (True, False, False, True),
    "p": (False, True, True, True), "p_spatial": (False, True, True, False), "p_temporal": (False, True, False, True),
}


def true_depth_of(frame: FrameRecord, img_aug: np.ndarray, input_hw: tuple[int, int], stride: int) -> np.ndarray:
    """[N, h, w] true depth (metres, 0 on the sky) of a frame's cameras at the depth cells, from the
    ``depth/<CHANNEL>/<stem>.npz`` files beside ``samples/`` that ``make_synthetic.py --save-depth`` writes."""
    out = []
    for n, cam in enumerate(frame.cameras):
        path = Path(cam.image_path.replace("/samples/", "/depth/")).with_suffix(".npz")
        if not path.is_file():
            raise FileNotFoundError(f"true depth {path} not found: write the world with tools/make_synthetic.py --save-depth")
        out.append(true_depth_cells(np.load(path)["depth"], img_aug[n], input_hw, stride))
    return np.stack(out)


def hypotheses(true: torch.Tensor, seed: int = 0, scales: Sequence[float] = SCALES, flats: Sequence[float] = FLATS,
               ) -> dict[str, Callable[[torch.Tensor], torch.Tensor]]:
    """name -> depth map transform ([B, N, h, w] metres, 0 = sky), the truth first. Scales keep the sky;
    flat maps cover it; ``per_camera`` scales each camera (the same in both frames) by a factor drawn
    log-uniformly at 10-40 % away from 1 with a random sign."""
    N = true.shape[1]
    g = np.random.default_rng(seed)
    per_cam = torch.tensor(np.exp(g.choice([-1.0, 1.0], N) * g.uniform(math.log(1.1), math.log(1.4), N)), dtype=torch.float32)
    out: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"true": lambda d: d}
    for s in scales:
        out[f"x{s:g}"] = lambda d, s=s: d * s
    for f in flats:
        out[f"flat{f:g}m"] = lambda d, f=f: torch.full_like(d, f)
    out["per_camera"] = lambda d: d * per_cam.view(1, -1, 1, 1)
    return out


def encode_logits(depth: torch.Tensor, bins: tuple[float, float, float], encoding: str) -> torch.Tensor:
    """Depth-bin logits [B, N, D, h, w] whose softmax encodes ``depth`` [B, N, h, w] (0, the sky: the far end).

    ``interp``: the mass split linearly between the two bin centres around the depth; ``gaussian``: a
    Gaussian over the bins, one bin wide, whose centre is placed (bisection) so that its mean over the
    bins is the depth (at the ends of the range a Gaussian centred on the depth would be cut off and
    its mean pulled inwards). In both the expected depth equals the depth, clamped to the centres' range.
    """
    dmin, dmax, step = bins
    centres = depth_bin_centres(bins).float()  # [D]
    D = centres.numel()
    d = torch.where(depth > 0, depth, torch.full_like(depth, dmax)).clamp(float(centres[0]), float(centres[-1]))
    if encoding == "gaussian":
        c = centres.view(1, 1, -1, 1, 1)
        gauss = lambda mu: -0.5 * ((mu[:, :, None] - c) / step) ** 2  # noqa: E731
        lo, hi = d - 4 * step, d + 4 * step
        for _ in range(40):  # the mean is increasing in the centre
            mid = (lo + hi) / 2
            above = (gauss(mid).softmax(2) * c).sum(2) > d
            lo, hi = torch.where(above, lo, mid), torch.where(above, mid, hi)
        return gauss((lo + hi) / 2)
    if encoding != "interp":
        raise ValueError(f"unknown logit encoding {encoding!r}; use 'interp' or 'gaussian'")
    f = (d - centres[0]) / step  # [B, N, h, w] in [0, D - 1]
    lo = f.floor().clamp(max=D - 2)
    w_hi = (f - lo)[:, :, None]
    k = torch.arange(D).view(1, 1, -1, 1, 1)
    probs = torch.where(k == lo[:, :, None].long(), 1 - w_hi, torch.zeros(())) + torch.where(k == lo[:, :, None].long() + 1, w_hi, torch.zeros(()))
    return probs.clamp(min=1e-8).log()


class DepthOracle(nn.Module):
    """A stand-in detector that predicts given depth maps: ``forward`` returns the preds the DG losses read
    (``depth``, ``depth_logits``, ``depth_probs`` and the previous frame's ``prev_depth`` /
    ``prev_depth_logits``), and ``loss`` returns no detection term (the depth losses are what is tested)."""

    def __init__(self, depth: torch.Tensor, prev_depth: torch.Tensor, bins: tuple[float, float, float], encoding: str) -> None:
        super().__init__()
        centres = depth_bin_centres(bins).float()  # [D]
        self._preds = {}
        for key, d in (("", depth), ("prev_", prev_depth)):
            logits = encode_logits(d, bins, encoding)
            probs = logits.softmax(2)
            self._preds[f"{key}depth_logits"] = logits
            self._preds[f"{key}depth"] = (probs * centres.view(1, 1, -1, 1, 1)).sum(2)
            if not key:
                self._preds["depth_probs"] = probs

    def forward(self, batch: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        if tuple(batch["imgs"].shape[:2]) != tuple(self._preds["depth"].shape[:2]):
            raise ValueError(f"the oracle's depth is for {tuple(self._preds['depth'].shape[:2])} views, the batch has {tuple(batch['imgs'].shape[:2])}")
        return dict(self._preds)

    def loss(self, preds: Mapping[str, Any], batch: Mapping[str, Any], depth_loss: bool = True) -> dict[str, torch.Tensor]:
        return {}


def term_config(loss_cfg: Any, term: str) -> Any:
    """A copy of the ``loss`` section with only ``term``'s loss on (its λ kept, 1 where the config has 0)
    and only its pairs (:data:`TERMS`)."""
    ov, p, spatial, temporal = TERMS[term]
    cfg = copy.deepcopy(loss_cfg)
    cfg.depth_weight = 0.0
    cfg.overlap_weight = (cfg.overlap_weight or 1.0) if ov else 0.0
    cfg.photometric_weight = (cfg.photometric_weight or 1.0) if p else 0.0
    cfg.pairs.spatial, cfg.pairs.temporal = spatial, temporal
    return cfg


@dataclass
class TruthRow:
    """One term on one set of batches: its value at the truth and each hypothesis's ratio to it."""

    term: str
    true_value: float
    ratios: dict[str, float]
    kept: float = math.nan  # at the truth: the term's fraction of pixels kept by its masks (ov_valid_frac / p_valid_frac)

    @property
    def margin(self) -> float:
        """The smallest ratio minus 1: above 0 when the truth is the strict minimum."""
        return min(self.ratios.values()) - 1.0

    @property
    def worst(self) -> str:
        return min(self.ratios, key=self.ratios.get)


def truth_batches(dataset: DetectionDataset, indices: Sequence[int], seed: int = 0) -> list[tuple[dict, torch.Tensor, torch.Tensor]]:
    """(batch of one sample, true depth [1, N, h, w], previous frame's true depth) per index; the sample's
    augmentation is drawn from ``seed`` (torch's generator, as the loader's workers do)."""
    out = []
    H, W = dataset.input_size
    for i in indices:
        torch.manual_seed(seed * 100003 + int(i))
        sample = dataset[i]
        batch = collate([sample])
        cur = true_depth_of(dataset.frames[i], sample["img_aug"].numpy(), (H, W), dataset.stride)
        prev_frame = dataset.prev_frame(i)
        prev = true_depth_of(prev_frame, sample["prev"]["img_aug"].numpy(), (H, W), dataset.stride) if prev_frame is not None else cur
        out.append((batch, torch.from_numpy(cur)[None], torch.from_numpy(prev)[None]))
    return out


def truth_table(cfg: Any, batches: Sequence[tuple[dict, torch.Tensor, torch.Tensor]], encoding: str = "interp",
                terms: Optional[Sequence[str]] = None, loss_cfg: Optional[Any] = None, seed: int = 0) -> list[TruthRow]:
    """Each term's mean over ``batches`` at the truth and its ratio on every hypothesis.

    Args:
        cfg: the run config (its ``loss`` section unless ``loss_cfg``; ``model.depth_bins``; ``data`` mean / std).
        batches: :func:`truth_batches`.
        encoding: :func:`encode_logits`'s.
        terms: names of :data:`TERMS` (default all).
    """
    loss_cfg = cfg.loss if loss_cfg is None else loss_cfg
    bins = tuple(float(b) for b in cfg.model.depth_bins)
    rows = []
    for term in terms or list(TERMS):
        tcfg = term_config(loss_cfg, term)
        fn = make_detector_loss_fn(build_dg_losses(tcfg, bins), loss_weights(tcfg), cfg.data.img_mean, cfg.data.img_std)
        key = "ov" if TERMS[term][0] else "p"
        totals: dict[str, float] = {}
        kept = 0.0
        for batch, cur, prev in batches:
            for name, h in hypotheses(cur, seed).items():
                with torch.no_grad():
                    out = fn(DepthOracle(h(cur), h(prev), bins, encoding), batch)
                totals[name] = totals.get(name, 0.0) + float(out[f"{key}_raw"])
                if name == "true":
                    kept += float(out[f"{key}_valid_frac"])
        true = totals.pop("true")
        rows.append(TruthRow(term, true / len(batches), {k: (v / true if true > 0 else math.inf) for k, v in totals.items()},
                             kept / len(batches)))
    return rows


def truth_runs(config: str, overrides: Sequence[str], domains: Sequence[str] = ("source", "target"), frames: int = 8,
               encodings: Sequence[str] = ("interp", "gaussian"), terms: Optional[Sequence[str]] = None) -> list[dict]:
    """The truth table of ``config`` (with ``overrides``) on each domain's train split, augmentation on and off,
    for each encoding: one dict per (domain, augment, encoding, term) with its value at the truth, margin,
    worst hypothesis and ratios. ``frames``: key frames with a previous frame, spread over the split."""
    cfg = load_config(config, list(overrides))
    out = []
    for domain in domains:
        for augment in (True, False):
            ds = build_dataset(cfg.data, domain, "train", train=augment, depth_stride=cfg.model.backbone.out_stride)
            usable = [i for i in range(len(ds)) if ds.prev_frame(i) is not None]
            if not usable:
                raise ValueError(f"data.{domain}: no train frame has a previous key frame (temporal pairs need scenes of >= 2 frames)")
            pick = [usable[round(k * (len(usable) - 1) / max(frames - 1, 1))] for k in range(min(frames, len(usable)))]
            batches = truth_batches(ds, sorted(set(pick)))
            for enc in encodings:
                for row in truth_table(cfg, batches, enc, terms):
                    out.append({"domain": domain, "augment": augment, "encoding": enc, "term": row.term, "true": row.true_value,
                                "margin": row.margin, "worst": row.worst, "ratios": row.ratios,
                                "kept": row.kept})
    return out
