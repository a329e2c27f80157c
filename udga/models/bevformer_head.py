"""The BEVFormer-style detection head: per decoder layer a classification and a regression branch, the set
loss (Hungarian matching, focal + L1; ``udga.models.set_loss``) and the top-k decoding.

Regression output ``[.., 8]``: centre offsets in logit space of the layer's reference point (x, y, z), then
``log l, log w, log h, sin yaw, cos yaw``; :meth:`DETRHead.forward` turns them into box codes (centres in
metres of the augmented ego frame).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import torch
from torch import nn

from udga.models.bevformer_transformer import inverse_sigmoid
from udga.models.set_loss import CODE_SIZE, decode_boxes, denormalize_centres, set_loss

__all__ = ["DETRHead"]


def _branch(channels: int, out: int, hidden_layers: int, norm: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for _ in range(hidden_layers):
        layers += [nn.Linear(channels, channels)] + ([nn.LayerNorm(channels)] if norm else []) + [nn.ReLU(inplace=True)]
    return nn.Sequential(*layers, nn.Linear(channels, out))


class DETRHead(nn.Module):
    """Classification / regression branches (one pair per decoder layer), the set loss and decoding.

    Args:
        channels: C. num_layers: decoder layers. class_ids: the ``data.classes`` index of each of the K logits.
        bev_range, z_range: the extent the normalised centres span (metres).
        branch_layers: hidden layers per branch. weights: (cls, bbox) loss weights. focal: (alpha, gamma).
        aux_loss: supervise every layer. max_per_sample, score_threshold: decoding.
    """

    def __init__(self, channels: int, num_layers: int, class_ids: Sequence[int], bev_range: float,
                 z_range: tuple[float, float], branch_layers: int, weights: tuple[float, float],
                 focal: tuple[float, float], aux_loss: bool, max_per_sample: int, score_threshold: float) -> None:
        super().__init__()
        self.class_ids = [int(c) for c in class_ids]
        K = len(self.class_ids)
        self.cls_branches = nn.ModuleList(_branch(channels, K, branch_layers, True) for _ in range(num_layers))
        self.reg_branches = nn.ModuleList(_branch(channels, CODE_SIZE, branch_layers, False) for _ in range(num_layers))
        for branch in self.cls_branches:
            nn.init.constant_(branch[-1].bias, -math.log((1 - 0.01) / 0.01))  # prior probability 0.01
        self.bev_range, self.z_range = float(bev_range), tuple(z_range)
        self.weights, self.focal, self.aux_loss = tuple(weights), tuple(focal), bool(aux_loss)
        self.max_per_sample, self.score_threshold = int(max_per_sample), float(score_threshold)

    def forward(self, hidden: Sequence[torch.Tensor], refs: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Per layer hidden states ``[B, Nq, C]`` and references ``[B, Nq, 3]`` -> ``(cls_logits [D, B, Nq, K],
        codes [D, B, Nq, 8])``, D = decoder layers."""
        logits, codes = [], []
        for h, ref, cls_b, reg_b in zip(hidden, refs, self.cls_branches, self.reg_branches):
            reg = reg_b(h)  # [B, Nq, 8]
            centre = denormalize_centres(torch.sigmoid(reg[..., :3] + inverse_sigmoid(ref)), self.bev_range, self.z_range)
            codes.append(torch.cat([centre, reg[..., 3:]], -1))
            logits.append(cls_b(h))  # [B, Nq, K]
        return torch.stack(logits), torch.stack(codes)

    def _targets(self, gt_boxes: Sequence[torch.Tensor], gt_labels: Sequence[torch.Tensor]
                 ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """GT labels as logit indices; boxes of classes this head does not detect are dropped."""
        lookup = {c: k for k, c in enumerate(self.class_ids)}
        boxes, labels = [], []
        for b, lab in zip(gt_boxes, gt_labels):
            keep = torch.tensor([int(v) in lookup for v in lab.tolist()], dtype=torch.bool, device=lab.device)
            boxes.append(b[keep])
            labels.append(torch.tensor([lookup[int(v)] for v in lab[keep].tolist()], dtype=torch.long, device=lab.device))
        return boxes, labels

    def loss(self, cls_logits: torch.Tensor, codes: torch.Tensor, gt_boxes: Sequence[torch.Tensor],
             gt_labels: Sequence[torch.Tensor], sample_mask: Optional[torch.Tensor] = None) -> dict[str, torch.Tensor]:
        """``loss_cls`` / ``loss_bbox`` of the last layer and, with ``aux_loss``, ``loss_cls_d<i>`` / ``loss_bbox_d<i>``
        of the others (weighted; L_det). Samples outside ``sample_mask`` (bool ``[B]``) carry no loss."""
        idx = list(range(codes.shape[1])) if sample_mask is None else [int(i) for i in torch.nonzero(sample_mask).flatten()]
        boxes, labels = self._targets([gt_boxes[i] for i in idx], [gt_labels[i] for i in idx])
        D = codes.shape[0]
        out: dict[str, torch.Tensor] = {}
        for d in range(D) if self.aux_loss else [D - 1]:
            suffix = "" if d == D - 1 else f"_d{d}"
            if not idx:  # no labelled sample: zero terms that keep the graph
                zero = cls_logits[d].sum() * 0.0
                out[f"loss_cls{suffix}"], out[f"loss_bbox{suffix}"] = zero, zero
                continue
            out[f"loss_cls{suffix}"], out[f"loss_bbox{suffix}"] = set_loss(
                cls_logits[d, idx], codes[d, idx], boxes, labels, self.weights, self.focal)
        return out

    @torch.no_grad()
    def decode(self, cls_logits: torch.Tensor, codes: torch.Tensor) -> list[dict[str, torch.Tensor]]:
        """The last layer's top ``max_per_sample`` (query, class) pairs per sample above ``score_threshold`` with the
        centre inside the BEV extent -> ``{boxes [M, 7] (augmented ego frame), scores [M], labels [M] (data.classes)}``."""
        logits, codes = cls_logits[-1].float(), codes[-1].float()  # [B, Nq, K], [B, Nq, 8]
        B, Nq, K = logits.shape
        class_ids = torch.tensor(self.class_ids, dtype=torch.long, device=logits.device)
        out = []
        for b in range(B):
            scores, flat = logits[b].sigmoid().flatten().topk(min(self.max_per_sample, Nq * K))
            query, cls = flat // K, flat % K
            boxes = decode_boxes(codes[b, query])  # [k, 7]
            keep = (scores >= self.score_threshold) & (boxes[:, :2].abs() <= self.bev_range).all(-1)
            out.append({"boxes": boxes[keep], "scores": scores[keep], "labels": class_ids[cls[keep]]})
        return out
