"""The BEVDepth-style detector: backbone, camera-aware DepthNet, lift-splat, BEV encoder, CenterPoint head.

Entry point: ``build_detector(cfg.model, cfg.data.input_size)``. Imported lazily so that loading the config
section (``udga.models.config``) does not import torchvision.
"""

from __future__ import annotations

from udga.utils.lazy import lazy_exports

_EXPORTS = {"build_detector": "build", "BEVDepthDetector": "detector"}

__all__ = ["build_detector", "BEVDepthDetector"]

__getattr__ = lazy_exports(__name__, _EXPORTS)
