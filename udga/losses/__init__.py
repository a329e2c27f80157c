"""Self-supervised depth constraints (overlap L_ov, photometric L_p). Uses geometry and ops only.

Entry points, imported from the module that defines them:
``dg.build_dg_losses(cfg.loss, depth_bins=cfg.model.depth_bins) -> dg.DGLosses``,
``objective.loss_weights`` / ``weigh_terms`` (Eq. 8), ``pairs.NoOverlapError``; the ``loss``
config section is ``config.LossConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.losses.config``) runs it
and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
