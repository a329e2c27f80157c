"""The detectors: BEVDepth-style (backbone, camera-aware DepthNet, lift-splat, BEV encoder, CenterPoint head;
``detector.py``) and BEVFormer-style (``model.detector: bevformer``: BEV queries, temporal self-attention, spatial
cross-attention, DETR decoder, Hungarian set loss; ``bevformer.py``).

Entry point: ``udga.models.build.build_detector(cfg.model, cfg.data.input_size)`` (a
``udga.models.detector.BEVDepthDetector`` or a ``udga.models.bevformer.BEVFormerDetector``); the ``model``
config section is ``config.ModelConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.models.config``) runs it
and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
