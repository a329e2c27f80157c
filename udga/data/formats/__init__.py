"""Dataset readers: every one returns a list of :class:`udga.data.records.FrameRecord`.

``read_frames(fmt, root, version, split, **options)`` dispatches on the format name:

- ``nuscenes``: :class:`NuScenesSchemaReader` (nuScenes and the synthetic world);
- ``lyft``: the same reader with ``lyft=True``;

  one reader per dataset and options (:func:`nuscenes_reader`), shared by every split read in this process
  (train, val, a few-label split) while its tables are unchanged;
- ``waymo``: :class:`WaymoV2Reader` (``version`` is the split folder, e.g. ``training``;
  ``split`` an optional segment-list file);
- ``rig_log``: :class:`RigLogReader` (a fixed camera rig and a frame table under ``root``;
  ``version`` is not used; ``split`` a key of ``splits.yaml`` or a log-list file).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from udga.data.formats.index_cache import table_key
from udga.data.formats.nuscenes import REQUIRED_TABLES, NuScenesSchemaReader, find_table_dir, official_splits
from udga.data.formats.nuscenes_index import INDEX_FORMAT
from udga.data.formats.rig_log import RigLogReader
from udga.data.formats.waymo import WaymoV2Reader
from udga.data.records import FrameRecord

__all__ = ["FORMATS", "read_frames", "nuscenes_reader", "NuScenesSchemaReader", "RigLogReader", "official_splits",
           "estimate_ground_offset"]

FORMATS = ("nuscenes", "lyft", "waymo", "rig_log")
_SHARED_READERS = 4  # nuScenes-schema readers kept per process (a run reads two domains)
_readers: "OrderedDict[tuple, NuScenesSchemaReader]" = OrderedDict()


def nuscenes_reader(root: str, version: str, lyft: bool = False, **options: Any) -> NuScenesSchemaReader:
    """The process's :class:`NuScenesSchemaReader` of ``root`` / ``version`` with ``options``: built once and shared
    by every later call with the same arguments while the table files keep their sizes and modification times
    (a changed table gives a new reader); the last few are kept."""
    table_dir, _ = find_table_dir(root, version, lyft)
    opts = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in options.items()))
    stats = table_key(table_dir, REQUIRED_TABLES, INDEX_FORMAT)
    key = (str(Path(root).resolve()), version, lyft, opts, repr(stats))
    reader = _readers.get(key)
    if reader is None:
        reader = NuScenesSchemaReader(root, version, lyft=lyft, **options)
        _readers[key] = reader
        while len(_readers) > _SHARED_READERS:
            _readers.popitem(last=False)
    _readers.move_to_end(key)
    return reader


def read_frames(fmt: str, root: str, version: str, split: Optional[str], **options: Any) -> list[FrameRecord]:
    """Frame records of one split of one dataset.

    Args:
        fmt: one of :data:`FORMATS`.
        root: dataset root folder.
        version: nuScenes-schema table folder (``v1.0-trainval``), or Waymo split folder (not used by ``rig_log``).
        split: split name / scene-list file (nuScenes schema); for Waymo a segment-list file, the
            name of a split folder under ``root`` (``training``, ``validation``, ``testing``: all its
            segments, read from that folder instead of ``version``; ``testing*`` has no labels, its
            frames have no boxes), or None for all segments of ``version``; for ``rig_log`` a key
            of ``splits.yaml``, a log-list file, or None for all logs.
        options: reader keyword arguments (``repair_lidar``, ``ego_z_offset``, ``cameras``,
            ``require_labels``, ``index_cache``, ...; Waymo: ``box_component``, ``cache_dir``, ``frame_step``,
            ``require_labels``; rig_log: ``ego_z_offset``, ``cameras``).
    """
    if fmt in ("nuscenes", "lyft"):
        return nuscenes_reader(root, version, lyft=fmt == "lyft", **options).frames(split)
    if fmt == "waymo":
        if split is not None and "/" not in split and (Path(root) / split).is_dir():
            version, split = split, None  # train_split: training, val_split: validation
        return WaymoV2Reader(root, version, **options).frames(split)
    if fmt == "rig_log":
        return RigLogReader(root, **options).frames(split)
    raise ValueError(f"unknown dataset format '{fmt}'; available: {list(FORMATS)}")


def estimate_ground_offset(frames: Sequence[FrameRecord], categories: Optional[Sequence[str]] = None) -> float:
    """Ego-z offset that puts the median box bottom on z = 0 (a check for ``ego_z_offset``).

    Args:
        frames: records read with ``ego_z_offset=0``.
        categories: raw category names to use (default: all boxes).
    Returns:
        metres to add to ego z so that the median of ``z - h / 2`` over the boxes is 0.
    """
    bottoms = []
    for fr in frames:
        keep = np.ones(fr.num_boxes, dtype=bool) if categories is None else np.isin(fr.categories, list(categories))
        bottoms.append(fr.boxes[keep, 2] - fr.boxes[keep, 5] / 2)
    allb = np.concatenate(bottoms) if bottoms else np.zeros(0)
    if allb.size == 0:
        raise ValueError("estimate_ground_offset: no boxes in the given frames/categories")
    return float(-np.median(allb))
