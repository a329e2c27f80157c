"""CenterPoint head: shared conv, one separate head per task group, target assignment, loss, decoding.

Everything here runs in fp32 (autocast disabled), as numerics of the focal loss need.
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch
from torch import nn

from udga.models.blocks import conv_bn_relu
from udga.models.centerpoint_utils import (
    YAW_FRAMES,
    decode_task,
    gaussian_focal_loss,
    sample_regression_l1,
    sample_targets,
)
from udga.models.config import HEAD_NAMES, check_head_names

__all__ = ["CenterPointHead"]


class _SeparateHead(nn.Module):
    """name -> (num_conv - 1) conv-BN-ReLU + a final 3x3 conv with bias."""

    def __init__(self, in_channels: int, head_channels: int, outputs: dict[str, tuple[int, int]], heatmap_bias: float) -> None:
        super().__init__()
        self.branches = nn.ModuleDict()
        for name, (channels, num_conv) in outputs.items():
            layers: list[nn.Module] = []
            cin = in_channels
            for _ in range(num_conv - 1):
                layers.append(conv_bn_relu(cin, head_channels))
                cin = head_channels
            final = nn.Conv2d(cin, channels, 3, padding=1, bias=True)
            if name == "heatmap":
                nn.init.constant_(final.bias, heatmap_bias)
            layers.append(final)
            self.branches[name] = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return {name: branch(x) for name, branch in self.branches.items()}


class CenterPointHead(nn.Module):
    """BEV features [B, C, Y, X] -> per task ``{heatmap [B, K_t, Y, X], reg, height, dim, rot}``.

    Args:
        in_channels: BEV feature channels.
        tasks: class groups (label indices) sharing one separate head.
        heads: regression outputs name -> (channels, convs): exactly reg, height, dim, rot.
        grid, bev_range, res: the BEV grid (X, Y), half extent and cell size, metres.
        The rest: see :class:`udga.models.config.HeadConfig`.
    """

    def __init__(self, in_channels: int, tasks: Sequence[Sequence[int]], heads: dict[str, tuple[int, int]],
                 grid: tuple[int, int], bev_range: float, res: float, shared_channels: int = 64,
                 head_channels: int = 64, heatmap_bias: float = -2.19, gaussian_overlap: float = 0.1,
                 min_radius: int = 2, heatmap_weight: float = 1.0, bbox_weight: float = 0.25,
                 code_weights: Optional[Sequence[float]] = None, focal_alpha: float = 2.0, focal_gamma: float = 4.0,
                 top_k: int = 500, score_threshold: float = 0.1,
                 post_center_range: Sequence[float] = (-61.2, -61.2, -10.0, 61.2, 61.2, 10.0),
                 nms_radius: Sequence[float] = (2.0,), max_per_sample: int = 500, yaw_frame: str = "ego") -> None:
        super().__init__()
        if yaw_frame not in YAW_FRAMES:
            raise ValueError(f"model.head.yaw_frame must be one of {list(YAW_FRAMES)}, got {yaw_frame!r}")
        check_head_names(heads)
        if len(nms_radius) != len(tasks):
            raise ValueError(f"model.head.nms_radius has {len(nms_radius)} entries for {len(tasks)} tasks")
        self.heads = [n for n in HEAD_NAMES if n in heads]  # regression code order
        self.tasks = [list(t) for t in tasks]
        code_size = sum(heads[n][0] for n in self.heads)
        weights = [1.0] * code_size if code_weights is None else list(code_weights)
        if len(weights) != code_size:
            raise ValueError(f"model.head.code_weights has {len(weights)} entries, the regression code has {code_size}")
        self.register_buffer("code_weights", torch.tensor(weights, dtype=torch.float32), persistent=False)
        self.grid, self.bev_range, self.res = tuple(grid), float(bev_range), float(res)
        self.shared = conv_bn_relu(in_channels, shared_channels)
        self.task_heads = nn.ModuleList(
            [_SeparateHead(shared_channels, head_channels, {"heatmap": (len(t), 2), **{n: heads[n] for n in self.heads}}, heatmap_bias)
             for t in self.tasks]
        )
        self.target_args = dict(heads=self.heads, grid=self.grid, bev_range=self.bev_range, res=self.res,
                                overlap=gaussian_overlap, min_radius=min_radius, yaw_frame=yaw_frame)
        self.loss_args = dict(heatmap_weight=heatmap_weight, bbox_weight=bbox_weight, alpha=focal_alpha, gamma=focal_gamma)
        self.decode_args = dict(top_k=top_k, score_threshold=score_threshold, post_center_range=tuple(post_center_range),
                                yaw_frame=yaw_frame)
        self.nms_radius, self.max_per_sample = list(nms_radius), max_per_sample

    def forward(self, bev: torch.Tensor) -> list[dict[str, torch.Tensor]]:
        """[B, C, Y, X] -> per task dict of [B, c, Y, X] maps (fp32)."""
        with torch.autocast(device_type=bev.device.type, enabled=False):
            x = self.shared(bev.float())
            return [head(x) for head in self.task_heads]

    # ------------------------------------------------------------------ targets and loss
    def get_targets(self, gt_boxes: Sequence[torch.Tensor], gt_labels: Sequence[torch.Tensor]) -> list[list[dict[str, torch.Tensor]]]:
        """targets[b][t] from :func:`sample_targets` for every sample b and task t."""
        out = []
        for b, (boxes, labels) in enumerate(zip(gt_boxes, gt_labels)):
            if boxes.dim() != 2 or boxes.shape[-1] < 7 or labels.shape[0] != boxes.shape[0]:
                raise ValueError(f"sample {b}: gt_boxes {tuple(boxes.shape)} must be [M, 7] with gt_labels [M], got labels {tuple(labels.shape)}")
            out.append([sample_targets(boxes, labels, t, **self.target_args) for t in self.tasks])
        return out

    def loss(self, outputs: list[dict[str, torch.Tensor]], gt_boxes: Sequence[torch.Tensor],
             gt_labels: Sequence[torch.Tensor], sample_mask: Optional[torch.Tensor] = None) -> dict[str, torch.Tensor]:
        """``loss_heatmap`` (focal, / positives) and ``loss_bbox`` (L1, / objects), weighted, summed over tasks.

        Only samples with ``sample_mask`` True (default all) contribute; none -> zero losses with a graph.
        """
        with torch.autocast(device_type=outputs[0]["heatmap"].device.type, enabled=False):
            targets = self.get_targets(gt_boxes, gt_labels)
            B = len(targets)
            use = [True] * B if sample_mask is None else [bool(m) for m in sample_mask.tolist()]
            zero = sum(o["heatmap"].sum() for o in outputs) * 0.0
            heat_total, bbox_total = zero, zero
            for t, task_out in enumerate(outputs):
                codes_map = torch.cat([task_out[n] for n in self.heads], 1)  # [B, code, Y, X]
                focal, l1, num_pos = zero, zero, 0.0
                for b in range(B):
                    if not use[b]:
                        continue
                    tgt = targets[b][t]
                    focal = focal + gaussian_focal_loss(task_out["heatmap"][b], tgt["heatmap"], self.loss_args["alpha"], self.loss_args["gamma"])
                    l1 = l1 + sample_regression_l1(codes_map[b], tgt["cells"], tgt["codes"], self.code_weights)
                    num_pos += float(tgt["num_pos"])
                heat_total = heat_total + focal / max(num_pos, 1.0)
                bbox_total = bbox_total + l1 / (num_pos + 1e-4)
        return {"loss_heatmap": self.loss_args["heatmap_weight"] * heat_total,
                "loss_bbox": self.loss_args["bbox_weight"] * bbox_total}

    # ------------------------------------------------------------------ decoding
    @torch.no_grad()
    def decode(self, outputs: list[dict[str, torch.Tensor]]) -> list[dict[str, torch.Tensor]]:
        """Per sample ``{boxes [M, 7], scores [M], labels [M]}`` in the augmented ego frame."""
        B = outputs[0]["heatmap"].shape[0]
        results = []
        for b in range(B):
            parts = [decode_task({k: v[b] for k, v in task_out.items()}, self.tasks[t], self.heads, self.bev_range,
                                 self.res, nms_radius=self.nms_radius[t], **self.decode_args)
                     for t, task_out in enumerate(outputs)]
            merged = {k: torch.cat([p[k] for p in parts]) for k in ("boxes", "scores", "labels")}
            order = merged["scores"].argsort(descending=True)[: self.max_per_sample]
            results.append({k: v[order] for k, v in merged.items()})
        return results
