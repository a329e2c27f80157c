"""The BEVFormer-style encoder (BEV queries -> BEV features) and DETR decoder (object queries -> boxes).

Encoder layer (post-norm, BEVFormer's order): temporal self-attention, norm, spatial cross-attention, norm,
FFN, norm. The pillar of each BEV query (``R`` heights over ``z_range`` at the cell centre, augmented ego
frame) is projected into every camera through ``bev_aug``, ``cam2ego``, ``K`` and ``img_aug``
(:func:`project_pillars`).

Decoder layer (post-norm): self-attention of the object queries, norm, deformable cross-attention into the
BEV around each query's reference point, norm, FFN, norm. With box refinement the reference points of layer
``i + 1`` are layer ``i``'s predicted centres (detached).
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch
from torch import nn

from udga.geometry import project_points, transform_points
from udga.models.bev_attention import DeformableAttention, FeedForward, SpatialCrossAttention, TemporalSelfAttention

__all__ = ["bev_cell_refs", "pillar_points", "project_pillars", "EncoderLayer", "BEVEncoder", "DecoderLayer",
           "Decoder", "inverse_sigmoid"]


def inverse_sigmoid(x: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """``log(x / (1 - x))`` with ``x`` clamped to ``[eps, 1 - eps]``."""
    x = x.clamp(eps, 1 - eps)
    return torch.log(x / (1 - x))


def bev_cell_refs(grid: tuple[int, int], device: torch.device) -> torch.Tensor:
    """Normalised ``(x, y)`` of the BEV cell centres, row-major ``[Y*X, 2]`` (``(ix + 0.5) / X, (iy + 0.5) / Y``)."""
    Y, X = grid
    ys, xs = torch.meshgrid((torch.arange(Y, device=device) + 0.5) / Y, (torch.arange(X, device=device) + 0.5) / X,
                            indexing="ij")
    return torch.stack([xs, ys], -1).view(Y * X, 2)


def pillar_points(grid: tuple[int, int], bev_range: float, z_range: tuple[float, float], heights: int,
                  device: torch.device) -> torch.Tensor:
    """The pillar of each BEV cell: ``[Y*X, R, 3]`` metres in the augmented ego frame, at the cell centre
    (``x = -bev_range + (ix + 0.5) * res``) and at the centres of ``R`` equal slices of ``z_range``."""
    xy = bev_cell_refs(grid, device) * (2 * bev_range) - bev_range  # [Q, 2] metres
    z0, z1 = z_range
    z = z0 + (torch.arange(heights, device=device, dtype=xy.dtype) + 0.5) * ((z1 - z0) / heights)  # [R]
    q = xy.shape[0]
    return torch.cat([xy[:, None].expand(q, heights, 2), z.view(1, heights, 1).expand(q, heights, 1)], -1)


def project_pillars(points: torch.Tensor, batch: dict, input_size: tuple[int, int], min_depth: float = 0.1
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """Pillar points ``[Q, R, 3]`` (augmented ego frame) -> image refs ``[B, N, Q, R, 2]`` normalised to the network
    input (``((u + 0.5) / W, (v + 0.5) / H)``) and ``visible`` bool ``[B, N, Q, R]`` (in front, inside the image).

    ``batch`` needs ``intrinsics``, ``cam2ego``, ``img_aug`` ``[B, N, ...]`` and ``bev_aug`` ``[B, 4, 4]``.
    """
    Q, R, _ = points.shape
    H, W = input_size
    with torch.autocast(device_type=points.device.type, enabled=False):
        ego_from_aug = torch.linalg.inv(batch["bev_aug"].float())  # [B, 4, 4]
        cam_from_aug = torch.linalg.inv(batch["cam2ego"].float()) @ ego_from_aug[:, None]  # [B, N, 4, 4]
        cam = transform_points(cam_from_aug, points.float().view(1, 1, Q * R, 3))  # [B, N, Q*R, 3]
        uv, depth = project_points(batch["intrinsics"].float(), cam)  # [B, N, Q*R, 2], [B, N, Q*R]
        uvh = torch.cat([uv, torch.ones_like(uv[..., :1])], -1) @ batch["img_aug"].float().transpose(-1, -2)
        uv = uvh[..., :2] / uvh[..., 2:].clamp(min=1e-6)  # [B, N, Q*R, 2] network-input pixels
        refs = (uv + 0.5) / uv.new_tensor([W, H])  # [B, N, Q*R, 2]
        inside = (refs >= 0).all(-1) & (refs <= 1).all(-1) & (depth > min_depth)
    B, N = refs.shape[:2]
    return refs.view(B, N, Q, R, 2), inside.view(B, N, Q, R)


class EncoderLayer(nn.Module):
    """TSA, SCA and FFN, each followed by residual + LayerNorm; ``[B, Y*X, C] -> [B, Y*X, C]``."""

    def __init__(self, channels: int, heads: int, levels: int, ffn_channels: int, dropout: float, tsa_points: int,
                 sca_points: int) -> None:
        super().__init__()
        self.tsa = TemporalSelfAttention(channels, heads, tsa_points)
        self.norm1 = nn.LayerNorm(channels)
        self.sca = SpatialCrossAttention(channels, heads, levels, sca_points)
        self.norm2 = nn.LayerNorm(channels)
        self.ffn = FeedForward(channels, ffn_channels, dropout)
        self.norm3 = nn.LayerNorm(channels)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor, prev_bev: Optional[torch.Tensor], grid: tuple[int, int],
                feats: torch.Tensor, cam_refs: torch.Tensor, visible: torch.Tensor,
                shapes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """See :meth:`BEVEncoder.forward` for the arguments."""
        refs = bev_cell_refs(grid, x.device).to(x.dtype).expand(x.shape[0], -1, -1).unsqueeze(2)  # [B, Y*X, 1, 2]
        x = self.norm1(x + self.drop(self.tsa(x, pos, prev_bev, grid, refs)))
        x = self.norm2(x + self.drop(self.sca(x + pos, feats, cam_refs, visible, shapes)))
        return self.norm3(x + self.ffn(x))


class BEVEncoder(nn.Module):
    """The stack of :class:`EncoderLayer`: BEV queries ``[B, Y*X, C]`` -> BEV features ``[B, Y*X, C]``."""

    def __init__(self, num_layers: int, channels: int, heads: int, levels: int, ffn_channels: int, dropout: float,
                 tsa_points: int, sca_points: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(channels, heads, levels, ffn_channels, dropout, tsa_points, sca_points)
                                    for _ in range(num_layers))

    def forward(self, queries: torch.Tensor, pos: torch.Tensor, prev_bev: Optional[torch.Tensor],
                grid: tuple[int, int], feats: torch.Tensor, cam_refs: torch.Tensor, visible: torch.Tensor,
                shapes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """Args:
            queries, pos: ``[B, Y*X, C]`` BEV queries and their positional embedding.
            prev_bev: ``[B, Y*X, C]`` the previous BEV aligned to this frame, or None.
            grid: (Y, X). feats: ``[B*N, S, C]`` camera features (levels flattened).
            cam_refs: ``[B, N, Y*X, R, 2]``, visible: ``[B, N, Y*X, R]`` from :func:`project_pillars`.
        """
        x = queries
        for layer in self.layers:
            x = layer(x, pos, prev_bev, grid, feats, cam_refs, visible, shapes)
        return x


class DecoderLayer(nn.Module):
    """Self-attention, deformable cross-attention into the BEV, FFN (post-norm); ``[B, Nq, C] -> [B, Nq, C]``."""

    def __init__(self, channels: int, heads: int, ffn_channels: int, dropout: float, points: int) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(channels, heads, dropout=dropout, batch_first=True)
        self.norm1 = nn.LayerNorm(channels)
        self.cross_attn = DeformableAttention(channels, heads, 1, points)
        self.norm2 = nn.LayerNorm(channels)
        self.ffn = FeedForward(channels, ffn_channels, dropout)
        self.norm3 = nn.LayerNorm(channels)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor, refs: torch.Tensor, bev: torch.Tensor,
                grid: tuple[int, int]) -> torch.Tensor:
        """``x``, ``pos`` ``[B, Nq, C]``; ``refs`` ``[B, Nq, 1, 2]`` normalised BEV (x, y); ``bev`` ``[B, Y*X, C]``."""
        q = x + pos
        x = self.norm1(x + self.drop(self.self_attn(q, q, x, need_weights=False)[0]))
        x = self.norm2(x + self.drop(self.cross_attn(x + pos, bev, refs, [grid])))
        return self.norm3(x + self.ffn(x))


class Decoder(nn.Module):
    """The stack of :class:`DecoderLayer` with iterative box refinement by the head's regression branches."""

    def __init__(self, num_layers: int, channels: int, heads: int, ffn_channels: int, dropout: float,
                 points: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(DecoderLayer(channels, heads, ffn_channels, dropout, points)
                                    for _ in range(num_layers))

    def forward(self, x: torch.Tensor, pos: torch.Tensor, refs: torch.Tensor, bev: torch.Tensor,
                grid: tuple[int, int], reg_branches: nn.ModuleList) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Object queries ``x`` / ``pos`` ``[B, Nq, C]``, initial references ``refs`` ``[B, Nq, 3]`` in [0, 1]
        (x, y over the BEV, z over ``z_range``) -> per layer ``(hidden [B, Nq, C], the references it used [B, Nq, 3])``."""
        hidden, used = [], []
        for layer, branch in zip(self.layers, reg_branches):
            x = layer(x, pos, refs[..., None, :2], bev, grid)
            hidden.append(x)
            used.append(refs)
            delta = branch(x)[..., :3]  # [B, Nq, 3] centre offsets in logit space
            refs = torch.sigmoid(delta + inverse_sigmoid(refs)).detach()
        return hidden, used
