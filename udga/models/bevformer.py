"""The BEVFormer-style detector: the query-based view transform V(I, K, T) = CrossAttn(q: P_xyz, k v: F_2d)
(the paper's Eq. 10) and a DETR decoder. The paper's stages as methods:

``get_cam_feats`` (ResNet + single-scale FPN, camera and level embeddings) -> ``bev_queries`` (learned queries
+ positional embedding) -> ``prev_bev`` (optional: the previous key frame's BEV, aligned by ego motion) ->
``encode`` (temporal self-attention, spatial cross-attention from each query's pillar into the cameras that see
it) -> ``decode`` (object queries, 3D reference points, box refinement) -> ``head``.

``forward(batch)`` returns the predictions dict (``cls_logits [D, B, Nq, K]``, ``codes [D, B, Nq, 8]``,
``bev_feats [B, C, Y, X]``); there is no depth map, so the depth losses (L_d, L_ov, L_p) do not apply.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from udga.models.backbone import ImageEncoder
from udga.models.bevformer_head import DETRHead
from udga.models.bevformer_transformer import BEVEncoder, Decoder, bev_cell_refs, pillar_points, project_pillars
from udga.models.detector import undo_bev_aug

__all__ = ["SingleScaleFPN", "BEVFormerDetector"]


class SingleScaleFPN(nn.Module):
    """FPN over the last ``L`` trunk stages, one output per stage: 1x1 lateral, top-down sum, 3x3 output conv.

    ``[[B*N, C_i, h_i, w_i]]`` (all trunk stages) -> ``[[B*N, C, h_l, w_l]]`` for the last ``L`` stages.
    """

    def __init__(self, in_channels: Sequence[int], channels: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, channels, 1) for c in in_channels)
        self.output = nn.ModuleList(nn.Conv2d(channels, channels, 3, padding=1) for _ in in_channels)
        self.out_channels = channels

    def forward(self, stages: list[torch.Tensor]) -> list[torch.Tensor]:
        feats = stages[-len(self.lateral):]
        lat = [conv(f) for conv, f in zip(self.lateral, feats)]  # [B*N, C, h_l, w_l]
        for i in range(len(lat) - 2, -1, -1):
            lat[i] = lat[i] + F.interpolate(lat[i + 1], size=lat[i].shape[-2:], mode="nearest")
        return [conv(x) for conv, x in zip(self.output, lat)]


class BEVFormerDetector(nn.Module):
    """See the module docstring.

    Args:
        image_encoder: ResNet trunk with a :class:`SingleScaleFPN` neck.
        encoder, decoder, head: the stages.
        num_cameras: N (> 0: the camera embeddings are per camera slot). input_size: (H, W).
        bev_size: BEV queries per side. bev_range, z_range: the BEV extent and pillar heights (metres).
        pillar_points: R heights per pillar. num_queries: Nq. temporal: use ``batch["prev"]``.
    """

    def __init__(self, image_encoder: ImageEncoder, encoder: BEVEncoder, decoder: Decoder, head: DETRHead,
                 num_cameras: int, input_size: tuple[int, int], bev_size: int, bev_range: float,
                 z_range: tuple[float, float], pillar_points: int, num_queries: int, temporal: bool) -> None:
        super().__init__()
        if num_cameras < 1:
            raise ValueError("model.num_cameras must be > 0 for model.detector=bevformer (one embedding per camera)")
        C = image_encoder.out_channels
        levels = len(image_encoder.neck.lateral)
        self.image_encoder, self.encoder, self.decoder, self.head = image_encoder, encoder, decoder, head
        self.bev_embedding = nn.Embedding(bev_size * bev_size, C)
        self.row_embed = nn.Embedding(bev_size, C // 2)
        self.col_embed = nn.Embedding(bev_size, C - C // 2)
        self.cams_embeds = nn.Parameter(torch.randn(num_cameras, C) * 0.02)
        self.level_embeds = nn.Parameter(torch.randn(levels, C) * 0.02)
        self.query_embedding = nn.Embedding(num_queries, 2 * C)
        self.reference_points = nn.Linear(C, 3)
        self.num_cameras, self.input_size = num_cameras, tuple(input_size)
        self.grid = (bev_size, bev_size)
        self.bev_range, self.z_range, self.pillar_points = float(bev_range), tuple(z_range), int(pillar_points)
        self.temporal = bool(temporal)

    # ------------------------------------------------------------------ stages
    def check_batch(self, batch: dict[str, Any]) -> None:
        """Raise ValueError naming both sides when the cameras or the image size disagree with the model."""
        B, N, _, H, W = batch["imgs"].shape
        if N != self.num_cameras:
            raise ValueError(f"batch has {N} cameras, the model (model.num_cameras) expects {self.num_cameras}")
        if (H, W) != self.input_size:
            raise ValueError(f"batch images are {H}x{W}, the model was built for {self.input_size} (data.input_size)")

    def get_cam_feats(self, imgs: torch.Tensor) -> tuple[torch.Tensor, list[tuple[int, int]]]:
        """Images ``[B, N, 3, H, W]`` -> flattened features ``[B*N, S, C]`` (levels concatenated, camera and level
        embeddings added) and the level shapes ``[(h_l, w_l)]``."""
        levels = self.image_encoder(imgs.flatten(0, 1))  # L x [B*N, C, h_l, w_l]
        shapes = [tuple(f.shape[-2:]) for f in levels]
        flat = []
        cams = self.cams_embeds.repeat(imgs.shape[0], 1)  # [B*N, C]
        for lvl, f in enumerate(levels):
            tokens = f.flatten(2).transpose(1, 2)  # [B*N, h*w, C]
            flat.append(tokens + cams[:, None].to(tokens.dtype) + self.level_embeds[lvl].to(tokens.dtype))
        return torch.cat(flat, 1), shapes

    def bev_queries(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Learned BEV queries and their learned row/column positional embedding, each ``[B, Y*X, C]``."""
        Y, X = self.grid
        pos = torch.cat([self.col_embed.weight[None].expand(Y, X, -1),
                         self.row_embed.weight[:, None].expand(Y, X, -1)], -1).view(Y * X, -1)  # [Y*X, C]
        return (self.bev_embedding.weight[None].expand(batch_size, -1, -1),
                pos[None].expand(batch_size, -1, -1))

    def encode(self, views: dict[str, Any], bev_aug: torch.Tensor, prev_bev: Optional[torch.Tensor]) -> torch.Tensor:
        """Images and calibration of ``views`` (the batch or ``batch["prev"]``) -> BEV ``[B, Y*X, C]`` in the frame
        ``bev_aug`` maps the views' ego frame to."""
        feats, shapes = self.get_cam_feats(views["imgs"])
        B = views["imgs"].shape[0]
        points = pillar_points(self.grid, self.bev_range, self.z_range, self.pillar_points, feats.device)
        refs, visible = project_pillars(points, {**views, "bev_aug": bev_aug}, self.input_size)
        queries, pos = self.bev_queries(B)
        return self.encoder(queries, pos, prev_bev, self.grid, feats, refs.to(feats.dtype), visible, shapes)

    @torch.no_grad()
    def prev_bev(self, batch: dict[str, Any]) -> Optional[torch.Tensor]:
        """The previous key frame's BEV (no grad), resampled onto the current grid: ``[B, Y*X, C]`` or None.

        A current cell at ``p`` (augmented current frame) reads the previous BEV at
        ``bev_aug @ inv(cur_from_prev) @ inv(bev_aug) @ p``; samples without a valid previous frame read None's
        stand-in, the current queries (in the TSA).
        """
        prev = batch.get("prev")
        if not self.temporal or prev is None:
            return None
        bev = self.encode(prev, batch["bev_aug"], None)  # [B, Y*X, C] in the augmented previous frame
        B, Y, X = bev.shape[0], *self.grid
        aug = batch["bev_aug"].float()
        prev_from_cur = aug @ torch.linalg.inv(prev["cur_from_prev"].float()) @ torch.linalg.inv(aug)  # [B, 4, 4]
        xy = bev_cell_refs(self.grid, bev.device) * (2 * self.bev_range) - self.bev_range  # [Y*X, 2] metres
        pts = torch.cat([xy, torch.zeros_like(xy[:, :1]), torch.ones_like(xy[:, :1])], -1)  # [Y*X, 4]
        src = (pts[None] @ prev_from_cur.transpose(1, 2))[..., :2] / self.bev_range  # [B, Y*X, 2] in [-1, 1]
        grid_map = bev.transpose(1, 2).reshape(B, -1, Y, X)  # [B, C, Y, X]
        warped = F.grid_sample(grid_map, src.view(B, Y, X, 2).to(bev.dtype), align_corners=False)
        warped = warped.flatten(2).transpose(1, 2)  # [B, Y*X, C]
        queries, _ = self.bev_queries(B)
        valid = prev["valid"].view(B, 1, 1)
        return torch.where(valid, warped, queries.to(warped.dtype))

    def decode(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """BEV ``[B, Y*X, C]`` -> the head's ``(cls_logits [D, B, Nq, K], codes [D, B, Nq, 8])``."""
        B = bev.shape[0]
        pos, query = self.query_embedding.weight.chunk(2, -1)  # [Nq, C] each
        pos, query = pos[None].expand(B, -1, -1), query[None].expand(B, -1, -1)
        refs = self.reference_points(pos).sigmoid()  # [B, Nq, 3]
        hidden, used = self.decoder(query, pos, refs, bev, self.grid, self.head.reg_branches)
        return self.head(hidden, used)

    def forward(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Predictions: ``cls_logits``, ``codes`` (every decoder layer) and ``bev_feats [B, C, Y, X]``."""
        self.check_batch(batch)
        bev = self.encode(batch, batch["bev_aug"], self.prev_bev(batch))
        cls_logits, codes = self.decode(bev)
        B, (Y, X) = bev.shape[0], self.grid
        return {"cls_logits": cls_logits, "codes": codes, "bev_feats": bev.transpose(1, 2).reshape(B, -1, Y, X)}

    # ------------------------------------------------------------------ loss and inference
    def loss(self, preds: dict[str, Any], batch: dict[str, Any], depth_loss: bool = False) -> dict[str, torch.Tensor]:
        """L_det: the head's weighted focal and L1 terms on the labelled samples (UDGA on BEVFormer uses the
        detection loss only). ``depth_loss`` must be False: this detector has no depth head."""
        if depth_loss:
            raise ValueError("loss.depth_weight > 0 (L_d) needs a depth head; model.detector=bevformer has none: "
                             "set loss.depth_weight=0")
        return self.head.loss(preds["cls_logits"], preds["codes"], batch["gt_boxes"], batch["gt_labels"],
                              sample_mask=batch.get("labelled"))

    @torch.no_grad()
    def predict(self, batch: dict[str, Any], preds: Optional[dict[str, Any]] = None) -> list[dict[str, torch.Tensor]]:
        """Per sample ``{boxes [M, 7], scores [M], labels [M]}`` in the key-frame ego frame (``bev_aug`` undone)."""
        preds = self.forward(batch) if preds is None else preds
        out = []
        for b, det in enumerate(self.head.decode(preds["cls_logits"], preds["codes"])):
            out.append({"boxes": undo_bev_aug(det["boxes"], batch["bev_aug"][b]), "scores": det["scores"],
                        "labels": det["labels"]})
        return out
