"""Readers, the synthetic multi-rig world, the dataset, augmentation and splits. Never imports models.

Entry points, imported from the module that defines them: ``formats.read_frames``,
``records.FrameRecord`` / ``CameraRecord``, ``dataset.DetectionDataset`` / ``collate``,
``build.build_dataset`` / ``build_dataloader`` / ``read_domain_frames``,
``splits.make_few_label_split`` / ``save_split`` / ``load_split`` / ``resolve_few_label_split``;
the ``data`` config section is ``config.DataConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.data.config``) runs it
and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
