"""Eq. 8 in one place: L = λ_det L_det + λ_d L_d + λ_ov L_ov + λ_p L_p.

Every loss returns its terms **unweighted**: the detector ``loss_heatmap``, ``loss_bbox`` (L_det) and
``loss_depth`` (L_d), ``DGLosses`` ``loss_ov`` and ``loss_p``. :func:`weigh_terms` is the only place a λ
multiplies a term; the λ come from the ``loss`` section (:func:`loss_weights`). A term whose λ is 0 is
dropped (it is then not summed, logged or NaN-checked); the modules skip computing such terms
(``build_dg_losses``, ``detector.loss(..., depth_loss=)``).
"""

from __future__ import annotations

from typing import Any, Mapping

from torch import Tensor

from udga.losses.config import LossConfig

__all__ = ["TERM_LAMBDA", "loss_weights", "weigh_terms"]

TERM_LAMBDA = {"loss_depth": "depth", "loss_ov": "overlap", "loss_p": "photometric"}  # any other loss_* term is L_det's


def loss_weights(cfg: LossConfig) -> dict[str, float]:
    """The λ of Eq. 8 from the ``loss`` section: ``{"det", "depth", "overlap", "photometric"}``."""
    return {"det": cfg.det_weight, "depth": cfg.depth_weight, "overlap": cfg.overlap_weight, "photometric": cfg.photometric_weight}


def weigh_terms(terms: Mapping[str, Any], weights: Mapping[str, float]) -> dict[str, Any]:
    """Eq. 8's weighted terms: each ``loss_*`` term of ``terms`` times its λ (``TERM_LAMBDA``; ``det`` for
    any other ``loss_*``), terms with λ = 0 dropped; every other key (a diagnostic) passes through detached.

    The trainer sums the returned ``loss_*`` terms: that sum is L of Eq. 8.
    """
    missing = {"det", "depth", "overlap", "photometric"} - set(weights)
    if missing:
        raise KeyError(f"weigh_terms: no λ for {sorted(missing)} (loss_weights(cfg.loss) gives all four)")
    out: dict[str, Any] = {}
    for name, value in terms.items():
        if not name.startswith("loss"):
            out[name] = value.detach() if isinstance(value, Tensor) else value
            continue
        lam = float(weights[TERM_LAMBDA.get(name, "det")])
        if lam > 0:
            out[name] = lam * value
    return out
