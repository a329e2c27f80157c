"""Render one frame of a dataset with a checkpoint's predictions: the checkpoint and the frame are
loaded here (where the config, the data and the model meet); the pictures are drawn by
:mod:`udga.drawing.frame` (multi-view images, BEV plot, depth vs LiDAR, ``.glb`` scene).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
import torch

from udga.data.build import build_dataset
from udga.data.dataset import collate
from udga.data.formats.io import load_lidar_points
from udga.drawing.frame import draw_bev, draw_multiview, export_glb, render_sample, uint8_images
from udga.engine.build import build_model
from udga.engine.checkpoint import load_checkpoint
from udga.engine.distributed import resolve_device
from udga.engine.evaluate import load_for_eval
from udga.engine.schema import load_config
from udga.engine.trainer import move_to_device
from udga.geometry import transform_points

__all__ = ["visualize_frame"]


def visualize_frame(config: str, checkpoint: Optional[str] = None, overrides: Sequence[str] = (),
                    domain: str = "target", split: str = "val", index: int = 0, frame_id: Optional[str] = None,
                    out_dir: str | os.PathLike = "work_dirs/vis", base: Optional[str] = None,
                    no_adapters: bool = False, glb: bool = True, ignore_base_mismatch: bool = False) -> list[Path]:
    """Render one frame of ``domain``/``split`` (by ``index`` or ``frame_id``): ``multiview.png``,
    ``bev.png``, ``depth.png`` (with a checkpoint) and ``frame.glb``. Without a checkpoint only
    the GT is drawn. ``ignore_base_mismatch``: load adapters trained on another base (a warning).
    Returns the written files."""
    cfg = load_config(config, overrides)
    device = resolve_device(cfg.train.device)
    dataset = build_dataset(cfg.data, domain, split, train=False, depth_stride=cfg.model.backbone.out_stride)
    ids = [fr.frame_id for fr in dataset.frames]
    if frame_id is not None and frame_id not in ids:
        raise ValueError(f"frame {frame_id!r} is not in the {domain} {split} split ({len(ids)} frames, e.g. {ids[:3]})")
    if not 0 <= index < len(ids):
        raise ValueError(f"index {index} is outside the {domain} {split} split ({len(ids)} frames)")
    idx = ids.index(frame_id) if frame_id is not None else index
    record = dataset.frames[idx]
    batch = move_to_device(collate([dataset[idx]]), device)
    out, written = Path(out_dir), []
    out.mkdir(parents=True, exist_ok=True)
    if checkpoint:
        model = build_model(cfg, torch.device("cpu"), init=False)
        load_for_eval(model, load_checkpoint(checkpoint), checkpoint, base, no_adapters, cfg.train.init_checkpoint,
                      ignore_base_mismatch)
        images = render_sample(model.to(device).eval(), batch, cfg.data.classes, cfg.data.img_mean, cfg.data.img_std,
                               cfg.model.bev_range)
        pred = images.pop("_pred", None)
    else:
        imgs = uint8_images(batch["imgs"][0], cfg.data.img_mean, cfg.data.img_std)
        c = lambda k: batch[k][0].cpu().numpy()  # noqa: E731
        images = {"multiview": draw_multiview(imgs, c("intrinsics"), c("cam2ego"), c("img_aug"), c("bev_aug"),
                                              batch["gt_boxes"][0].numpy(), None, [cam.name for cam in record.cameras]),
                  "bev": draw_bev(record.boxes, None, cfg.model.bev_range)}
        pred = None
    for name, img in images.items():
        path = out / f"{name}.png"
        cv2.imwrite(str(path), img[..., ::-1])
        written.append(path)
    if glb:
        points = None
        if record.lidar_path:
            pts = load_lidar_points(record.lidar_path, repair=record.lidar_repair)[:, :3].astype(np.float64)
            points = transform_points(record.lidar2ego, pts)
        cams = [(cam.K, cam.cam2ego, cam.width, cam.height) for cam in record.cameras]
        written.append(export_glb(out / "frame.glb", points, record.boxes, pred, cams))
    return written
