"""Lift-splat voxel pooling: sum of depth x context over the frustum points of each BEV cell.

Three implementations of the same function live here:

- :func:`voxel_pool`: the fast one. It never forms the ``B*N*D*H*W*C`` outer product.
  The op is a sparse matrix product ``out[cell] = sum_p A[cell, p] * ctx[p]`` where ``A``
  has one entry ``depth[b, n, d, h, w]`` per frustum point, in row ``cell(point)`` and
  column ``pixel(point) = (b, n, h, w)``. The forward is a scatter of that matrix; the
  backward is a gather: ``grad_ctx`` is an ``embedding_bag`` over the D cells of each pixel
  weighted by depth, ``grad_depth`` is a per-point dot product ``grad_out[cell] . ctx[pixel]``
  computed in bounded chunks.
- :func:`voxel_pool_reference`: the dense, obviously correct reference (one-hot matrix).
- :func:`quick_cumsum_pool`: LSS's "QuickCumsum" (sort points by cell, cumulative sum,
  differences at run ends) with its custom backward, kept for the benchmark comparison.

Shapes: ``depth [B, N, D, H, W]``, ``context [B, N, C, H, W]``, ``coords [B, N, D, H, W, 2]``
(int64 ``(x cell, y cell)``), ``grid = (X, Y)``; the result is ``[B, C, Y, X]``. Points with
any coordinate outside ``[0, X) x [0, Y)`` (e.g. ``-1`` for points outside the z range) are
dropped.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["voxel_pool", "voxel_pool_reference", "quick_cumsum_pool", "flat_cell_index"]

# points per chunk of the per-point products (bounds the temporary memory to CHUNK * C floats)
_CHUNK_POINTS = 1 << 12


def _check(depth: torch.Tensor, context: torch.Tensor, coords: torch.Tensor, grid: tuple[int, int]) -> None:
    if depth.dim() != 5 or context.dim() != 5 or coords.dim() != 6:
        raise ValueError(
            f"voxel_pool expects depth [B,N,D,H,W], context [B,N,C,H,W], coords [B,N,D,H,W,2]; got "
            f"{tuple(depth.shape)}, {tuple(context.shape)}, {tuple(coords.shape)}"
        )
    B, N, D, H, W = depth.shape
    if context.shape[:2] != (B, N) or context.shape[3:] != (H, W):
        raise ValueError(f"context {tuple(context.shape)} does not match depth {tuple(depth.shape)} in B, N, H, W")
    if coords.shape != (B, N, D, H, W, 2):
        raise ValueError(f"coords {tuple(coords.shape)} must be {(B, N, D, H, W, 2)}")
    if coords.dtype not in (torch.int64, torch.int32):
        raise TypeError(f"coords must be an integer tensor (int64), got {coords.dtype}")
    if len(grid) != 2 or min(grid) <= 0:
        raise ValueError(f"grid must be (X, Y) with positive sizes, got {grid}")


def flat_cell_index(coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Flat output row of each point, ``b*Y*X + y*X + x``, or ``B*Y*X`` (a dummy row) when outside.

    Args:
        coords: [B, ..., 2] int (x cell, y cell).
        grid: (X, Y).
    Returns:
        int64 [B, ...].
    """
    X, Y = grid
    B = coords.shape[0]
    x, y = coords[..., 0].long(), coords[..., 1].long()
    inside = (x >= 0) & (x < X) & (y >= 0) & (y < Y)
    batch = torch.arange(B, device=coords.device).view(B, *([1] * (coords.dim() - 2)))
    flat = batch * (X * Y) + y * X + x
    return torch.where(inside, flat, torch.full_like(flat, B * X * Y))


class _VoxelPoolFn(torch.autograd.Function):
    """out [G+1, C] = scatter of depth x feats; rows are cells (+ one dummy), bags are pixels."""

    @staticmethod
    def forward(ctx, weights: torch.Tensor, feats: torch.Tensor, cells: torch.Tensor, num_rows: int) -> torch.Tensor:
        # weights [P, D] depth per point, feats [P, C] context per pixel, cells [P, D] output row
        P, D = weights.shape
        pix = torch.arange(P, device=feats.device).repeat_interleave(D)  # [P*D] column of each point
        indices = torch.stack([cells.reshape(-1), pix])  # [2, P*D]
        matrix = torch.sparse_coo_tensor(indices, weights.reshape(-1), (num_rows, P), check_invariants=False)
        out = torch.sparse.mm(matrix, feats)  # [G+1, C]
        ctx.save_for_backward(weights, feats, cells)
        return out

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        # a backward called inside an autocast region would run bmm in low precision: the sums stay fp32
        with torch.autocast(device_type=grad_out.device.type, enabled=False):
            return _VoxelPoolFn._backward(ctx, grad_out)

    @staticmethod
    def _backward(ctx, grad_out: torch.Tensor):
        weights, feats, cells = ctx.saved_tensors
        grad_out = grad_out.contiguous().to(feats.dtype)
        grad_w = grad_f = None
        if ctx.needs_input_grad[1]:
            # grad_feats[p] = sum_d w[p, d] * grad_out[cell[p, d]]   [P, C]
            grad_f = F.embedding_bag(cells, grad_out, mode="sum", per_sample_weights=weights)
        if ctx.needs_input_grad[0]:
            # grad_w[p, d] = grad_out[cell[p, d]] . feats[p], in chunks of pixels   [P, D]
            D = cells.shape[1]
            step = max(1, _CHUNK_POINTS // D)
            parts = []
            for s in range(0, cells.shape[0], step):
                g = grad_out.index_select(0, cells[s : s + step].reshape(-1)).view(-1, D, grad_out.shape[1])  # [p, D, C]
                parts.append(torch.bmm(g, feats[s : s + step, :, None])[..., 0])  # [p, D]
            grad_w = torch.cat(parts) if parts else weights.new_zeros(weights.shape)
        return grad_w, grad_f, None, None


def voxel_pool(depth: torch.Tensor, context: torch.Tensor, coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Sum of ``depth * context`` over the frustum points of each BEV cell.

    Args:
        depth: [B, N, D, H, W] per-point weights (depth probabilities).
        context: [B, N, C, H, W] per-pixel features.
        coords: [B, N, D, H, W, 2] int64 (x cell, y cell) of each point; outside -> dropped.
        grid: (X, Y) cells.
    Returns:
        [B, C, Y, X] BEV features (dtype of ``context``, computed in fp32 or better).
    """
    _check(depth, context, coords, grid)
    B, N, D, H, W = depth.shape
    C = context.shape[2]
    X, Y = grid
    dtype = torch.promote_types(torch.promote_types(depth.dtype, context.dtype), torch.float32)
    weights = depth.permute(0, 1, 3, 4, 2).reshape(B * N * H * W, D).to(dtype)  # [P, D]
    feats = context.permute(0, 1, 3, 4, 2).reshape(B * N * H * W, C).to(dtype)  # [P, C]
    cells = flat_cell_index(coords, grid).permute(0, 1, 3, 4, 2).reshape(B * N * H * W, D)  # [P, D]
    with torch.autocast(device_type=depth.device.type, enabled=False):
        out = _VoxelPoolFn.apply(weights.contiguous(), feats.contiguous(), cells.contiguous(), B * Y * X + 1)
    out = out[:-1].view(B, Y, X, C).permute(0, 3, 1, 2)  # [B, C, Y, X]
    return out.to(context.dtype).contiguous()


def voxel_pool_reference(depth: torch.Tensor, context: torch.Tensor, coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Dense reference of :func:`voxel_pool` (same arguments); forms the full outer product."""
    _check(depth, context, coords, grid)
    B, N, D, H, W = depth.shape
    C = context.shape[2]
    X, Y = grid
    points = depth[:, :, :, None] * context[:, :, None]  # [B, N, D, C, H, W]
    points = points.permute(0, 1, 2, 4, 5, 3).reshape(B, N * D * H * W, C)  # [B, P, C]
    cells = flat_cell_index(coords, grid) - torch.arange(B, device=depth.device).view(B, 1, 1, 1, 1) * (X * Y)
    cells = cells.reshape(B, -1)  # [B, P]; outside points land in row >= X*Y
    onehot = F.one_hot(cells.clamp(max=X * Y), X * Y + 1)[..., : X * Y].to(points.dtype)  # [B, P, X*Y]
    out = onehot.transpose(1, 2) @ points  # [B, X*Y, C]
    return out.view(B, Y, X, C).permute(0, 3, 1, 2)


class _QuickCumsum(torch.autograd.Function):
    """LSS's cumulative-sum trick: ``feats`` sorted by ``ranks``; keep the sum of each run."""

    @staticmethod
    def forward(ctx, feats: torch.Tensor, ranks: torch.Tensor):
        csum = feats.cumsum(0)  # [K, C]
        last = torch.ones(feats.shape[0], device=feats.device, dtype=torch.bool)
        last[:-1] = ranks[1:] != ranks[:-1]
        csum, kept_ranks = csum[last], ranks[last]
        sums = torch.cat([csum[:1], csum[1:] - csum[:-1]])  # [U, C]
        run_id = torch.cumsum(last, 0) - last.long()  # index of the run each sorted point belongs to
        ctx.save_for_backward(run_id)
        return sums, kept_ranks

    @staticmethod
    def backward(ctx, grad_sums: torch.Tensor, grad_ranks):
        (run_id,) = ctx.saved_tensors
        return grad_sums[run_id], None


def quick_cumsum_pool(depth: torch.Tensor, context: torch.Tensor, coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """LSS QuickCumsum pooling (same arguments and result as :func:`voxel_pool`), for benchmarks."""
    _check(depth, context, coords, grid)
    B, N, D, H, W = depth.shape
    C = context.shape[2]
    X, Y = grid
    points = depth[:, :, :, None] * context[:, :, None]  # [B, N, D, C, H, W] outer product
    points = points.permute(0, 1, 2, 4, 5, 3).reshape(-1, C)  # [P, C]
    ranks = flat_cell_index(coords, grid).reshape(-1)  # [P]
    keep = ranks < B * X * Y
    points, ranks = points[keep], ranks[keep]
    order = ranks.argsort()
    sums, kept = _QuickCumsum.apply(points[order], ranks[order])
    out = points.new_zeros(B * Y * X, C)
    out = out.index_put((kept,), sums)  # [B*Y*X, C]
    return out.view(B, Y, X, C).permute(0, 3, 1, 2)
