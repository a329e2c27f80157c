"""The attention blocks of the BEVFormer-style detector: the FFN, deformable attention over one or more value
maps, temporal self-attention on the BEV and spatial cross-attention into the cameras.

Every block takes and returns ``[B, Q, C]`` token tensors; reference points are normalised ``(x, y)`` in
``[0, 1]`` of the map they sample (``udga.ops.deform_attn``'s convention). The residual connections and norms
are the layers' (``udga.models.bevformer_transformer``), so a block computes its branch only.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn

from udga.ops.deform_attn import deformable_attention

__all__ = ["FeedForward", "DeformableAttention", "TemporalSelfAttention", "SpatialCrossAttention"]


class FeedForward(nn.Module):
    """The transformer FFN ``[..., C] -> [..., C]``: Linear(C, F), ReLU, dropout, Linear(F, C), dropout.

    No residual: the layer adds it, so an adapter wrapped around this module computes Eq. 11's
    ``ffn(x) + φ_up(σ(φ_down(LN(x))))``.
    """

    def __init__(self, channels: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.fc1 = nn.Linear(channels, hidden)
        self.act = nn.ReLU(inplace=True)
        self.drop1 = nn.Dropout(dropout)
        self.fc2 = nn.Linear(hidden, channels)
        self.drop2 = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[..., C] -> [..., C]``."""
        return self.drop2(self.fc2(self.drop1(self.act(self.fc1(x)))))


class DeformableAttention(nn.Module):
    """Deformable attention of queries into ``V`` value maps of ``L`` levels, averaged over the ``V`` maps.

    Each query predicts, from its ``query_dims`` features, ``P`` offsets (in cells of each level) around each of
    its ``R`` reference points (``P`` a multiple of ``R``: point ``p`` belongs to reference ``p % R``) and
    attention weights softmax-ed over the ``L * P`` samples of each head and map.

    Args:
        channels: C. heads: M. levels: L. points: P. maps: V (2 for the temporal self-attention).
        query_dims: input width of the offset and weight projections (default C).
    """

    def __init__(self, channels: int, heads: int, levels: int, points: int, maps: int = 1,
                 query_dims: int | None = None) -> None:
        super().__init__()
        self.channels, self.heads, self.levels, self.points, self.maps = channels, heads, levels, points, maps
        qd = query_dims or channels
        self.sampling_offsets = nn.Linear(qd, maps * heads * levels * points * 2)
        self.attention_weights = nn.Linear(qd, maps * heads * levels * points)
        self.value_proj = nn.Linear(channels, channels)
        self.output_proj = nn.Linear(channels, channels)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Offsets start on rings around the reference (one direction per head), uniform weights."""
        nn.init.zeros_(self.sampling_offsets.weight)
        theta = torch.arange(self.heads, dtype=torch.float32) * (2.0 * math.pi / self.heads)
        grid = torch.stack([theta.cos(), theta.sin()], -1)  # [M, 2]
        grid = grid / grid.abs().max(-1, keepdim=True)[0]
        ring = torch.arange(1, self.points + 1, dtype=torch.float32).view(1, 1, -1, 1)  # [1, 1, P, 1]
        bias = grid.view(1, self.heads, 1, 1, 2) * ring.unsqueeze(0)  # [1, M, 1, P, 2]
        bias = bias.expand(self.maps, self.heads, self.levels, self.points, 2)
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(bias.reshape(-1))
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        for lin in (self.value_proj, self.output_proj):
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)

    def sample(self, query: torch.Tensor, value: torch.Tensor, refs: torch.Tensor,
               shapes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """The attention before ``output_proj``.

        Args:
            query: ``[B, Q, query_dims]``.
            value: ``[V*B, S, C]`` (map-major: ``value.view(V, B, S, C)``), the ``L`` levels flattened.
            refs: ``[B, Q, R, 2]`` normalised reference points (shared by the maps and levels).
        Returns:
            ``[B, Q, C]``, the mean over the ``V`` maps.
        """
        B, Q, _ = query.shape
        V, M, L, P = self.maps, self.heads, self.levels, self.points
        R = refs.shape[2]
        norm = refs.new_tensor([[w, h] for h, w in shapes])  # [L, 2] cells per unit (x, y)
        off = self.sampling_offsets(query).view(B, Q, V, M, L, P // R, R, 2) / norm.view(L, 1, 1, 2)
        loc = refs.view(B, Q, 1, 1, 1, 1, R, 2) + off  # [B, Q, V, M, L, P/R, R, 2]
        loc = loc.view(B, Q, V, M, L, P, 2).permute(2, 0, 1, 3, 4, 5, 6).flatten(0, 1)  # [V*B, Q, M, L, P, 2]
        attn = self.attention_weights(query).view(B, Q, V, M, L * P).softmax(-1)
        attn = attn.view(B, Q, V, M, L, P).permute(2, 0, 1, 3, 4, 5).flatten(0, 1)  # [V*B, Q, M, L, P]
        v = self.value_proj(value).view(V * B, value.shape[1], M, self.channels // M)  # [V*B, S, M, Cd]
        out = deformable_attention(v, shapes, loc.to(v.dtype), attn.to(v.dtype))  # [V*B, Q, C]
        return out.view(V, B, Q, self.channels).mean(0)

    def forward(self, query: torch.Tensor, value: torch.Tensor, refs: torch.Tensor,
                shapes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """:meth:`sample` then ``output_proj``: ``[B, Q, C]``."""
        return self.output_proj(self.sample(query, value, refs, shapes))


class TemporalSelfAttention(nn.Module):
    """BEV queries attend the previous BEV (aligned to the current frame) and themselves (BEVFormer's TSA).

    The offsets and weights come from ``[query + pos, previous BEV]``; without a previous BEV the queries stand in
    for it (BEVFormer's first frame).
    """

    def __init__(self, channels: int, heads: int, points: int) -> None:
        super().__init__()
        self.attn = DeformableAttention(channels, heads, 1, points, maps=2, query_dims=2 * channels)

    def forward(self, query: torch.Tensor, pos: torch.Tensor, prev_bev: torch.Tensor | None, grid: tuple[int, int],
                refs: torch.Tensor) -> torch.Tensor:
        """``query``, ``pos``, ``prev_bev`` ``[B, Y*X, C]``; ``grid`` (Y, X); ``refs`` ``[B, Y*X, 1, 2]`` -> ``[B, Y*X, C]``."""
        prev = query if prev_bev is None else prev_bev
        value = torch.cat([prev, query], 0)  # [2B, Y*X, C]: the previous BEV, then the current queries
        return self.attn(torch.cat([query + pos, prev], -1), value, refs, [grid])


class SpatialCrossAttention(nn.Module):
    """Each BEV query samples the cameras its pillar projects into and averages over those cameras.

    ``refs`` are the pillar's ``R`` reference points projected into every camera, normalised to the image;
    ``visible`` says which projections land in front of the camera and inside the image. A query takes the
    mean of its per-camera samples over the cameras that see at least one of its points (0 where none does).
    """

    def __init__(self, channels: int, heads: int, levels: int, points: int) -> None:
        super().__init__()
        self.attn = DeformableAttention(channels, heads, levels, points)

    def forward(self, query: torch.Tensor, feats: torch.Tensor, refs: torch.Tensor, visible: torch.Tensor,
                shapes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """Args:
            query: ``[B, Q, C]`` (with the positional embedding).
            feats: ``[B*N, S, C]`` image features of the ``L`` levels, camera-major within each sample.
            refs: ``[B, N, Q, R, 2]``; visible: bool ``[B, N, Q, R]``.
        Returns:
            ``[B, Q, C]``.
        """
        B, N, Q = refs.shape[:3]
        q = query.unsqueeze(1).expand(B, N, Q, query.shape[-1]).flatten(0, 1)  # [B*N, Q, C]
        sampled = self.attn.sample(q, feats, refs.flatten(0, 1), shapes).view(B, N, Q, -1)  # [B, N, Q, C]
        hit = visible.any(-1).to(sampled.dtype)  # [B, N, Q] cameras that see the query's pillar
        mean = (sampled * hit[..., None]).sum(1) / hit.sum(1).clamp(min=1.0)[..., None]  # [B, Q, C]
        return self.attn.output_proj(mean)
