"""The total objective of Eq. 8: L = λ_det L_det + λ_d L_d + λ_ov L_ov + λ_p L_p.

The detector's ``loss(preds, batch)`` gives the detection terms (``loss_heatmap``,
``loss_bbox``, ..., labelled samples only) and the LiDAR depth term ``loss_depth``, which
the detector already multiplies by its ``depth_loss_weight``: the engine builds the detector
with that weight set to λ_d = ``loss.depth_weight`` (see ``udga.engine.run.build_model``),
so λ_d is applied exactly once. ``udga.losses.DGLosses`` gives ``loss_ov`` and ``loss_p``
already multiplied by their λ, plus diagnostics. The engine multiplies the detection terms
by λ_det, keeps every term under its own name (so each is logged and NaN-checked by name)
and passes the diagnostics through for logging.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Optional, Sequence

import torch
from torch import nn

from udga.engine.checkpoint import unwrap_model

__all__ = ["compose_terms", "make_detector_loss_fn", "denormalize", "depth_entropy_frac", "grad_shares"]

DEPTH_TERM = "loss_depth"


def compose_terms(det_terms: Mapping[str, torch.Tensor], dg_terms: Mapping[str, torch.Tensor],
                  det_weight: float) -> dict[str, torch.Tensor]:
    """Weighted loss terms (``loss_*``, summed by the trainer) and diagnostics (other keys).

    Args:
        det_terms: the detector's loss dict; ``loss_depth`` is kept as it is (already λ_d
            weighted), every other ``loss_*`` term is multiplied by ``det_weight`` (λ_det) and
            dropped when it is 0; non-loss keys are diagnostics.
        dg_terms: ``DGLosses`` output (its ``loss_*`` terms are already weighted).
    """
    out: dict[str, torch.Tensor] = {}
    for name, value in det_terms.items():
        if not name.startswith("loss"):
            out[name] = value.detach() if isinstance(value, torch.Tensor) else torch.as_tensor(value)
        elif name == DEPTH_TERM:
            out[name] = value
        elif det_weight > 0:
            out[name] = det_weight * value
    for name, value in dg_terms.items():
        if name in out:
            raise KeyError(f"loss term {name!r} is produced by both the detector and the DG losses")
        out[name] = value if name.startswith("loss") else value.detach()
    return out


def denormalize(imgs: torch.Tensor, mean: Sequence[float], std: Sequence[float]) -> torch.Tensor:
    """Network-input images ``[B, N, 3, H, W]`` back to RGB in [0, 1]."""
    m = imgs.new_tensor(list(mean)).view(1, 1, 3, 1, 1)
    s = imgs.new_tensor(list(std)).view(1, 1, 3, 1, 1)
    return (imgs * s + m).clamp(0.0, 1.0)


def make_detector_loss_fn(dg_losses: Optional[Callable[..., Mapping[str, torch.Tensor]]], det_weight: float,
                          img_mean: Sequence[float], img_std: Sequence[float]
                          ) -> Callable[[nn.Module, dict], dict[str, Any]]:
    """``(model, batch) -> terms`` for the trainer: forward, detector loss, DG losses, Eq. 8 weights.

    ``model`` may be a DDP wrapper (the forward goes through it; ``loss`` is the inner module's).
    """
    def loss_fn(model: nn.Module, batch: dict) -> dict[str, Any]:
        preds = model(batch)
        with torch.profiler.record_function("udga.det_loss"):
            det = unwrap_model(model).loss(preds, batch)
        dg: Mapping[str, torch.Tensor] = {}
        if dg_losses is not None and getattr(dg_losses, "active", True):
            prev = batch.get("prev")
            if prev is not None:
                prev = {**prev, "images": denormalize(prev["imgs"], img_mean, img_std), "image_valid": prev.get("img_valid")}
                if "prev_depth" in preds:
                    prev["depth"] = preds["prev_depth"]
            with torch.profiler.record_function("udga.dg_losses"):
                dg = dg_losses(preds["depth"], batch["intrinsics"], batch["cam2ego"], batch["img_aug"], batch["bev_aug"],
                               images=denormalize(batch["imgs"], img_mean, img_std), depth_logits=preds.get("depth_logits"),
                               prev=prev, labelled=batch.get("labelled"), input_hw=tuple(batch["imgs"].shape[-2:]),
                               image_valid=batch.get("img_valid"))
        terms = compose_terms(det, dg, det_weight)
        if "depth_probs" in preds:
            terms["depth_entropy_frac"] = depth_entropy_frac(preds["depth_probs"].detach())
        return terms
    return loss_fn


def depth_entropy_frac(probs: torch.Tensor) -> torch.Tensor:
    """Mean entropy of depth distributions [..., D, h, w] (bins on dim -3) as a share of uniform, log D:
    1 means no depth was learned at all (a diagnostic, no gradient)."""
    p = probs.float().clamp(min=1e-12)
    return (-(p * p.log()).sum(-3)).mean() / math.log(probs.shape[-3])


GRAD_SHARE_GROUPS = {"loss_depth": "d", "loss_ov": "ov", "loss_p": "p"}  # any other loss_* term is detection ("det")


def grad_shares(terms: Mapping[str, torch.Tensor], module: nn.Module) -> dict[str, float]:
    """``grad_share_<group>`` and ``grad_norm_<group>``: the gradient norm of each loss group (det, d, ov, p)
    on ``module``'s trainable parameters, and its share of their sum (one extra backward per group)."""
    params = [p for p in module.parameters() if p.requires_grad]
    groups: dict[str, torch.Tensor] = {}
    for name, value in terms.items():
        key = GRAD_SHARE_GROUPS.get(name, "det")
        groups[key] = groups[key] + value if key in groups else value
    norms = {}
    for key, value in groups.items():
        if not value.requires_grad:
            continue
        grads = torch.autograd.grad(value, params, retain_graph=True, allow_unused=True)
        norms[key] = float(torch.sqrt(sum((g.float() ** 2).sum() for g in grads if g is not None) + 0.0))
    total = sum(norms.values())
    out = {f"grad_norm_{k}": v for k, v in norms.items()}
    out.update({f"grad_share_{k}": (v / total if total > 0 else 0.0) for k, v in norms.items()})
    return out
