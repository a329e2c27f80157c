"""The BEVDepth-style detector: backbone, camera-aware DepthNet, lift-splat, BEV encoder, CenterPoint head.

Entry point: ``udga.models.build.build_detector(cfg.model, cfg.data.input_size)`` (a
``udga.models.detector.BEVDepthDetector``); the ``model`` config section is ``config.ModelConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.models.config``) runs it
and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
