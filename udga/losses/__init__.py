"""Self-supervised depth constraints (overlap L_ov, photometric L_p). Uses geometry and ops only.

Entry point: ``build_dg_losses(cfg.loss, depth_bins=cfg.model.depth_bins) -> DGLosses``
(see ``udga.losses.dg``). Exports are resolved lazily so that importing the config
section (``udga.losses.config``) stays cheap.
"""

from __future__ import annotations

from udga.utils.lazy import lazy_exports

_EXPORTS = {"DGLosses": "dg", "build_dg_losses": "dg", "loss_weights": "objective", "weigh_terms": "objective",
            "NoOverlapError": "pairs"}

__all__ = ["DGLosses", "build_dg_losses", "loss_weights", "weigh_terms", "NoOverlapError"]

__getattr__ = lazy_exports(__name__, _EXPORTS)
