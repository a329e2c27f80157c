"""DETR-style set prediction for the BEVFormer head: box coding, Hungarian matching, focal and L1 losses.

Box code (``CODE_SIZE = 8``): ``(x, y, z, log l, log w, log h, sin yaw, cos yaw)``, centres in metres of the
augmented ego frame. The network predicts the centre as a sigmoid offset of its reference point over the BEV
extent (``denormalize_centres``); sizes as logs; the yaw as its sine and cosine.

Matching (per sample, ``scipy.optimize.linear_sum_assignment``): the cost of query ``i`` for box ``j`` is
``cls_weight * focal_cost(i, label_j) + bbox_weight * |code_i - code_j|_1``; the focal cost is the focal loss
of the positive minus that of the negative for the box's class (BEVFormer's ``FocalLossCost``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

__all__ = ["CODE_SIZE", "encode_boxes", "decode_boxes", "denormalize_centres", "hungarian_match", "focal_cost",
           "sigmoid_focal_loss", "set_loss"]

CODE_SIZE = 8


def encode_boxes(boxes: torch.Tensor) -> torch.Tensor:
    """Boxes ``[M, 7]`` ``(x, y, z, l, w, h, yaw)`` -> codes ``[M, 8]`` (see the module docstring)."""
    dims = boxes[:, 3:6].clamp(min=1e-3).log()  # [M, 3]
    return torch.cat([boxes[:, :3], dims, boxes[:, 6:7].sin(), boxes[:, 6:7].cos()], -1)


def decode_boxes(codes: torch.Tensor) -> torch.Tensor:
    """Codes ``[..., 8]`` -> boxes ``[..., 7]`` ``(x, y, z, l, w, h, yaw)``; yaw in [-pi, pi]."""
    yaw = torch.atan2(codes[..., 6:7], codes[..., 7:8])
    return torch.cat([codes[..., :3], codes[..., 3:6].exp(), yaw], -1)


def denormalize_centres(unit: torch.Tensor, bev_range: float, z_range: tuple[float, float]) -> torch.Tensor:
    """Normalised centres ``[..., 3]`` in [0, 1] -> metres: x, y over [-bev_range, bev_range], z over ``z_range``."""
    lo = unit.new_tensor([-bev_range, -bev_range, z_range[0]])
    hi = unit.new_tensor([bev_range, bev_range, z_range[1]])
    return lo + unit * (hi - lo)


def focal_cost(logits: torch.Tensor, labels: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Classification cost ``[Q, M]`` of queries ``logits [Q, K]`` for boxes of class ``labels [M]``."""
    p = logits.float().sigmoid()[:, labels]  # [Q, M]
    pos = -alpha * (1 - p).pow(gamma) * (p + 1e-12).log()
    neg = -(1 - alpha) * p.pow(gamma) * (1 - p + 1e-12).log()
    return pos - neg


def hungarian_match(cost: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Minimum-cost one-to-one assignment of a cost ``[Q, M]`` (Q >= M): ``(query indices [M], box indices [M])``,
    sorted by box index."""
    if cost.shape[1] == 0:
        empty = torch.zeros(0, dtype=torch.long, device=cost.device)
        return empty, empty
    rows, cols = linear_sum_assignment(cost.detach().cpu().double().numpy())
    order = np.argsort(cols)
    return (torch.as_tensor(rows[order], dtype=torch.long, device=cost.device),
            torch.as_tensor(cols[order], dtype=torch.long, device=cost.device))


def sigmoid_focal_loss(logits: torch.Tensor, targets: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Sum of the sigmoid focal loss of ``logits`` against 0/1 ``targets`` (same shape), float32."""
    logits, targets = logits.float(), targets.float()
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    alpha_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (alpha_t * (1 - p_t).pow(gamma) * ce).sum()


def set_loss(cls_logits: torch.Tensor, codes: torch.Tensor, gt_boxes: Sequence[torch.Tensor],
             gt_labels: Sequence[torch.Tensor], weights: tuple[float, float], focal: tuple[float, float]
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """Weighted ``(loss_cls, loss_bbox)`` of one decoder layer, each divided by the number of boxes (at least 1).

    Args:
        cls_logits: ``[B, Q, K]`` class logits (K = the detected classes).
        codes: ``[B, Q, 8]`` predicted box codes.
        gt_boxes: per sample ``[M_b, 7]`` boxes (augmented ego frame); gt_labels: per sample ``[M_b]`` in [0, K).
        weights: ``(cls_weight, bbox_weight)``; focal: ``(alpha, gamma)``.
    """
    cls_w, box_w = weights
    alpha, gamma = focal
    targets = torch.zeros_like(cls_logits, dtype=torch.float32)  # [B, Q, K]
    pred_sel, gt_sel = [], []
    for b, (boxes, labels) in enumerate(zip(gt_boxes, gt_labels)):
        gt_codes = encode_boxes(boxes.to(codes.dtype))  # [M, 8]
        with torch.no_grad():
            cost = cls_w * focal_cost(cls_logits[b], labels, alpha, gamma)
            cost = cost + box_w * torch.cdist(codes[b].float(), gt_codes.float(), p=1)  # [Q, M]
        qi, gi = hungarian_match(cost)
        targets[b, qi, labels[gi]] = 1.0
        pred_sel.append(codes[b, qi])
        gt_sel.append(gt_codes[gi])
    num = max(1.0, float(sum(len(b) for b in gt_boxes)))
    loss_cls = cls_w * sigmoid_focal_loss(cls_logits, targets, alpha, gamma) / num
    pred, gt = torch.cat(pred_sel), torch.cat(gt_sel)
    loss_bbox = box_w * (pred.float() - gt.float()).abs().sum() / num
    return loss_cls, loss_bbox
