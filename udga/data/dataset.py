"""Frame records -> training/evaluation samples (the batch contract of docs/ARCHITECTURE.md).

One sample (``DetectionDataset[i]``), ``N`` cameras, input ``H x W``, stride ``s``:

- ``imgs`` float32 [N, 3, H, W]: RGB in [0, 1], normalised with ``img_mean`` / ``img_std``;
- ``intrinsics`` float32 [N, 3, 3]: K of the stored (undistorted) image;
- ``cam2ego`` float32 [N, 4, 4]: OpenCV camera -> key-frame ego frame (before BEV augmentation);
- ``img_aug`` float32 [N, 3, 3]: stored-image pixel -> network-input pixel;
- ``bev_aug`` float32 [4, 4]: key-frame ego frame -> augmented ego frame;
- ``gt_boxes`` float32 [M, 7]: (x, y, z, l, w, h, yaw) in the augmented ego frame, filtered to
  ``classes`` (via ``class_map``), ``box_range`` (augmented frame) and, when training,
  ``min_lidar_pts``; empty for frames that are not ``labelled``;
- ``gt_labels`` int64 [M]: indices into ``classes``;
- ``lidar_depth`` float32 [N, H/s, W/s]: minimum LiDAR depth per cell (m), 0 where empty
  (all 0 for datasets without readable LiDAR, e.g. Waymo);
- ``labelled`` bool: whether this frame's labels may be used (few-label splits);
- ``prev`` (only with ``load_prev``): dict of ``imgs``, ``intrinsics``, ``cam2ego`` (previous
  key frame's ego frame), ``img_aug`` (the same per-camera augmentation as the current frame),
  ``cur_from_prev`` float32 [4, 4] (previous ego -> current ego, before BEV augmentation) and
  ``valid`` bool (False at the first frame of a scene: the current frame is repeated, identity motion) and
  ``moving`` bool [N, H/s, W/s] (that frame's cells on an object that moved between the two key frames);
- ``moving`` (only with ``load_prev``) bool [N, H/s, W/s]: the current frame's depth cells whose ray hits an
  annotated object that moved since the previous key frame (:mod:`udga.data.motion`); all False on frames
  that are not ``labelled`` or have no previous frame (unknown there);
- ``meta`` dict: ``frame_id``, ``scene_id``, ``timestamp``, ``ego2global`` [4, 4] float64, ``height_scale`` (the
  vertical scale of this sample's world, 1 unless ``data.camera_height``; see :mod:`udga.data.rig_height`).

:func:`collate` stacks samples into the batch dict (``B`` leading), keeping ``gt_boxes``,
``gt_labels`` and ``meta`` as lists.
"""

from __future__ import annotations

import dataclasses
import os
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Mapping, Optional, Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from udga.data.augment import (ImageAugParams, bev_aug_matrix, decode_reduction, virtual_camera_aug, image_aug_matrix, mirror_parity,
                               sample_bev_aug, sample_image_aug, transform_boxes, valid_region, warp_image)
from udga.data.config import AugmentConfig
from udga.data.depth import lidar_depth_maps
from udga.data.formats.io import decode_image, load_image, load_lidar_points
from udga.data.motion import moving_cells, moving_objects
from udga.data.records import FrameRecord
from udga.data.rig_height import normalise_frame, scale_frame, vertical_scaling
from udga.geometry import invert_transform
from udga.utils import get_logger

__all__ = ["DetectionDataset", "collate"]

_LOG = get_logger(__name__)
_MAX_SKIP_TRIES = 16
YAW_COPY_ANGLES = (-90.0, 90.0, 180.0)  # degrees: the yaws of augment.yaw_copies (the released LyftYawAug's)
_LOGGED_EXAMPLES = 3  # skipped frames named in a log summary


def _frame_files(fr: FrameRecord) -> list[str]:
    files = [c.image_path for c in fr.cameras]
    return files + ([fr.lidar_path] if fr.lidar_path else [])


def _missing_file(fr: FrameRecord) -> Optional[tuple[str, str]]:
    """(path, 'missing') of the first file of ``fr`` that does not exist, else None."""
    for path in _frame_files(fr):
        if not os.path.isfile(path):
            return path, "missing"
    return None


def _unreadable_file(fr: FrameRecord) -> Optional[tuple[str, str]]:
    """(path, reason) of the first missing or undecodable image / LiDAR file of ``fr``, else None."""
    missing = _missing_file(fr)
    if missing is not None:
        return missing
    try:
        for cam in fr.cameras:
            load_image(cam.image_path, (cam.height, cam.width) if cam.height and cam.width else None)
        if fr.lidar_path:
            load_lidar_points(fr.lidar_path, repair=fr.lidar_repair)
    except OSError as err:
        return getattr(err, "filename", None) or _failed_path(fr, str(err)), str(err)
    return None


def _failed_path(fr: FrameRecord, message: str) -> str:
    """The file of ``fr`` named in an error message (the loaders always name it)."""
    return next((p for p in _frame_files(fr) if p in message), message)


def _skip_examples(skipped: Sequence[tuple[str, str, str]]) -> str:
    return "; ".join(f"frame {f}: {p} ({r})" for f, p, r in skipped[:_LOGGED_EXAMPLES])


def check_class_map(classes: Sequence[str], class_map: Mapping[str, str]) -> None:
    """Raise when ``class_map`` maps a raw category to a name that is not in ``classes``."""
    bad = {k: v for k, v in class_map.items() if v not in classes}
    if bad:
        key, name = next(iter(bad.items()))
        raise ValueError(
            f"data.class_map maps {key!r} to {name!r}, which is not one of data.classes {list(classes)}"
            + (f" ({len(bad)} such keys: {sorted(bad)})" if len(bad) > 1 else "")
        )


_UNMAPPED_LOGGED: set[int] = set()  # the frame sets whose left-out categories this process has reported


def log_unmapped_categories(frames: Sequence[FrameRecord], class_map: Mapping[str, str]) -> Counter:
    """Count the boxes of ``frames`` whose raw category maps to no class (left out of the task). A task that
    detects some classes leaves the others out by design, so this is one INFO line per dataset (these frames)
    and process, however many times the dataset is built."""
    unmapped = Counter(c for fr in frames for c in fr.categories if c not in class_map)
    key = hash((frozenset(fr.frame_id for fr in frames), frozenset(unmapped.items())))
    if unmapped and key not in _UNMAPPED_LOGGED:
        _UNMAPPED_LOGGED.add(key)
        scenes = len({fr.scene_id for fr in frames})
        _LOG.info("data.class_map leaves out %d boxes of %d raw categories in these %d frames of %d scenes "
                  "(not this task's classes): %s", sum(unmapped.values()), len(unmapped), len(frames), scenes,
                  dict(unmapped.most_common()))
    return unmapped


class DetectionDataset(Dataset):
    """Map-style dataset over frame records; see the module docstring for the sample dict.

    Args:
        frames: the split's frame records (previous frames are looked up among them).
        classes: unified class names in label order.
        class_map: raw category name -> unified class name (unmapped categories are dropped).
        input_size: network input (H, W).
        img_mean / img_std: RGB normalisation after scaling to [0, 1].
        depth_stride: stride s of ``lidar_depth``.
        augment: training augmentation, or None (deterministic evaluation transform).
        train: training mode (enables ``min_lidar_pts``).
        load_prev: also return the previous key frame (``prev``).
        labelled: frame ids whose labels may be used; None = all.
        skip_missing: instead of raising on frames with missing or corrupt files, drop or skip
            them; every one is logged (with the count so far in *this process*: DataLoader
            workers and ranks count separately) and listed in ``skipped`` as
            ``(frame_id, path, reason)``. Training (``train=True``): frames whose files are
            missing are dropped at construction, and a frame that fails to load later is
            replaced by the next loadable one (acceptable for SGD; the sample order shifts).
            Evaluation (``train=False``): every image and LiDAR file is decoded once at
            construction and bad frames are dropped; ``__getitem__`` never substitutes a frame
            (a later failure raises), so every evaluated frame appears exactly once.
        box_range: (xmin, ymin, zmin, xmax, ymax, zmax) for box centres, augmented ego frame.
        min_lidar_pts: training boxes with 0 <= num_lidar_pts < this are dropped.
        virtual_focal: camera channel -> network-input focal length of the evaluation's virtual camera.
        reduced_decode: decode JPEGs at 1/2, 1/4 or 1/8 of their size where the resize allows it
            (:func:`udga.data.augment.decode_reduction`; ``data.reduced_decode``) and shrink by factors of at
            least 1/2 bilinearly (``warp_image(fast=True)``): the same geometry, pixels slightly different from a
            full decode and area resize.
        camera_height: ``data.camera_height``: every frame's world scaled so that its rig's mean camera height is
            this (m), each camera raised or lowered with it (:mod:`udga.data.rig_height`); None = the records as read.
    """

    def __init__(
        self,
        frames: Sequence[FrameRecord],
        *,
        classes: Sequence[str],
        class_map: Mapping[str, str],
        input_size: tuple[int, int],
        img_mean: Sequence[float],
        img_std: Sequence[float],
        depth_stride: int,
        augment: Optional[AugmentConfig],
        train: bool,
        load_prev: bool = False,
        labelled: Optional[set[str]] = None,
        skip_missing: bool = False,
        box_range: Sequence[float] = (-51.2, -51.2, -5.0, 51.2, 51.2, 3.0),
        min_lidar_pts: int = 0,
        virtual_focal: Optional[Mapping[str, float]] = None,
        reduced_decode: bool = False,
        camera_height: Optional[float] = None,
    ) -> None:
        self.classes = list(classes)
        self.class_map = dict(class_map)
        check_class_map(self.classes, self.class_map)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        if self.input_size[0] % depth_stride or self.input_size[1] % depth_stride:
            raise ValueError(f"input_size {self.input_size} is not divisible by depth_stride {depth_stride}")
        if not self.classes:
            raise ValueError("classes must name at least one class")
        self.mean = np.asarray(img_mean, dtype=np.float32).reshape(3, 1, 1)
        self.std = np.asarray(img_std, dtype=np.float32).reshape(3, 1, 1)
        # [3, 256] float32: each 8-bit value normalised per channel, the same float32 arithmetic as on the image
        self._lut = (np.arange(256, dtype=np.float32)[None] / 255.0 - self.mean[:, :, 0]) / self.std[:, :, 0]
        self.reduced_decode = bool(reduced_decode)
        self.stride = int(depth_stride)
        self.augment = augment
        self.train = train
        self.load_prev = load_prev
        self.labelled = labelled
        self.skip_missing = skip_missing
        self.box_range = np.asarray(box_range, dtype=np.float64)
        self.min_lidar_pts = int(min_lidar_pts)
        self.virtual_focal = dict(virtual_focal or {})
        if self.virtual_focal and augment is not None:
            raise ValueError("data.<domain>.virtual_focal resamples the evaluation transform; it cannot be combined with "
                             "training augmentation (set it on the evaluated domain only)")
        self.skipped: list[tuple[str, str, str]] = []  # (frame_id, path, reason) dropped or skipped in this process
        self.camera_height = camera_height
        lo, hi = augment.height_scale if augment is not None else (1.0, 1.0)
        if not 0 < lo <= hi:
            raise ValueError(f"data.augment.height_scale must be a range (lo, hi) with 0 < lo <= hi, got {(lo, hi)}")
        self.frames = [normalise_frame(fr, camera_height) for fr in self._check_files(list(frames))]
        unknown = sorted(set(self.virtual_focal) - {"*"} - {c.name for fr in self.frames for c in fr.cameras})
        if unknown:
            raise ValueError(f"data.<domain>.virtual_focal names cameras {unknown} that no frame has")
        if not self.frames:
            raise ValueError("DetectionDataset: no frames" + (" left after skipping missing files" if self.skipped else ""))
        self._index = {fr.frame_id: i for i, fr in enumerate(self.frames)}
        log_unmapped_categories(self.frames, self.class_map)

    def _check_files(self, frames: list[FrameRecord]) -> list[FrameRecord]:
        """Frames whose files exist (evaluation with ``skip_missing``: whose files also decode)."""
        deep = self.skip_missing and not self.train
        if deep:  # decoding releases the GIL: a few threads
            with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
                problems = list(pool.map(_unreadable_file, frames))
        else:
            problems = [_missing_file(fr) for fr in frames]
        kept = []
        for fr, problem in zip(frames, problems):
            if problem is None:
                kept.append(fr)
            elif self.skip_missing:
                self.skipped.append((fr.frame_id, *problem))
            else:
                raise FileNotFoundError(f"frame {fr.frame_id}: file not found: {problem[0]} (set data.skip_missing=true to skip such frames)")
        if self.skipped:
            _LOG.warning("dropped %d of %d frames with %s files (data.skip_missing; this process), e.g. %s",
                         len(self.skipped), len(frames), "missing or unreadable" if deep else "missing",
                         _skip_examples(self.skipped))
        return kept

    @property
    def copies(self) -> int:
        """How many times each frame appears per epoch: 1 + ``augment.yaw_copies`` when training, else 1."""
        return 1 + (int(self.augment.yaw_copies) if self.train and self.augment is not None else 0)

    def __len__(self) -> int:
        return len(self.frames) * self.copies

    def __getitem__(self, idx: int) -> dict[str, Any]:
        substitute = self.skip_missing and self.train  # evaluation never replaces a frame by another
        if not 0 <= idx < len(self):
            raise IndexError(f"sample {idx} of a dataset of {len(self)}")
        copy, idx = divmod(idx, len(self.frames))  # copy > 0: a yawed copy (augment.yaw_copies)
        for attempt in range(_MAX_SKIP_TRIES if substitute else 1):
            j = (idx + attempt) % len(self.frames)
            try:
                return self._sample(j, copy)
            except OSError as err:
                fr = self.frames[j]
                if not substitute:
                    hint = ("evaluation never substitutes frames; the file changed after the check at construction"
                            if self.skip_missing else "set data.skip_missing=true to skip such frames")
                    raise type(err)(f"frame {fr.frame_id}: {err} ({hint})") from err
                self.skipped.append((fr.frame_id, getattr(err, "filename", None) or _failed_path(fr, str(err)), str(err)))
                _LOG.warning("training: frame %s failed to load, using the next frame instead (%d skipped so far in "
                             "this process, pid %d; e.g. %s): %s", fr.frame_id, len(self.skipped), os.getpid(),
                             _skip_examples(self.skipped), err)
        raise RuntimeError(f"{_MAX_SKIP_TRIES} consecutive frames from index {idx} failed to load; last: {self.skipped[-1]}")

    # ------------------------------------------------------------------ one sample
    def _sample(self, idx: int, copy: int = 0) -> dict[str, Any]:
        fr = self.frames[idx]
        rng = np.random.default_rng(int(torch.randint(0, 2**62, (1,)).item()))
        aug_cfg = self.augment if self.train else None
        height = 1.0 if aug_cfg is None or tuple(aug_cfg.height_scale) == (1.0, 1.0) else float(rng.uniform(*aug_cfg.height_scale))
        fr = fr if height == 1.0 else scale_frame(fr, height)
        params = []
        for cam in fr.cameras:
            hw = (cam.height, cam.width) if cam.height and cam.width else load_image(cam.image_path).shape[:2]
            focal = self.virtual_focal.get(cam.name, self.virtual_focal.get("*"))
            params.append((hw, sample_image_aug(rng, hw, self.input_size, aug_cfg) if focal is None
                           else virtual_camera_aug(hw, self.input_size, cam.K, focal)))
        bev_aug = sample_bev_aug(rng, aug_cfg)
        if aug_cfg is not None and aug_cfg.flip and aug_cfg.flip_mode == "mirror_consistent":
            params = [(hw, dataclasses.replace(p, flip=mirror_parity(bev_aug))) for hw, p in params]
        if copy > 0:  # the copy's ego frame is yawed first, then augmented like any frame
            bev_aug = bev_aug @ bev_aug_matrix(float(rng.choice(YAW_COPY_ANGLES)), 1.0, False, False)
        views = self._views(fr, params)
        labelled = self.labelled is None or fr.frame_id in self.labelled
        boxes, labels = self._targets(fr, bev_aug, labelled)
        depth = np.zeros((len(fr.cameras), self.input_size[0] // self.stride, self.input_size[1] // self.stride), np.float32)
        if fr.lidar_path:
            pts = load_lidar_points(fr.lidar_path, repair=fr.lidar_repair)[:, :3]  # [P, 3] LiDAR frame
            pts_ego = pts.astype(np.float64) @ fr.lidar2ego[:3, :3].T + fr.lidar2ego[:3, 3]  # [P, 3] key-frame ego
            depth = lidar_depth_maps(pts_ego, views["cam2ego"], views["intrinsics"], views["img_aug"], self.input_size, self.stride)
        out = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in views.items()}
        out.update(
            bev_aug=torch.from_numpy(bev_aug.astype(np.float32)),
            gt_boxes=torch.from_numpy(boxes.astype(np.float32)),
            gt_labels=torch.from_numpy(labels),
            lidar_depth=torch.from_numpy(depth),
            labelled=torch.tensor(labelled),
            meta={"frame_id": fr.frame_id, "scene_id": fr.scene_id, "timestamp": fr.timestamp, "ego2global": fr.ego2global.copy(),
                  "height_scale": fr.height_scale},
        )
        if self.load_prev:
            out["prev"] = self._prev(fr, params, views, labelled, height)
            out["moving"] = out["prev"].pop("cur_moving")
        return out

    def _views(self, fr: FrameRecord, params: list[tuple[tuple[int, int], ImageAugParams]],
               geometry: Optional[tuple[np.ndarray, np.ndarray]] = None) -> dict[str, np.ndarray]:
        """Images [N, 3, H, W] normalised, intrinsics [N, 3, 3], cam2ego [N, 4, 4], img_aug [N, 3, 3],
        img_valid [N, H, W] bool (pixels showing the image, not the crop / rotation padding). ``geometry``: the
        (img_aug, img_valid) of the same ``params`` when already made (the previous frame reuses the current's)."""
        H, W = self.input_size
        imgs = np.empty((len(fr.cameras), 3, H, W), dtype=np.float32)
        for n, (cam, (hw, p)) in enumerate(zip(fr.cameras, params)):
            known = bool(cam.height and cam.width)
            plain = cam.distortion is None and cam.prewarp is None
            r = decode_reduction(hw, p) if self.reduced_decode and known and plain else 1
            img = decode_image(cam.image_path, hw if known else None, cam.K, cam.distortion, reduce=r)  # BGR
            if r == 1 and tuple(img.shape[:2]) != tuple(hw):
                raise ValueError(f"image {cam.image_path}: size {img.shape[:2]} differs from {hw}")
            if cam.prewarp is not None:  # the stored image -> the record's camera (udga.data.rig_height)
                img = _prewarp(img, cam.prewarp)
            warped = warp_image(img, self.input_size, p, hw if r > 1 else None, fast=self.reduced_decode)  # BGR uint8
            for c in range(3):  # RGB channel c, normalised: (v / 255 - mean) / std through a table of the 256 values
                imgs[n, c] = self._lut[c][warped[..., 2 - c]]
        if geometry is None:
            geometry = (np.stack([image_aug_matrix(hw, self.input_size, p) for hw, p in params]).astype(np.float32),
                        np.stack([self._valid(cam, hw, p) for cam, (hw, p) in zip(fr.cameras, params)]))
        return {
            "imgs": imgs,
            "intrinsics": np.stack([cam.K for cam in fr.cameras]).astype(np.float32),
            "cam2ego": np.stack([cam.cam2ego for cam in fr.cameras]).astype(np.float32),
            "img_aug": geometry[0],
            "img_valid": geometry[1],
        }

    def _valid(self, cam, hw: tuple[int, int], p: ImageAugParams) -> np.ndarray:
        """bool [H, W]: input pixels that show the stored image (neither crop / rotation nor prewarp padding)."""
        valid = valid_region(hw, self.input_size, p)
        if cam.prewarp is None:
            return valid
        shown = _prewarp(np.ones(hw, np.float32), cam.prewarp)
        return valid & (warp_image(shown, self.input_size, p) > 1 - 1e-3)

    def _targets(self, fr: FrameRecord, bev_aug: np.ndarray, labelled: bool) -> tuple[np.ndarray, np.ndarray]:
        if not labelled or fr.num_boxes == 0:
            return np.zeros((0, 7)), np.zeros(0, dtype=np.int64)
        names = [self.class_map.get(c) for c in fr.categories]
        labels = np.array([self.classes.index(n) if n in self.classes else -1 for n in names], dtype=np.int64)
        keep = labels >= 0
        if self.train and self.min_lidar_pts > 0:
            keep &= ~((fr.num_lidar_pts >= 0) & (fr.num_lidar_pts < self.min_lidar_pts))
        boxes = transform_boxes(fr.boxes[keep], bev_aug)
        lo, hi = self.box_range[:3], self.box_range[3:]
        inside = np.all((boxes[:, :3] >= lo) & (boxes[:, :3] <= hi), axis=1)
        return boxes[inside], labels[keep][inside]

    def prev_frame(self, idx: int) -> Optional[FrameRecord]:
        """The previous key frame of frame ``idx`` when it is in this dataset, of the same scene and
        camera count (the temporal pairs' partner), else None."""
        fr = self.frames[idx]
        j = self._index.get(fr.prev_id) if fr.prev_id else None
        prev = self.frames[j] if j is not None else None
        return prev if prev is not None and prev.scene_id == fr.scene_id and len(prev.cameras) == len(fr.cameras) else None

    def _prev(self, fr: FrameRecord, params, cur_views: dict[str, np.ndarray], labelled: bool,
              height: float = 1.0) -> dict[str, torch.Tensor]:
        """The previous key frame's views with the current one's image augmentation (and its vertical scale
        ``height``, ``augment.height_scale``), ``cur_from_prev``, ``valid``,
        and the moving-object cells of both frames (``moving``, and ``cur_moving`` for the current frame): known
        on labelled frames only, all False elsewhere (see :mod:`udga.data.motion`)."""
        prev = self.prev_frame(self._index[fr.frame_id])
        valid = prev is not None
        if valid and height != 1.0:
            prev = scale_frame(prev, height)
        if valid:
            views = self._views(prev, params, (cur_views["img_aug"], cur_views["img_valid"]))
            motion = invert_transform(fr.ego2global) @ prev.ego2global  # previous ego -> current ego
            if fr.height_scale != 1.0 or prev.height_scale != 1.0:  # between the two frames' scaled worlds
                motion = vertical_scaling(fr.height_scale) @ motion @ vertical_scaling(1.0 / prev.height_scale)
        else:
            views, motion = cur_views, np.eye(4)
        out = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in views.items()}
        out["cur_from_prev"] = torch.from_numpy(motion.astype(np.float32))
        out["valid"] = torch.tensor(valid)
        cur_mov, prev_mov = self._moving(fr, prev, cur_views, views) if valid and labelled else (None, None)
        cells = (len(fr.cameras), self.input_size[0] // self.stride, self.input_size[1] // self.stride)
        out["cur_moving"] = torch.from_numpy(cur_mov if cur_mov is not None else np.zeros(cells, dtype=bool))
        out["moving"] = torch.from_numpy(prev_mov if prev_mov is not None else np.zeros(cells, dtype=bool))
        return out

    def _moving(self, fr: FrameRecord, prev: FrameRecord, cur_views: dict[str, np.ndarray],
                prev_views: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """[N, h, w] bool per frame: depth cells whose ray hits an object that moved between the two key frames."""
        cur_m, prev_m = moving_objects(fr, prev)
        return tuple(moving_cells(r.boxes, m, v["intrinsics"], v["cam2ego"], v["img_aug"], self.input_size, self.stride)
                     for r, m, v in ((fr, cur_m, cur_views), (prev, prev_m, prev_views)))


def _prewarp(img: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``img`` [h, w(, 3)] through the homography ``H`` [3, 3] (same size and dtype; outside the image: 0)."""
    h, w = img.shape[:2]
    return cv2.warpPerspective(img, np.asarray(H, np.float64), (w, h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def collate(samples: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Samples -> batch dict: tensors stacked to [B, ...]; ``gt_boxes``, ``gt_labels``, ``meta`` as lists."""
    if not samples:
        raise ValueError("collate: empty list of samples")
    batch: dict[str, Any] = {}
    for key in ("imgs", "intrinsics", "cam2ego", "img_aug", "img_valid", "bev_aug", "lidar_depth", "labelled"):
        batch[key] = torch.stack([s[key] for s in samples])
    batch["gt_boxes"] = [s["gt_boxes"] for s in samples]
    batch["gt_labels"] = [s["gt_labels"] for s in samples]
    batch["meta"] = [s["meta"] for s in samples]
    if "moving" in samples[0]:
        batch["moving"] = torch.stack([s["moving"] for s in samples])
    if "prev" in samples[0]:
        batch["prev"] = {k: torch.stack([s["prev"][k] for s in samples]) for k in samples[0]["prev"]}
    return batch
