"""Label-efficient domain adaptation: parameter-efficient modules injected into any nn.Module.

Method folder in the way of peft's tuners: ``config.py`` (the ``adapters`` config section),
``layer.py`` (the LEDA bottleneck adapter and its wrapper ``AdapterLayer``), ``ssf.py`` (SSF
baseline), ``wrapper.py`` (the ``base_layer`` holder), ``inject.py`` (targeting and injection),
``freeze.py`` (trainability, frozen BatchNorm, counts), ``checkpoint.py`` (adapter-only
checkpoints, merging), ``recal.py`` (label-free BatchNorm recalibration), ``report.py``
(per-location parameter table). Never imports the detector: locations are module-name prefixes.

Public names are imported from the module that defines them (``from udga.adapters.freeze import
setup_adaptation``). This ``__init__`` imports nothing: importing the config section
(``udga.adapters.config``) runs it and must stay standard-library only (docs/ARCHITECTURE.md,
"Package ``__init__``").
"""
