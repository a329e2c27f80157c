"""The training loss of the engine: forward, the detector's and the DG losses' unweighted terms,
then Eq. 8 (L = λ_det L_det + λ_d L_d + λ_ov L_ov + λ_p L_p) through ``udga.losses.objective.weigh_terms``,
the one place the λ are applied. Every term keeps its own name (so each is logged and NaN-checked by
name) and the diagnostics pass through for logging.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Optional, Sequence

import torch
from torch import nn

from udga.engine.checkpoint import unwrap_model
from udga.losses.objective import weigh_terms
from udga.utils.tensors import denormalize

__all__ = ["compose_terms", "make_detector_loss_fn", "depth_entropy_frac", "grad_shares"]


def compose_terms(det_terms: Mapping[str, torch.Tensor], dg_terms: Mapping[str, torch.Tensor],
                  weights: Mapping[str, float]) -> dict[str, torch.Tensor]:
    """Eq. 8's weighted loss terms (``loss_*``, summed by the trainer) and diagnostics (other keys).

    Args:
        det_terms: the detector's unweighted loss dict (L_det terms, ``loss_depth``; non-loss keys are diagnostics).
        dg_terms: ``DGLosses`` output (unweighted ``loss_ov`` / ``loss_p`` and diagnostics).
        weights: ``udga.losses.objective.loss_weights(cfg.loss)``, the four λ.
    """
    for name in set(det_terms) & set(dg_terms):
        raise KeyError(f"loss term {name!r} is produced by both the detector and the DG losses")
    return weigh_terms({**det_terms, **dg_terms}, weights)


def make_detector_loss_fn(dg_losses: Optional[Any], weights: Mapping[str, float],
                          img_mean: Sequence[float], img_std: Sequence[float]
                          ) -> Callable[[nn.Module, dict], dict[str, Any]]:
    """``(model, batch) -> terms`` for the trainer: forward, detector loss, DG losses, Eq. 8.

    ``model`` may be a DDP wrapper (the forward goes through it; ``loss`` is the inner module's).
    ``dg_losses``: a ``DGLosses`` (None: no DG terms); ``weights``: the four λ (``loss_weights``).
    """
    depth_loss = float(weights["depth"]) > 0

    def loss_fn(model: nn.Module, batch: dict) -> dict[str, Any]:
        preds = model(batch)
        with torch.profiler.record_function("udga.det_loss"):
            det = unwrap_model(model).loss(preds, batch, depth_loss=depth_loss)
        dg: Mapping[str, torch.Tensor] = {}
        if dg_losses is not None and dg_losses.active:
            prev_images = None
            if batch.get("prev") is not None:
                prev_images = denormalize(batch["prev"]["imgs"], img_mean, img_std)
            with torch.profiler.record_function("udga.dg_losses"):
                dg = dg_losses.forward_batch(batch, preds["depth"], images=denormalize(batch["imgs"], img_mean, img_std),
                                             depth_logits=preds.get("depth_logits"), prev_images=prev_images,
                                             prev_depth=preds.get("prev_depth"), prev_depth_logits=preds.get("prev_depth_logits"),
                                             depth_scale=preds.get("depth_scale"), prev_depth_scale=preds.get("prev_depth_scale"))
        terms = compose_terms(det, dg, weights)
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
