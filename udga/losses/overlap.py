"""Overlap depth constraint L_ov (Eq. 3-4), batched over ordered view pairs (i -> j).

For every depth cell p_i of view i (depth-map resolution), Eq. 3 gives the pixel
p*_{i->j} and the depth D*_{i->j} of the same 3D point in view j. Two forms:

``expected`` (default)
    residual = |D_j<p*> - D*| (metres, ``abs``) or that over D* (``rel``), where
    D_j<p*> is the bilinear sample of view j's depth. The map is sampled as *inverse*
    depth and inverted back: inverse depth is affine in the pixel on a plane, so the
    sample is exact on planar surfaces, and true depth gives a zero residual away from
    edges. Gradients reach D_i (through D* and p*) and D_j (through the sample).

``distribution``
    BCE between view j's depth distribution at p* (bilinear, detached: the target) and
    view i's distribution *reprojected into j's bins*: along the ray of p_i, the bin
    centre d_k of i lies at z_j = a d_k + b in view j (a, b from the calibration), so
    i's mass of bin k is split linearly onto j's two neighbouring bins (clamped to the
    range). The correspondence p* comes from the (detached) expected depth of i. The BCE
    is averaged over bins (L_d of the detector sums them), hence λ_ov ~ 30 for this form.
    Gradients reach i's logits; the symmetric pair (j -> i) reaches j's.

``logits`` (the released code's form, ``logits_residuals``)
    every frustum point of i (cell, bin) reprojected into j's nearest cell and bin; SmoothL1 between
    the moved per-bin logits and j's logits there. No occlusion or edge mask.

Masks (both forms): the source cell is valid (finite, > 0), off depth edges and in front
of j; p* lies inside j's depth map with all four neighbours valid and off depth edges
(bilinear samples across an edge mix two surfaces; see ``planar_cells``); and the point
is not occluded in j:
a pixel is dropped when j sees a surface clearly closer (D_j<p*> < (1 - tol) D*). The
opposite sign (j sees *behind* a point i claims) is a free-space violation for a wrong depth,
but at the true depth it also arises at depth edges and on moving objects: ``far_tolerance``
optionally drops it too (D_j<p*> > (1 + far_tol) D*). ``max_rel_diff`` optionally drops gross
outliers of either sign; the expected form's ``robust`` function bounds their influence instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from torch import Tensor

from udga.losses.warp import cell_centres, inside, reproject, sample_at

__all__ = ["PairBatch", "planar_cells", "correspond", "robust_residual", "expected_residuals", "distribution_residuals",
           "logits_residuals"]


@dataclass
class PairBatch:
    """Per-pair tensors gathered for P ordered pairs (src i -> dst j).

    depth_src / depth_dst: [B, P, h, w] sanitised depth (1.0 where invalid);
    valid_src / valid_dst: [B, P, h, w] bool; K_src / K_dst: [B, P, 3, 3] augmented
    intrinsics (input pixels); T: [B, P, 4, 4] src camera -> dst camera;
    pair_valid: [B, P] bool (both views usable in this sample); stride: input pixels per cell.
    """

    depth_src: Tensor
    depth_dst: Tensor
    valid_src: Tensor
    valid_dst: Tensor
    K_src: Tensor
    K_dst: Tensor
    T: Tensor
    pair_valid: Tensor
    stride: float


@dataclass
class Correspondence:
    """Where the cells of i land in j: cells [B, P, M, 2] (map coords of j), z [B, P, M] (D*),
    ray_z [B, P, M], d_dst [B, P, M] (D_j<p*>), mask [B, P, M] bool (occlusion mask included)."""

    cells: Tensor
    z: Tensor
    ray_z: Tensor
    d_dst: Tensor
    mask: Tensor


def planar_cells(depth: Tensor, tolerance: float) -> Tensor:
    """Cells [B, P, h, w] whose inverse depth is locally affine (no depth edge), bool.

    Inverse depth is affine in the pixel on a plane, so its second differences vanish there;
    a cell is flagged as an edge when |second difference| along rows or columns exceeds
    ``tolerance`` times its inverse depth. Border cells copy their neighbour's verdict.
    """
    inv = 1.0 / depth  # [B, P, h, w]
    B, P, h, w = inv.shape
    curv = torch.zeros_like(inv)
    if w >= 3:
        dx = (inv[..., :-2] - 2 * inv[..., 1:-1] + inv[..., 2:]).abs()  # [B, P, h, w-2]
        curv = torch.maximum(curv, torch.cat([dx[..., :1], dx, dx[..., -1:]], -1))
    if h >= 3:
        dy = (inv[..., :-2, :] - 2 * inv[..., 1:-1, :] + inv[..., 2:, :]).abs()  # [B, P, h-2, w]
        curv = torch.maximum(curv, torch.cat([dy[..., :1, :], dy, dy[..., -1:, :]], -2))
    return curv <= tolerance * inv


def correspond(pb: PairBatch, occlusion_tolerance: float, max_rel_diff: float, edge_tolerance: float = 0.0, eps: float = 1e-3,
               far_tolerance: float = 0.0) -> Correspondence:
    """Eq. 3 at every cell of the source views plus the validity / occlusion (both ways) / depth-edge masks."""
    B, P, h, w = pb.depth_src.shape
    s = pb.stride
    uv = cell_centres(h, w, s, pb.depth_src.device)  # [M, 2] input pixels
    d_src = pb.depth_src.reshape(B, P, h * w)  # [B, P, M]
    uv_j, z, ray_z = reproject(uv, d_src, pb.K_src, pb.K_dst, pb.T, eps)
    cells = (uv_j - (s - 1) / 2) / s  # [B, P, M, 2] map coordinates of view j
    inv_dst = sample_at((1.0 / pb.depth_dst)[:, :, None], cells)[:, :, 0]  # [B, P, M]
    d_dst = 1.0 / inv_dst.clamp(min=1e-6)
    with torch.no_grad():
        usable = pb.valid_dst & planar_cells(pb.depth_dst, edge_tolerance) if edge_tolerance > 0 else pb.valid_dst
        dst_ok = sample_at(usable.float()[:, :, None], cells)[:, :, 0] > 1 - 1e-4
        src_ok = pb.valid_src & planar_cells(pb.depth_src, edge_tolerance) if edge_tolerance > 0 else pb.valid_src
        mask = src_ok.reshape(B, P, h * w) & pb.pair_valid[..., None] & (z > eps) & inside(cells, (h, w)) & dst_ok
        if occlusion_tolerance > 0:
            mask &= d_dst >= (1 - occlusion_tolerance) * z
        if far_tolerance > 0:
            mask &= d_dst <= (1 + far_tolerance) * z
        if max_rel_diff > 0:
            mask &= (d_dst - z).abs() <= max_rel_diff * z.clamp(min=eps)
    return Correspondence(cells, z, ray_z, d_dst, mask)


def robust_residual(r: Tensor, kind: str, scale: float) -> Tensor:
    """A non-negative residual ``r`` through the robust function ``kind`` of scale ``c = scale``:
    ``none`` r; ``huber`` r^2 / 2c below c, r - c / 2 above; ``log`` c log(1 + r / c) (about r below c,
    the influence of a large residual falls as 1 / (1 + r / c)); ``truncated`` min(r, c) (a gross outlier costs
    c and stays in the mean: unlike a mask, moving a pixel into it lowers nothing)."""
    if kind == "none":
        return r
    if scale <= 0:
        raise ValueError(f"loss.overlap.robust_scale must be > 0 with robust={kind!r}, got {scale}")
    if kind == "huber":
        return torch.where(r <= scale, 0.5 * r * r / scale, r - 0.5 * scale)
    if kind == "log":
        return scale * torch.log1p(r / scale)
    if kind == "truncated":
        return r.clamp(max=scale)
    raise ValueError(f"loss.overlap.robust must be 'none', 'huber', 'log' or 'truncated', got {kind!r}")


def expected_residuals(pb: PairBatch, residual: str, occlusion_tolerance: float, max_rel_diff: float, edge_tolerance: float,
                       far_tolerance: float = 0.0, robust: str = "none", robust_scale: float = 0.1) -> tuple[Tensor, Tensor]:
    """Expected-depth L_ov residuals [B, P, M] (h*w cells of i) and their mask [B, P, M]."""
    c = correspond(pb, occlusion_tolerance, max_rel_diff, edge_tolerance, far_tolerance=far_tolerance)
    diff = (c.d_dst - c.z).abs()
    if residual == "rel":
        diff = diff / c.z.clamp(min=1e-3)
    elif residual != "abs":
        raise ValueError(f"loss.overlap.residual must be 'abs' or 'rel', got {residual!r}")
    diff = robust_residual(diff, robust, robust_scale)
    return torch.where(c.mask, diff, torch.zeros_like(diff)), c.mask


def _reproject_distribution(probs_src: Tensor, ray_z: Tensor, t_z: Tensor, bins: tuple[float, float, float]) -> Tensor:
    """Distribution of i [B, P, D, M] moved into j's bins along each ray -> [B, P, D, M].

    Bin k of i (centre d_k) sits at z_j = ray_z * d_k + t_z in view j; its mass goes to j's
    bins floor(f) and floor(f) + 1 with linear weights, f = (z_j - dmin) / step - 0.5,
    clamped to [0, D - 1].
    """
    dmin, _, step = bins
    D = probs_src.shape[2]
    centres = dmin + (torch.arange(D, device=probs_src.device, dtype=torch.float32) + 0.5) * step  # [D]
    z_k = ray_z[:, :, None, :] * centres[None, None, :, None] + t_z[:, :, None, None]  # [B, P, D, M]
    f = ((z_k - dmin) / step - 0.5).clamp(0, D - 1)
    lo = f.floor().clamp(max=D - 2)
    w_hi = f - lo  # [B, P, D, M] in [0, 1]
    lo = lo.long()
    out = torch.zeros_like(probs_src).scatter_add(2, lo, probs_src * (1 - w_hi))
    return out.scatter_add(2, lo + 1, probs_src * w_hi)


def distribution_residuals(
    pb: PairBatch, probs_src: Tensor, probs_dst: Tensor, bins: tuple[float, float, float],
    occlusion_tolerance: float, max_rel_diff: float, edge_tolerance: float, eps: float = 1e-4, far_tolerance: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """Distribution-form L_ov residuals [B, P, M] (BCE averaged over bins) and mask [B, P, M].

    Args:
        pb: pairs; its depths (expected depths) only place the correspondence (detached).
        probs_src, probs_dst: [B, P, D, h, w] depth-bin probabilities of i and j.
        bins: (dmin, dmax, step); bin k centre dmin + (k + 0.5) step.
    """
    B, P, D, h, w = probs_src.shape
    if D < 2:
        raise ValueError(f"the distribution form of L_ov needs at least 2 depth bins, got {D}")
    with torch.no_grad():
        detached = PairBatch(pb.depth_src.detach(), pb.depth_dst.detach(), pb.valid_src, pb.valid_dst, pb.K_src, pb.K_dst, pb.T, pb.pair_valid, pb.stride)
        c = correspond(detached, occlusion_tolerance, max_rel_diff, edge_tolerance, far_tolerance=far_tolerance)
        target = sample_at(probs_dst.detach(), c.cells)  # [B, P, D, M]
    moved = _reproject_distribution(probs_src.reshape(B, P, D, h * w), c.ray_z, pb.T[..., 2, 3], bins)
    moved = moved.clamp(eps, 1 - eps)
    bce = -(target * moved.log() + (1 - target) * (1 - moved).log()).mean(2)  # [B, P, M]
    return torch.where(c.mask, bce, torch.zeros_like(bce)), c.mask


def logits_residuals(pb: PairBatch, logits_src: Tensor, logits_dst: Tensor, bins: tuple[float, float, float],
                     beta: float = 1.0, scale_src: Optional[Tensor] = None, scale_dst: Optional[Tensor] = None,
                     eps: float = 1e-3) -> tuple[Tensor, Tensor]:
    """The released code's L_ov (``get_stereo_depth_loss``): per-bin logits of i moved into j's frustum,
    SmoothL1 against j's logits there. Residuals [B, P, M] and mask [B, P, M] over the cells of **j**.

    Every frustum point of i (cell p, bin k at its centre d_k) is reprojected into j (Eq. 3 with depth d_k);
    it lands in j's nearest cell (rounded) and the bin holding its depth z_j. Its logit goes there; points
    landing in one voxel of j are averaged (the released code keeps one of them, unordered). The residual
    of a cell of j is the SmoothL1 (``beta``) of the voxels that received a logit, averaged over them.
    Gradients reach both sides (the released SmoothL1 path does not detach j). No occlusion test and no
    depth edges: the released code has neither (the depths only enter through the bins).

    Args:
        pb: pairs (only the calibration, validity and stride are used, not the depths).
        logits_src, logits_dst: [B, P, D, h, w] depth-bin logits of i and j.
        bins: (dmin, dmax, step); bin k holds [dmin + k step, dmin + (k + 1) step).
        scale_src, scale_dst: [B, P] k of focal depth normalisation (a bin holding n is n / k metres); None: metres.
    """
    B, P, D, h, w = logits_src.shape
    M = h * w
    dmin, _, step = bins
    s = pb.stride
    centres = dmin + (torch.arange(D, device=logits_src.device, dtype=torch.float32) + 0.5) * step  # [D]
    uv = cell_centres(h, w, s, logits_src.device).repeat(D, 1)  # [D*M, 2] (bin-major)
    depth = centres.repeat_interleave(M).expand(B, P, D * M)  # [B, P, D*M]
    if scale_src is not None:
        depth = depth / scale_src.float()[..., None]  # metres
    with torch.no_grad():
        uv_j, z, _ = reproject(uv, depth, pb.K_src, pb.K_dst, pb.T, eps)
        col = torch.round((uv_j[..., 0] - (s - 1) / 2) / s)
        row = torch.round((uv_j[..., 1] - (s - 1) / 2) / s)
        k = torch.floor(((z if scale_dst is None else z * scale_dst.float()[..., None]) - dmin) / step)
        src_ok = pb.valid_src.reshape(B, P, 1, M).expand(B, P, D, M).reshape(B, P, D * M)
        ok = (src_ok & pb.pair_valid[..., None] & (z > eps) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
              & (k >= 0) & (k < D))
        voxel = torch.where(ok, (k * M + row * w + col).long(), torch.zeros_like(k, dtype=torch.long))  # [B, P, D*M] into j's D*M
        count = torch.zeros(B, P, D * M, device=logits_src.device).scatter_add_(2, voxel, ok.float())
    moved = torch.zeros(B, P, D * M, device=logits_src.device, dtype=torch.float32)
    moved = moved.scatter_add(2, voxel, torch.where(ok, logits_src.float().reshape(B, P, D * M), torch.zeros_like(moved)))
    hit = count > 0  # [B, P, D*M] voxels of j that received a logit
    moved = moved / count.clamp(min=1.0)
    loss = torch.nn.functional.smooth_l1_loss(moved, logits_dst.float().reshape(B, P, D * M), reduction="none", beta=beta)
    hit = hit.reshape(B, P, D, M)
    per_cell = torch.where(hit, loss.reshape(B, P, D, M), torch.zeros_like(loss).reshape(B, P, D, M)).sum(2)  # [B, P, M]
    n = hit.sum(2)
    mask = (n > 0) & pb.valid_dst.reshape(B, P, M)
    return torch.where(mask, per_cell / n.clamp(min=1), torch.zeros_like(per_cell)), mask
