"""Per-sample helpers of the CenterPoint head: gaussian targets, focal / L1 losses, decoding, circle NMS.

BEV grid convention (docs/ARCHITECTURE.md): maps are ``[.., Y, X]``; cell ``(iy, ix)`` has its
centre at ``-bev_range + (i + 0.5) * res`` in the augmented ego frame. A box centre ``(x, y)``
has continuous grid coordinates ``u = (x + bev_range) / res``, ``v = (y + bev_range) / res``;
its heatmap peak is the cell ``(floor(v), floor(u))`` and its ``reg`` target is
``(u - floor(u), v - floor(v))``.

Regression code per object, in the order of the heads dict: ``reg`` (2), ``height`` (z of the
geometric centre, 1), ``dim`` (log l, w, h, 3), ``rot`` (sin a, cos a, 2). With ``yaw_frame`` ``ego`` the angle a is the yaw; with ``view`` it is the
observation angle ``yaw - azimuth`` of the peak cell (its centre's bearing from the ego origin),
the angle that a car's appearance determines (monocular detectors regress it): the same
rear view means heading +x ahead of the ego and -x behind it, and a translation-equivariant
head can only learn the one that does not depend on where the cell is.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch

__all__ = [
    "YAW_FRAMES",
    "cell_azimuth",
    "gaussian_radius",
    "draw_gaussian",
    "encode_codes",
    "sample_targets",
    "gaussian_focal_loss",
    "sample_regression_l1",
    "decode_task",
    "circle_nms",
]

YAW_FRAMES = ("ego", "view")


def gaussian_radius(height: float, width: float, min_overlap: float) -> float:
    """CenterNet radius (cells) such that a box shifted by it keeps IoU >= ``min_overlap``."""
    o = min_overlap
    b1 = height + width
    c1 = width * height * (1 - o) / (1 + o)
    r1 = (b1 + math.sqrt(max(b1 * b1 - 4 * c1, 0.0))) / 2
    b2 = 2 * (height + width)
    c2 = (1 - o) * width * height
    r2 = (b2 + math.sqrt(max(b2 * b2 - 16 * c2, 0.0))) / 2
    a3 = 4 * o
    b3 = -2 * o * (height + width)
    c3 = (o - 1) * width * height
    r3 = (b3 + math.sqrt(max(b3 * b3 - 4 * a3 * c3, 0.0))) / 2
    return min(r1, r2, r3)


def draw_gaussian(heatmap: torch.Tensor, ix: int, iy: int, radius: int) -> None:
    """heatmap [Y, X] <- max(heatmap, gaussian of sigma (2r+1)/6 peaked (=1) at cell (iy, ix)); in place on a target."""
    Y, X = heatmap.shape
    sigma = (2 * radius + 1) / 6
    x0, x1 = max(0, ix - radius), min(X, ix + radius + 1)
    y0, y1 = max(0, iy - radius), min(Y, iy + radius + 1)
    dx = torch.arange(x0, x1, device=heatmap.device, dtype=heatmap.dtype) - ix
    dy = torch.arange(y0, y1, device=heatmap.device, dtype=heatmap.dtype) - iy
    g = torch.exp(-(dy[:, None] ** 2 + dx[None, :] ** 2) / (2 * sigma * sigma))  # [y1-y0, x1-x0]
    heatmap[y0:y1, x0:x1] = torch.maximum(heatmap[y0:y1, x0:x1], g)


def cell_azimuth(ix: torch.Tensor, iy: torch.Tensor, bev_range: float, res: float) -> torch.Tensor:
    """Bearing atan2(y, x) [M] (rad, augmented ego frame) of the centres of cells (ix, iy) [M]."""
    return torch.atan2(-bev_range + (iy.float() + 0.5) * res, -bev_range + (ix.float() + 0.5) * res)


def encode_codes(boxes: torch.Tensor, heads: Sequence[str], bev_range: float, res: float,
                 yaw_frame: str = "ego") -> tuple[torch.Tensor, torch.Tensor]:
    """Boxes [M, 7] (augmented ego frame) -> (cells [M, 2] int64 (ix, iy), codes [M, sum(channels)])."""
    u = (boxes[:, 0] + bev_range) / res
    v = (boxes[:, 1] + bev_range) / res
    cells = torch.stack([torch.floor(u), torch.floor(v)], -1).long()  # [M, 2]
    angle = boxes[:, 6] - (cell_azimuth(cells[:, 0], cells[:, 1], bev_range, res) if yaw_frame == "view" else 0.0)
    parts = {
        "reg": torch.stack([u - cells[:, 0], v - cells[:, 1]], -1),
        "height": boxes[:, 2:3],
        "dim": torch.log(boxes[:, 3:6].clamp(min=1e-3)),
        "rot": torch.stack([torch.sin(angle), torch.cos(angle)], -1),
    }
    return cells, torch.cat([parts[name] for name in heads], -1)


def sample_targets(boxes: torch.Tensor, labels: torch.Tensor, task_classes: Sequence[int], heads: Sequence[str], grid: tuple[int, int], bev_range: float,
                   res: float, overlap: float, min_radius: int, yaw_frame: str = "ego") -> dict[str, torch.Tensor]:
    """Targets of one sample and one task.

    Args:
        boxes: [M, 7] augmented ego frame; labels: [M] int64 (indices into data.classes).
        task_classes: the labels this task predicts, in channel order.
    Returns:
        dict with ``heatmap`` [K, Y, X], ``cells`` [M_t, 2] (ix, iy), ``codes`` [M_t, code],
        ``num_pos`` (float tensor, objects inside the grid).
    """
    X, Y = grid
    device = boxes.device
    heatmap = torch.zeros(len(task_classes), Y, X, device=device)
    lookup = {int(c): k for k, c in enumerate(task_classes)}
    chans = torch.tensor([lookup.get(int(l), -1) for l in labels.tolist()], dtype=torch.long, device=device)
    keep = chans >= 0
    cells, codes = encode_codes(boxes[keep].float(), heads, bev_range, res, yaw_frame)
    chans = chans[keep]
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < X) & (cells[:, 1] >= 0) & (cells[:, 1] < Y)
    cells, codes, chans, sizes = cells[inside], codes[inside], chans[inside], boxes[keep][inside, 3:5]
    for (ix, iy), ch, (length, width) in zip(cells.tolist(), chans.tolist(), (sizes / res).tolist()):
        radius = max(min_radius, int(gaussian_radius(length, width, overlap)))
        draw_gaussian(heatmap[ch], ix, iy, radius)
    # several objects in one cell: each keeps its own code and L1 term (the peak is 1 either way)
    return {"heatmap": heatmap, "cells": cells, "codes": codes, "num_pos": torch.tensor(float(len(cells)), device=device)}


def gaussian_focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Summed CenterNet focal loss of heatmap logits [K, Y, X] against a gaussian target (fp32)."""
    p = torch.sigmoid(logits.float()).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    pos_loss = -torch.log(p) * (1 - p) ** alpha * pos
    neg_loss = -torch.log(1 - p) * p**alpha * (1 - target) ** gamma * (1 - pos)
    return pos_loss.sum() + neg_loss.sum()


def sample_regression_l1(codes_map: torch.Tensor, cells: torch.Tensor, codes: torch.Tensor, code_weights: torch.Tensor) -> torch.Tensor:
    """Summed weighted L1 of the regression map [code, Y, X] at the GT cells [M, 2] against codes [M, code]."""
    pred = codes_map[:, cells[:, 1], cells[:, 0]].t()  # [M, code]
    return ((pred.float() - codes) .abs() * code_weights).sum()


def circle_nms(centres: torch.Tensor, scores: torch.Tensor, radius: float) -> torch.Tensor:
    """Greedy NMS by BEV centre distance (metres, not squared): indices (by descending score) of the kept boxes.

    A box is suppressed when a higher-scored kept box has its centre closer than ``radius``.
    """
    order = scores.argsort(descending=True)
    if radius <= 0 or order.numel() == 0:
        return order
    c = centres[order]
    close = torch.cdist(c, c) < radius  # [M, M]
    keep = torch.ones(len(order), dtype=torch.bool, device=centres.device)
    close_rows = close.cpu()
    keep_cpu = keep.cpu()
    for i in range(len(order)):
        if keep_cpu[i]:
            later = close_rows[i].clone()
            later[: i + 1] = False
            keep_cpu &= ~later
    return order[keep_cpu.to(centres.device)]


def decode_task(outputs: dict[str, torch.Tensor], task_classes: Sequence[int], heads: Sequence[str], bev_range: float,
                res: float, top_k: int, score_threshold: float, post_center_range: Sequence[float],
                nms_radius: float, yaw_frame: str = "ego") -> dict[str, torch.Tensor]:
    """One sample, one task: maps ``{heatmap [K, Y, X], reg, height, dim, rot [c, Y, X]}`` -> boxes.

    Returns:
        dict ``boxes`` [M, 7] augmented ego frame, ``scores`` [M], ``labels`` [M] int64.
    """
    heat = torch.sigmoid(outputs["heatmap"].float())
    K, Y, X = heat.shape
    scores, idx = heat.reshape(-1).topk(min(top_k, heat.numel()))
    chan, pos = idx // (Y * X), idx % (Y * X)
    iy, ix = pos // X, pos % X
    get = {name: outputs[name].float().reshape(outputs[name].shape[0], -1)[:, pos].t() for name in heads}  # [k, c]
    x = (ix.float() + get["reg"][:, 0]) * res - bev_range
    y = (iy.float() + get["reg"][:, 1]) * res - bev_range
    yaw = torch.atan2(get["rot"][:, 0], get["rot"][:, 1])
    if yaw_frame == "view":
        yaw = torch.remainder(yaw + cell_azimuth(ix, iy, bev_range, res) + math.pi, 2 * math.pi) - math.pi
    boxes = torch.cat([x[:, None], y[:, None], get["height"], torch.exp(get["dim"]), yaw[:, None]], -1)
    lo = torch.tensor(post_center_range[:3], device=boxes.device)
    hi = torch.tensor(post_center_range[3:], device=boxes.device)
    keep = (scores >= score_threshold) & (boxes[:, :3] >= lo).all(-1) & (boxes[:, :3] <= hi).all(-1)
    boxes, scores, chan = boxes[keep], scores[keep], chan[keep]
    kept = circle_nms(boxes[:, :2], scores, nms_radius)
    labels = torch.tensor(list(task_classes), dtype=torch.long, device=boxes.device)[chan[kept]]
    return {"boxes": boxes[kept], "scores": scores[kept], "labels": labels}
