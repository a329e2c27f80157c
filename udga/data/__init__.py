"""Readers, the synthetic multi-rig world, the dataset, augmentation and splits. Never imports models.

Entry points, imported from the module that defines them: ``formats.read_frames``,
``records.FrameRecord`` / ``CameraRecord``, ``dataset.DetectionDataset`` / ``collate``,
``formats.nuscenes_reader`` (one shared nuScenes-schema reader per dataset, its frame index cached on disk),
``build.build_dataset`` / ``build_dataloader`` / ``read_domain_frames`` / ``prepare_frame_indexes``,
``splits.make_few_label_split`` / ``save_split`` / ``load_split`` / ``resolve_few_label_split``;
the ``data`` config section is ``config.DataConfig``.

This ``__init__`` imports nothing: importing the config section (``udga.data.config``) runs it
and must stay standard-library only (docs/ARCHITECTURE.md, "Package ``__init__``").
"""
