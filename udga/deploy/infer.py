"""Inference on a team's own rig logs (``tools/infer.py``): a checkpoint (whole model, base + adapter,
or base + an adapter bank) over one or more ``rig_log`` roots; no labels, LiDAR or info files.

Per root, in ``<out_dir>/<root name>/``:

- ``detections.jsonl``: one line per frame (log, then time order) with its boxes of score >= ``score_threshold``,
  ``{"frame", "log", "timestamp", "model", "boxes": [[x, y, z, l, w, h, yaw], ...], "scores", "labels",
  "classes"}``; boxes in the ego
  frame of ``rig.yaml`` (as ``labels.jsonl``: before ``ego_z_offset``), metres and radians;
  ``model`` is ``checkpoint``, ``base`` or the bank entry used;
- ``results_nusc.json`` when logs have ego poses: the nuScenes detection results (global frame) of
  their frames (:func:`udga.evaluation.results_io.export_results`);
- ``pictures/<frame>_{multiview,bev}.png`` (``pictures``) and ``videos/<log>.mp4`` (``video``:
  multi-view predictions beside the BEV plot, OpenCV's ``mp4v``).

The frames go through the evaluation path: :func:`udga.data.build.dataset_from_frames` with
``train=False`` (no augmentation) and ``model.predict`` (key-frame ego frame), exactly as
``tools/eval.py`` sees them. ``<out_dir>/infer.json`` lists what was written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Subset

from udga.data.build import build_dataloader, dataset_from_frames, reader_options
from udga.data.config import DatasetConfig
from udga.data.dataset import DetectionDataset, collate
from udga.data.formats.rig_log import RigLogReader
from udga.deploy.infer_onnx import DETECTIONS_FILE, RESULTS_FILE, SUMMARY_FILE, out_names
from udga.drawing.frame import sample_pictures, side_by_side
from udga.engine.build import check_consistency
from udga.engine.distributed import resolve_device
from udga.engine.evaluate import ModelSet, predictions_to_frames
from udga.engine.schema import load_config
from udga.engine.trainer import move_to_device
from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.results_io import export_results
from udga.utils import get_logger
from udga.utils.files import write_json

logger = get_logger(__name__)

__all__ = ["infer", "InferSummary", "DETECTIONS_FILE", "RESULTS_FILE", "SUMMARY_FILE"]



@dataclass
class InferSummary:
    """What :func:`infer` did: counts, time, where the outputs went and which model ran how many frames."""

    frames: int = 0
    boxes: int = 0
    seconds: float = 0.0
    out_dir: Path = Path(".")
    files: list[Path] = field(default_factory=list)
    models: dict[str, int] = field(default_factory=dict)  # model name -> frames

    def line(self) -> str:
        """The one summary line of ``tools/infer.py``: counts, models, and per kind of output where it went."""
        used = ", ".join(f"{k} {v}" for k, v in sorted(self.models.items()))
        kinds: dict[str, int] = {}
        for f in self.files:  # <out>/<root>/<file> or <out>/<root>/<folder>/<file>
            rel = Path(f).relative_to(self.out_dir).parts
            key = rel[1] if len(rel) == 2 else f"{rel[1]}/"
            kinds[key] = kinds.get(key, 0) + 1
        roots = sorted({Path(f).relative_to(self.out_dir).parts[0] for f in self.files})
        where = ", ".join(f"{k} ({v})" if k.endswith("/") else k for k, v in kinds.items())
        return (f"{self.frames} frames, {self.boxes} boxes in {self.seconds:.1f} s ({used}); wrote {where} "
                f"under {self.out_dir}/{'{' + ','.join(roots) + '}' if len(roots) > 1 else roots[0]} "
                f"(listed in {self.out_dir / SUMMARY_FILE})")


def _runs(names: Sequence[str]) -> list[tuple[str, list[int]]]:
    """Consecutive indices with the same model name: [(name, indices)], in order."""
    out: list[tuple[str, list[int]]] = []
    for i, name in enumerate(names):
        if out and out[-1][0] == name:
            out[-1][1].append(i)
        else:
            out.append((name, [i]))
    return out


class _RootWriter:
    """The outputs of one root: the detection lines, the posed frames' boxes, pictures and one video per log."""

    def __init__(self, out: Path, reader: RigLogReader, classes: Sequence[str], pictures: bool, video: bool,
                 fps: float, score_threshold: float) -> None:
        self.out, self.classes, self.pictures, self.video, self.fps = out, list(classes), pictures, video, fps
        self.threshold = float(score_threshold)
        self.z_offset = reader.ego_z_offset  # record ego (z = 0 on the road) -> rig.yaml's ego frame
        self.posed = set(reader.posed_logs())
        out.mkdir(parents=True, exist_ok=True)
        self.files: list[Path] = [out / DETECTIONS_FILE]
        self._lines = open(out / DETECTIONS_FILE, "w", encoding="utf-8")
        self.results: dict[str, FrameBoxes] = {}
        self.poses: dict[str, np.ndarray] = {}
        self._writer: Optional[cv2.VideoWriter] = None
        self._log: Optional[str] = None
        self._size: tuple[int, int] = (0, 0)

    def keep(self, det: dict) -> torch.Tensor:
        """bool [M]: the boxes of ``det`` with a score >= the threshold (lines, pictures, video)."""
        return det["scores"].reshape(-1) >= self.threshold

    def add(self, det: dict, meta: dict, model_name: str, frame_boxes: FrameBoxes,
            images: Optional[dict[str, np.ndarray]]) -> int:
        """Write one frame (``det``: ``model.predict``'s sample, key-frame ego frame; ``frame_boxes``: all of
        them, for the results file); returns the box count of its line."""
        keep = self.keep(det)
        boxes = det["boxes"][keep].detach().double().cpu().numpy().reshape(-1, 7)
        boxes[:, 2] -= self.z_offset
        labels = det["labels"][keep].detach().cpu().numpy().astype(int).reshape(-1).tolist()
        line = {"frame": meta["frame_id"], "log": meta["scene_id"], "timestamp": int(meta["timestamp"]),
                "model": model_name, "boxes": boxes.tolist(),
                "scores": det["scores"][keep].detach().double().cpu().numpy().reshape(-1).tolist(),
                "labels": labels, "classes": [self.classes[k] for k in labels]}
        self._lines.write(json.dumps(line) + "\n")
        if meta["scene_id"] in self.posed:
            self.results[meta["frame_id"]] = frame_boxes
            self.poses[meta["frame_id"]] = np.asarray(meta["ego2global"], dtype=np.float64)
        if images is not None:
            self._draw(meta, images)
        return len(labels)

    def _draw(self, meta: dict, images: dict[str, np.ndarray]) -> None:
        if self.pictures:
            for name, img in images.items():
                path = self.out / "pictures" / f"{meta['frame_id']}_{name}.png"
                path.parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(path), img[..., ::-1])
                self.files.append(path)
        if self.video:
            frame = side_by_side(images["multiview"], images["bev"])
            if meta["scene_id"] != self._log:
                self._open_video(meta["scene_id"], frame.shape[1], frame.shape[0])
            if (frame.shape[1], frame.shape[0]) != self._size:
                frame = cv2.resize(frame, self._size, interpolation=cv2.INTER_AREA)
            self._writer.write(np.ascontiguousarray(frame[..., ::-1]))

    def _open_video(self, log: str, width: int, height: int) -> None:
        self._close_video()
        path = self.out / "videos" / f"{log}.mp4"
        path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (width, height))
        if not self._writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write the video {path} (codec mp4v)")
        self._log, self._size = log, (width, height)
        self.files.append(path)

    def _close_video(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def close(self) -> None:
        """Flush the lines, finish the video and write the results file of the posed frames."""
        self._lines.close()
        self._close_video()
        if self.results:
            self.files.append(self.out / RESULTS_FILE)
            export_results(self.results, self.poses, self.out / RESULTS_FILE)
        elif self.posed:
            logger.info("%s: no posed frames predicted, no %s", self.out, RESULTS_FILE)
        else:
            logger.info("%s: the logs have no ego poses, so no nuScenes results file (global frame) is written",
                        self.out)


def _root_dataset(cfg: Any, root: str, split: Optional[str]) -> tuple[RigLogReader, DetectionDataset]:
    """The reader of a rig_log root and its frames (``split``: a key of ``splits.yaml``; None: every log)
    through the evaluation pipeline of ``cfg.data`` (with the target domain's ``virtual_focal``, if any)."""
    if not Path(root).is_dir():
        raise NotADirectoryError(f"rig log root not found: {root}")
    focal = dict(cfg.data.target.virtual_focal) if cfg.data.target is not None else {}
    ds_cfg = DatasetConfig(format="rig_log", root=str(root), virtual_focal=focal)  # every camera of rig.yaml, in order
    reader = RigLogReader(str(root), **reader_options(ds_cfg))
    frames = reader.frames(split)
    data_cfg = dataclasses.replace(cfg.data, target=ds_cfg)
    return reader, dataset_from_frames(data_cfg, frames, train=False, depth_stride=cfg.model.backbone.out_stride,
                                       virtual_focal=focal)


@torch.no_grad()
def _predict_root(models: ModelSet, dataset: DetectionDataset, names: Sequence[str], writer: _RootWriter,
                  bar: Any, draw: bool) -> dict[str, int]:
    """Run each frame of ``dataset`` through its model (``names``), in order; returns boxes and frames per model."""
    cfg = models.cfg
    counts: dict[str, int] = {"boxes": 0}
    cams = [c.name for c in dataset.frames[0].cameras]
    for name, idx in _runs(names):
        model = models.get(name)
        loader = build_dataloader(Subset(dataset, idx), cfg.data.batch_size, cfg.data.num_workers, collate_fn=collate)
        for batch in loader:
            batch = move_to_device(batch, models.device)
            dets = model.predict(batch, model(batch))
            frames = predictions_to_frames(dets, batch, cfg.data.classes)
            for b, det in enumerate(dets):
                meta = batch["meta"][b]
                images = None
                if draw:
                    boxes = det["boxes"][writer.keep(det)].detach().float().cpu().numpy()
                    images = sample_pictures(batch, boxes, cfg.data.img_mean, cfg.data.img_std, cfg.model.bev_range, b, cams,
                                             writer.threshold)  # the legends name the score cut
                counts["boxes"] += writer.add(det, meta, name, frames[meta["frame_id"]], images)
                counts[name] = counts.get(name, 0) + 1
                bar.update(1)
    return counts


def infer(config: str, roots: Sequence[str], out_dir: str | os.PathLike, checkpoint: Optional[str] = None,
          overrides: Sequence[str] = (), base: Optional[str] = None, bank: Optional[str] = None,
          split: Optional[str] = None, pictures: bool = False, video: bool = False, strict: bool = False,
          ignore_base_mismatch: bool = False, fps: float = 2.0, score_threshold: float = 0.0,
          progress: bool = True) -> InferSummary:
    """``tools/infer.py``: predict every frame of each rig_log root (module docstring for the outputs).

    Args:
        config: the run's YAML config (the model is built for its ``data.input_size``); ``overrides`` dotted.
        roots: rig_log roots (``rig.yaml`` + ``frames.jsonl``), each written to ``<out_dir>/<its folder name>``.
        checkpoint, base, bank: see :class:`ModelSet`. ``strict``: an unknown rig is an error, not the base.
        split: a ``splits.yaml`` key of every root (None: all logs). ``fps``: the videos' frame rate.
        score_threshold: boxes below it are left out of the lines, pictures and videos (not of the
            results file, which keeps what the evaluation scores).
        progress: a tqdm bar on stderr.
    """
    from tqdm import tqdm

    start = time.perf_counter()
    cfg = load_config(config, overrides)
    check_consistency(cfg, training=False)
    models = ModelSet(cfg, resolve_device(cfg.train.device), checkpoint, base, bank, ignore_base_mismatch)
    sets = [(root, *_root_dataset(cfg, root, split)) for root in roots]  # every root checked before any work ...
    routes = [models.routes(ds.frames, str(root), strict) for root, _, ds in sets]  # ... and routed (strict)
    out, summary = Path(out_dir), InferSummary(out_dir=Path(out_dir))
    record: dict[str, Any] = {"config": str(config), "checkpoint": checkpoint, "base": base, "bank": bank, "roots": {}}
    bar = tqdm(total=sum(len(ds) for _, _, ds in sets), desc="infer", unit="frame", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    for (root, reader, dataset), names, name in zip(sets, routes, out_names(roots)):
        writer = _RootWriter(out / name, reader, cfg.data.classes, pictures, video, fps, score_threshold)
        try:
            counts = _predict_root(models, dataset, names, writer, bar, pictures or video)
        finally:
            writer.close()
        boxes = counts.pop("boxes")
        summary.frames, summary.boxes = summary.frames + len(dataset), summary.boxes + boxes
        for k, v in counts.items():
            summary.models[k] = summary.models.get(k, 0) + v
        summary.files.extend(writer.files)
        record["roots"][str(root)] = {"out": str(out / name), "frames": len(dataset), "boxes": boxes, "models": counts,
                                      "ego_z_offset": writer.z_offset, "files": [str(f) for f in writer.files]}
    bar.close()
    summary.seconds = time.perf_counter() - start
    write_json({**record, "frames": summary.frames, "boxes": summary.boxes, "seconds": summary.seconds},
               out / SUMMARY_FILE)
    logger.info("infer: %s", summary.line())
    return summary
