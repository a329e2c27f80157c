"""The training loop, checkpoints, distributed setup and run logging: where everything meets.

The root config is ``udga.engine.schema.Config`` (``load_config``, ``config_from_dict``). This
``__init__`` imports nothing: importing ``udga.engine.schema`` or the engine's config section
(``udga.engine.config``) runs it and must stay standard-library only (docs/ARCHITECTURE.md,
"Package ``__init__``").
"""
