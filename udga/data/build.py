"""Config -> dataset / dataloader: the one place where the ``data`` section becomes arguments, and the one
DataLoader builder (the trainer's and the tests')."""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from udga.data.config import DataConfig, DatasetConfig
from udga.data.dataset import DetectionDataset, collate
from udga.data.formats import nuscenes_reader, read_frames
from udga.data.records import FrameRecord
from udga.utils import seed_worker

__all__ = ["build_dataset", "dataset_from_frames", "build_dataloader", "domain_config", "read_domain_frames", "reader_options",
           "prepare_frame_indexes"]


def domain_config(data_cfg: DataConfig, domain: str) -> DatasetConfig:
    """``data.source`` or ``data.target`` (an error when the target is not configured)."""
    if domain == "source":
        return data_cfg.source
    if domain == "target":
        if data_cfg.target is None:
            raise ValueError("data.target is not set, but the target domain was requested")
        return data_cfg.target
    raise ValueError(f"domain must be 'source' or 'target', got '{domain}'")


def reader_options(ds: DatasetConfig, index_cache: str = "") -> dict:
    """Reader keyword arguments of one dataset config (``index_cache``: ``data.index_cache``, nuScenes schema only)."""
    if ds.format == "waymo":
        return dict(box_component=ds.waymo_box_component, cache_dir=ds.waymo_cache_dir or None,
                    ego_z_offset=ds.ego_z_offset, frame_step=ds.waymo_frame_step)
    if ds.format == "rig_log":  # no LiDAR
        return dict(ego_z_offset=ds.ego_z_offset, cameras=list(ds.cameras) or None)
    return dict(repair_lidar=ds.repair_lidar, ego_z_offset=ds.ego_z_offset, cameras=list(ds.cameras) or None,
                index_cache=index_cache)


def prepare_frame_indexes(data_cfg: DataConfig) -> None:
    """Build (or load) the frame index of every configured nuScenes-schema domain now, which writes its cache
    entry: the engine calls this on rank 0 before a barrier, so that the other ranks load the cache."""
    for ds in (data_cfg.source, data_cfg.target):
        if ds is not None and ds.format in ("nuscenes", "lyft"):
            nuscenes_reader(ds.root, ds.version, lyft=ds.format == "lyft", **reader_options(ds, data_cfg.index_cache))


def read_domain_frames(data_cfg: DataConfig, domain: str, split: str) -> list[FrameRecord]:
    """Frame records of ``split`` (``'train'`` / ``'val'`` use the configured split names; else a name or file)."""
    ds = domain_config(data_cfg, domain)
    name = {"train": ds.train_split, "val": ds.val_split}.get(split, split)
    return read_frames(ds.format, ds.root, ds.version, name, **reader_options(ds, data_cfg.index_cache))


def build_dataset(
    data_cfg: DataConfig, domain: str, split: str, train: bool, labelled: Optional[set[str]] = None, *,
    depth_stride: int,
) -> DetectionDataset:
    """The dataset of one domain and split (augmentation only when ``train``).

    ``depth_stride``: the stride of the model's depth map, on whose cells the LiDAR depth maps are
    made (``model.backbone.out_stride``; the engine passes it, data never reads the model's config)."""
    frames = read_domain_frames(data_cfg, domain, split)
    return dataset_from_frames(data_cfg, frames, train, labelled, depth_stride=depth_stride,
                               virtual_focal=domain_config(data_cfg, domain).virtual_focal)


def dataset_from_frames(
    data_cfg: DataConfig, frames: Sequence[FrameRecord], train: bool, labelled: Optional[set[str]] = None, *,
    depth_stride: int, virtual_focal: Optional[dict[str, float]] = None,
) -> DetectionDataset:
    """The dataset of given frame records with the ``data`` section's pipeline (as :func:`build_dataset`);
    ``virtual_focal``: the domain's ``data.<domain>.virtual_focal``."""
    return DetectionDataset(
        frames, classes=data_cfg.classes, class_map=data_cfg.class_map, input_size=tuple(data_cfg.input_size),
        img_mean=data_cfg.img_mean, img_std=data_cfg.img_std, depth_stride=depth_stride,
        augment=data_cfg.augment if train else None, train=train, load_prev=data_cfg.load_prev,
        labelled=labelled, skip_missing=data_cfg.skip_missing, box_range=data_cfg.box_range,
        min_lidar_pts=data_cfg.min_lidar_pts, virtual_focal=virtual_focal, reduced_decode=data_cfg.reduced_decode,
        camera_height=data_cfg.camera_height,
    )


def build_dataloader(
    dataset: Dataset, batch_size: int, num_workers: int = 0, *, seed: int = 0, shuffle: bool = False,
    sampler: Optional[Sampler] = None, drop_last: bool = False,
    collate_fn: Optional[Callable[[Sequence[Any]], Any]] = collate, pin_memory: bool = False,
    persistent_workers: bool = False,
) -> DataLoader:
    """A DataLoader whose randomness is a function of ``seed``: its generator (``loader.generator``,
    seeded with ``seed``; it draws the shuffling order and every worker's base seed) and
    :func:`udga.utils.seed_worker` in each worker.

    Args:
        dataset: the samples; ``collate_fn`` (default :func:`collate`, the batch dict) joins them.
        sampler: e.g. the engine's resumable sampler; ``shuffle`` must then be False (the sampler orders).
        pin_memory, persistent_workers: the DataLoader options of the same names.
    """
    if sampler is not None and shuffle:
        raise ValueError("build_dataloader: shuffle=True with a sampler (the sampler decides the order)")
    gen = torch.Generator()
    gen.manual_seed(int(seed))
    return DataLoader(dataset, batch_size=batch_size, shuffle=shuffle, sampler=sampler, num_workers=num_workers,
                      collate_fn=collate_fn, generator=gen, worker_init_fn=seed_worker, drop_last=drop_last,
                      pin_memory=pin_memory, persistent_workers=persistent_workers)
