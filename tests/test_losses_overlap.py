"""L_ov (Eq. 3-4) on the synthetic renderer's true depth: consistency, gradients, masks, bad input."""

from __future__ import annotations

import math

import pytest
import torch

from test_losses_scene import BINS, geometry, make_losses, render_frame
from udga.losses.reduce import masked_mean, min_over_sources


def _ov(losses, f, depth, **kw) -> float:
    return float(losses(depth, **geometry(f), images=f["images"], **kw)["ov_raw"])


@pytest.mark.parametrize("rig", ["nusc", "waymo"])
def test_true_depth_is_consistent_and_scaling_one_camera_raises_the_loss(rig):
    f = render_frame(rig)
    losses = make_losses(photometric=False)
    values = []
    for scale in (1.0, 0.95, 0.9, 0.8):
        depth = f["depth"].clone()
        depth[:, 0] *= scale
        values.append(_ov(losses, f, depth))
    assert values[0] < 2e-3 * values[-1], values  # not 0: bilinear samples straddle the depth edges of the cars
    assert values[0] < values[1] < values[2] < values[3], values


def _logits_from_depth(depth: torch.Tensor, sharp: float = 4.0) -> torch.Tensor:
    """Depth-bin logits [B, N, D, h, w] peaked at the given depth (sky -> far bins)."""
    dmin, dmax, step = BINS
    D = round((dmax - dmin) / step)
    centres = dmin + (torch.arange(D) + 0.5) * step
    d = torch.where(depth > 0, depth, torch.full_like(depth, dmax)).clamp(dmin, dmax)
    return -sharp * ((d[:, :, None] - centres[None, None, :, None, None]) / step) ** 2


@pytest.mark.parametrize("form", ["expected", "distribution"])
def test_gradients_reach_both_cameras_depth_logits(form):
    f = render_frame()
    logits = _logits_from_depth(f["depth"] * 0.9).requires_grad_(True)
    dmin, _, step = BINS
    centres = dmin + (torch.arange(logits.shape[2]) + 0.5) * step
    depth = (logits.softmax(2) * centres[None, None, :, None, None]).sum(2)  # expected depth [B, N, h, w]
    losses = make_losses(photometric=False, ov={"form": form}, pairs={"temporal": False})
    out = losses(depth, **geometry(f), images=f["images"], depth_logits=logits)
    out["loss_ov"].backward()
    per_camera = logits.grad.abs().sum(dim=(0, 2, 3, 4))  # [N]
    assert torch.isfinite(logits.grad).all()
    assert (per_camera > 0).all(), per_camera  # every camera of the ring is in a pair: both ends get gradients


def test_distribution_form_prefers_consistent_distributions():
    f = render_frame()
    losses = make_losses(photometric=False, ov={"form": "distribution"})
    vals = []
    for scale in (1.0, 0.8):
        depth = f["depth"].clone()
        depth[:, 0] *= scale
        vals.append(_ov(losses, f, depth, depth_logits=_logits_from_depth(depth)))
    assert vals[0] < vals[1], vals


def test_nonfinite_depth_is_masked_and_counted():
    f = render_frame()
    depth = f["depth"].clone().requires_grad_(False)
    depth[0, 0, 5:8, 10:20] = float("nan")
    depth[0, 1, 0, :4] = float("inf")
    depth = depth.requires_grad_(True)
    out = make_losses()(depth, **geometry(f), images=f["images"])
    assert int(out["nonfinite_depth"]) == 3 * 10 + 4
    (out["loss_ov"] + out["loss_p"]).backward()
    assert math.isfinite(float(out["ov_raw"])) and math.isfinite(float(out["p_raw"]))
    assert torch.isfinite(depth.grad).all() and float(depth.grad[0, 0, 5:8, 10:20].abs().sum()) == 0.0


def test_occluded_points_are_masked_but_free_space_violations_are_not():
    f = render_frame()
    losses = make_losses(photometric=False)
    closer, farther = f["depth"].clone(), f["depth"].clone()
    closer[:, 1] *= 0.5  # camera 1 sees everything much closer: i -> 1 occluded (masked), 1 -> j violations
    farther[:, 1] *= 2.0
    base = float(losses(f["depth"], **geometry(f), input_hw=(128, 352))["ov_valid_frac"])
    out_c = losses(closer, **geometry(f), input_hw=(128, 352))
    assert float(out_c["ov_valid_frac"]) < base  # the occluded direction is dropped ...
    assert float(out_c["ov_raw"]) > 1.0  # ... the other one still penalises the error
    assert float(losses(farther, **geometry(f), input_hw=(128, 352))["ov_raw"]) > 1.0


def test_min_over_sources_picks_the_smallest_valid_residual():
    res = torch.tensor([[[1.0, 5.0, 2.0], [3.0, 4.0, 9.0], [7.0, 7.0, 7.0]]])  # [B=1, P=3, M=3]
    mask = torch.tensor([[[True, True, False], [True, False, False], [True, True, True]]])
    best, ok = min_over_sources(res, mask, src=[0, 0, 1])  # pairs 0, 1 start at view 0, pair 2 at view 1
    assert best.tolist() == [[[1.0, 5.0, 0.0], [7.0, 7.0, 7.0]]]
    assert ok.tolist() == [[[True, True, False], [True, True, True]]]
    assert float(masked_mean(best, ok)) == pytest.approx((1 + 5 + 21) / 5)


def test_bad_shapes_name_the_key():
    f = render_frame()
    geo = geometry(f)
    geo["cam2ego"] = geo["cam2ego"][:, :5]
    with pytest.raises(ValueError, match="cam2ego"):
        make_losses()(f["depth"], **geo, images=f["images"])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        make_losses()(f["depth"], **geometry(f), images=f["images"] * 255)
    with pytest.raises(ValueError, match="depth_logits"):
        make_losses(ov={"form": "distribution"})(f["depth"], **geometry(f), images=f["images"])


def test_distribution_reprojection_moves_mass_along_the_ray():
    from udga.losses.overlap import _reproject_distribution

    D = 112
    probs = torch.zeros(1, 1, D, 2)
    probs[0, 0, 10, :] = 1.0  # bin 10: centre 2 + 10.5 * 0.5 = 7.25 m
    ray_z = torch.ones(1, 1, 2)  # camera j looks along i's axis ...
    t_z = torch.tensor([[1.0]])  # ... from 1 m behind: z_j = d + 1
    moved = _reproject_distribution(probs, ray_z, t_z, BINS)
    assert moved[0, 0, 12].tolist() == [1.0, 1.0] and float(moved.sum()) == pytest.approx(2.0)
    half = _reproject_distribution(probs, ray_z, torch.tensor([[0.25]]), BINS)  # half a bin: split evenly
    assert half[0, 0, 10:12, 0].tolist() == pytest.approx([0.5, 0.5])


def test_outlier_cut_and_min_over_sources_options():
    f = render_frame()
    depth = f["depth"].clone()
    depth[:, 0] *= 0.8
    base = make_losses(photometric=False)(depth, **geometry(f), input_hw=(128, 352))
    cut = make_losses(photometric=False, ov={"max_rel_diff": 0.1})(depth, **geometry(f), input_hw=(128, 352))
    assert float(cut["ov_valid_frac"]) < float(base["ov_valid_frac"]) and float(cut["ov_raw"]) < float(base["ov_raw"])
    mos = make_losses(photometric=False, ov={"min_over_sources": True})
    true_v = float(mos(f["depth"], **geometry(f), input_hw=(128, 352))["ov_raw"])
    wrong_v = float(mos(depth, **geometry(f), input_hw=(128, 352))["ov_raw"])
    assert true_v < 1e-3 * wrong_v


def _logits_pair(T: torch.Tensor, h: int = 3, w: int = 5, s: int = 8) -> tuple:
    """Two cameras with one K at h x w cells of stride s (principal point on the centre cell), src -> dst ``T``."""
    from udga.losses.overlap import PairBatch

    K = torch.tensor([[20.0, 0, (w // 2) * s + (s - 1) / 2], [0, 20.0, (h // 2) * s + (s - 1) / 2], [0, 0, 1]])
    ones = torch.ones(1, 1, h, w)
    return PairBatch(ones, ones, ones.bool(), ones.bool(), K[None, None], K[None, None], T[None, None], torch.ones(1, 1, dtype=torch.bool), float(s))


def _logits_reference(pb, ls: torch.Tensor, ld: torch.Tensor, bins) -> torch.Tensor:
    """The logits form by loops: every (cell, bin) of i to j's nearest cell and depth bin, voxels averaged."""
    import numpy as np

    D, h, w = ls.shape
    dmin, _, step = bins
    K, T, s = pb.K_src[0, 0].double().numpy(), pb.T[0, 0].double().numpy(), pb.stride
    acc, cnt = np.zeros((D, h, w)), np.zeros((D, h, w))
    for k in range(D):
        for r in range(h):
            for c in range(w):
                p = np.linalg.inv(K) @ np.array([c * s + (s - 1) / 2, r * s + (s - 1) / 2, 1.0]) * (dmin + (k + 0.5) * step)
                q = T[:3, :3] @ p + T[:3, 3]
                u = K @ q / q[2]
                cc, rr, kk = round((u[0] - (s - 1) / 2) / s), round((u[1] - (s - 1) / 2) / s), int(np.floor((q[2] - dmin) / step))
                if 0 <= cc < w and 0 <= rr < h and 0 <= kk < D:
                    acc[kk, rr, cc] += float(ls[k, r, c])
                    cnt[kk, rr, cc] += 1
    moved = torch.tensor(acc / np.maximum(cnt, 1), dtype=torch.float32)
    loss = torch.nn.functional.smooth_l1_loss(moved, ld, reduction="none")
    hit = torch.tensor(cnt > 0)
    return torch.where(hit, loss, torch.zeros_like(loss)).sum(0) / hit.sum(0).clamp(min=1)


@pytest.mark.parametrize("shift", [0.0, 1.0, 2.5])
def test_logits_form_moves_each_bin_to_the_neighbours_voxel(shift):
    """Two cameras on one axis, the second ``shift`` m behind: bin k of i lands in j's bin k + shift at the
    centre cell; the residual map equals the loop reference, and is 0 where j's logits are i's moved ones."""
    from udga.losses.overlap import logits_residuals

    bins = (2.0, 10.0, 1.0)
    T = torch.eye(4)
    T[2, 3] = shift
    pb = _logits_pair(T)
    torch.manual_seed(0)
    ls, ld = torch.randn(8, 3, 5) * 3, torch.randn(8, 3, 5) * 3
    res, mask = logits_residuals(pb, ls[None, None], ld[None, None], bins)
    ref = _logits_reference(pb, ls, ld, bins)
    torch.testing.assert_close(res[0, 0].reshape(3, 5), ref, atol=1e-5, rtol=1e-5)
    assert bool(mask[0, 0].reshape(3, 5)[1, 2])
    if shift == 1.0:  # j's centre cell holds i's logits one bin later: zero residual there
        ld2 = ld.clone()
        ld2[1:, 1, 2] = ls[:-1, 1, 2]
        res2, _ = logits_residuals(pb, ls[None, None], ld2[None, None], bins)
        assert float(res2[0, 0].reshape(3, 5)[1, 2]) == pytest.approx(0.0, abs=1e-6)
        ls.requires_grad_(True)
        ld.requires_grad_(True)
        out, m = logits_residuals(pb, ls[None, None], ld[None, None], bins)
        out[m].sum().backward()
        assert ls.grad.abs().sum() > 0 and ld.grad.abs().sum() > 0  # both sides train, as in the released code


def test_logits_form_under_focal_normalisation_moves_bins_in_metres():
    """Bins holding n = d k (k = 2 in both views): a 0.25 m shift along the axis is one bin of j (half a bin in metres)."""
    from udga.losses.overlap import logits_residuals

    bins = (2.0, 10.0, 1.0)
    T = torch.eye(4)
    T[2, 3] = 0.25
    pb = _logits_pair(T)
    torch.manual_seed(1)
    ls = torch.randn(8, 3, 5)
    ld = torch.randn(8, 3, 5)
    ld[1:, 1, 2] = ls[:-1, 1, 2]
    two = torch.full((1, 1), 2.0)
    res, mask = logits_residuals(pb, ls[None, None], ld[None, None], bins, 1.0, two, two)
    assert bool(mask[0, 0].reshape(3, 5)[1, 2]) and float(res[0, 0].reshape(3, 5)[1, 2]) == pytest.approx(0.0, abs=1e-6)
    metric, _ = logits_residuals(pb, ls[None, None], ld[None, None], bins)  # the same logits read as metres: not aligned
    assert float(metric[0, 0].reshape(3, 5)[1, 2]) > 0.05


def test_robust_residuals_by_hand():
    from udga.losses.overlap import robust_residual

    r = torch.tensor([0.0, 0.05, 0.1, 0.4])
    torch.testing.assert_close(robust_residual(r, "none", 0.1), r)
    torch.testing.assert_close(robust_residual(r, "huber", 0.1), torch.tensor([0.0, 0.0125, 0.05, 0.35]))
    torch.testing.assert_close(robust_residual(r, "log", 0.1), 0.1 * torch.log1p(r / 0.1))
    torch.testing.assert_close(robust_residual(r, "truncated", 0.1), torch.tensor([0.0, 0.05, 0.1, 0.1]))
    with pytest.raises(ValueError, match="robust_scale"):
        robust_residual(r, "log", 0.0)
