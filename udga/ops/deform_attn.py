"""Multi-scale deformable attention (Deformable DETR, BEVFormer) in pure PyTorch.

Two implementations of the same function live here:

- :func:`deformable_attention`: the fast one, one ``grid_sample`` per feature level over every
  head, query and point at once. No compiled extension; device-agnostic and AMP-safe (it samples
  in the value's dtype and sums the weighted samples in at least float32).
- :func:`deformable_attention_reference`: the plain reference. For every level it finds the four
  neighbouring cells of each sampling location, gathers them by flat index and weighs them with the
  bilinear coefficients written out, so it shares no code with ``grid_sample``.

Shapes (``B`` batch, ``S = sum(H_l * W_l)`` value cells, ``M`` heads, ``Cd`` channels per head,
``Q`` queries, ``L`` levels, ``P`` points per level):

- ``value [B, S, M, Cd]``: the levels flattened row-major (``y`` then ``x``) and concatenated;
- ``shapes``: ``[(H_l, W_l)]`` of the ``L`` levels;
- ``locations [B, Q, M, L, P, 2]``: ``(x, y)`` normalised to ``[0, 1]`` over each level's extent,
  ``0`` the left / top edge, ``1`` the right / bottom edge; cell ``(r, c)`` has its centre at
  ``((c + 0.5) / W, (r + 0.5) / H)`` (``grid_sample``'s ``align_corners=False``);
- ``weights [B, Q, M, L, P]``: attention weights (softmax-ed by the caller);
- result ``[B, Q, M * Cd]``.

Samples outside a level are bilinear with zero padding (each missing neighbour contributes 0).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F

__all__ = ["deformable_attention", "deformable_attention_reference", "level_starts"]


def level_starts(shapes: Sequence[tuple[int, int]]) -> list[int]:
    """Offsets of each level in the flattened value axis ``S`` (length ``L + 1``, the last is ``S``)."""
    starts = [0]
    for h, w in shapes:
        starts.append(starts[-1] + int(h) * int(w))
    return starts


def _check(value: torch.Tensor, shapes: Sequence[tuple[int, int]], locations: torch.Tensor,
           weights: torch.Tensor) -> None:
    if value.dim() != 4 or locations.dim() != 6 or weights.dim() != 5:
        raise ValueError(f"deformable_attention expects value [B,S,M,Cd], locations [B,Q,M,L,P,2], weights "
                         f"[B,Q,M,L,P]; got {tuple(value.shape)}, {tuple(locations.shape)}, {tuple(weights.shape)}")
    B, S, M, _ = value.shape
    if level_starts(shapes)[-1] != S:
        raise ValueError(f"value has {S} cells, the level shapes {list(shapes)} give {level_starts(shapes)[-1]}")
    if locations.shape[-1] != 2 or locations.shape[:5] != weights.shape:
        raise ValueError(f"locations {tuple(locations.shape)} and weights {tuple(weights.shape)} disagree")
    if locations.shape[0] != B or locations.shape[2] != M or locations.shape[3] != len(shapes):
        raise ValueError(f"locations {tuple(locations.shape)} do not match B={B}, M={M}, L={len(shapes)}")


def deformable_attention(value: torch.Tensor, shapes: Sequence[tuple[int, int]], locations: torch.Tensor,
                         weights: torch.Tensor) -> torch.Tensor:
    """``sum_{l, p} weights[.., l, p] * bilinear(value_l, locations[.., l, p])`` per head; see the module docstring.

    Returns ``[B, Q, M * Cd]`` in the value's dtype.
    """
    _check(value, shapes, locations, weights)
    B, _, M, Cd = value.shape
    _, Q, _, L, P, _ = locations.shape
    starts = level_starts(shapes)
    grids = 2.0 * locations.to(value.dtype) - 1.0  # [B, Q, M, L, P, 2] in grid_sample's [-1, 1]
    sampled = []
    for lvl, (h, w) in enumerate(shapes):
        v = value[:, starts[lvl]:starts[lvl + 1]]  # [B, H*W, M, Cd]
        v = v.permute(0, 2, 3, 1).reshape(B * M, Cd, int(h), int(w))  # [B*M, Cd, H, W]
        g = grids[:, :, :, lvl].permute(0, 2, 1, 3, 4).reshape(B * M, Q, P, 2)  # [B*M, Q, P, 2]
        sampled.append(F.grid_sample(v, g, mode="bilinear", padding_mode="zeros", align_corners=False))  # [B*M, Cd, Q, P]
    stacked = torch.stack(sampled, dim=-2)  # [B*M, Cd, Q, L, P]
    attn = weights.permute(0, 2, 1, 3, 4).reshape(B * M, 1, Q, L, P)  # [B*M, 1, Q, L, P]
    acc = torch.promote_types(value.dtype, torch.float32)  # half / bfloat16 samples are summed in float32
    out = (stacked.to(acc) * attn.to(acc)).sum((-2, -1))  # [B*M, Cd, Q]
    return out.view(B, M * Cd, Q).transpose(1, 2).contiguous().to(value.dtype)  # [B, Q, M*Cd]


def _bilinear_reference(v: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Bilinear samples of one level ``v [B, M, H, W, Cd]`` at pixel coordinates ``x, y [B, M, K]``
    (cell centres at integers), zero outside -> ``[B, M, K, Cd]``."""
    B, M, H, W, Cd = v.shape
    flat = v.reshape(B, M, H * W, Cd)
    x0, y0 = torch.floor(x), torch.floor(y)
    out = torch.zeros(B, M, x.shape[-1], Cd, dtype=v.dtype, device=v.device)
    for dx in (0, 1):
        for dy in (0, 1):
            xi, yi = x0 + dx, y0 + dy  # [B, M, K] neighbour cell
            coef = (1.0 - (x - xi).abs()) * (1.0 - (y - yi).abs())  # [B, M, K] bilinear weight of the neighbour
            inside = (xi >= 0) & (xi <= W - 1) & (yi >= 0) & (yi <= H - 1)
            idx = (yi.clamp(0, H - 1) * W + xi.clamp(0, W - 1)).long()  # [B, M, K]
            gathered = torch.gather(flat, 2, idx[..., None].expand(-1, -1, -1, Cd))  # [B, M, K, Cd]
            out = out + gathered * (coef * inside.to(v.dtype))[..., None]
    return out


def deformable_attention_reference(value: torch.Tensor, shapes: Sequence[tuple[int, int]], locations: torch.Tensor,
                                   weights: torch.Tensor) -> torch.Tensor:
    """The plain reference of :func:`deformable_attention` (same arguments and result), level by level and
    point by point with the four bilinear neighbours written out."""
    _check(value, shapes, locations, weights)
    B, _, M, Cd = value.shape
    _, Q, _, L, P, _ = locations.shape
    starts = level_starts(shapes)
    out = torch.zeros(B, M, Q, Cd, dtype=value.dtype, device=value.device)
    for lvl, (h, w) in enumerate(shapes):
        v = value[:, starts[lvl]:starts[lvl + 1]].reshape(B, int(h), int(w), M, Cd).permute(0, 3, 1, 2, 4)  # [B, M, H, W, Cd]
        for p in range(P):
            loc = locations[:, :, :, lvl, p].permute(0, 2, 1, 3)  # [B, M, Q, 2] normalised (x, y)
            x = loc[..., 0] * w - 0.5  # [B, M, Q] pixel coordinates, cell centres at integers
            y = loc[..., 1] * h - 0.5
            samples = _bilinear_reference(v, x, y)  # [B, M, Q, Cd]
            out = out + samples * weights[:, :, :, lvl, p].permute(0, 2, 1)[..., None]
    return out.permute(0, 2, 1, 3).reshape(B, Q, M * Cd)  # [B, Q, M*Cd]
