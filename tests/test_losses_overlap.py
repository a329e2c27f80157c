"""L_ov (Eq. 3-4) on the synthetic renderer's true depth: consistency, gradients, masks (far_tolerance), the robust
residuals (values, bounded influence, gradient signs), bad input."""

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


# ----------------------------------------------------------------------------- robust residuals, far_tolerance

E = 2.718281828459045  # e, so that c log(1 + r / c) is c at r = c (e - 1) and 2c at r = c (e^2 - 1)
LN2 = 0.6931471805599453


def test_robust_residuals_at_known_residuals():
    """Values worked out by hand (not through the formula the code uses): c = 0.1."""
    from udga.losses.overlap import robust_residual

    r = torch.tensor([0.0, 0.05, 0.1, 0.4, 0.1 * (E - 1), 0.1 * (E * E - 1)])
    torch.testing.assert_close(robust_residual(r, "none", 0.1), r)
    torch.testing.assert_close(robust_residual(r, "huber", 0.1), torch.tensor([0.0, 0.0125, 0.05, 0.35, 0.1218282, 0.5889056]))
    torch.testing.assert_close(robust_residual(r, "log", 0.1), torch.tensor([0.0, 0.0405465, 0.1 * LN2, 0.1609438, 0.1, 0.2]))
    torch.testing.assert_close(robust_residual(r, "truncated", 0.1), torch.tensor([0.0, 0.05, 0.1, 0.1, 0.1, 0.1]))
    for kind in ("huber", "log", "truncated"):
        with pytest.raises(ValueError, match="robust_scale"):
            robust_residual(r, kind, 0.0)
    with pytest.raises(ValueError, match="'none', 'huber', 'log' or 'truncated'"):
        robust_residual(r, "cauchy", 0.1)


def test_log_residual_has_bounded_influence_and_grows_sublinearly():
    """The derivative of c log(1 + r / c) is 1 / (1 + r / c): 1 at 0, 1/2 at c, 1/10 at 9c, 1/1000 at 999c, so
    relative to the plain residual's (1) a gross outlier's pull tends to 0; the value grows like log r."""
    from udga.losses.overlap import robust_residual

    c = 0.02
    r = torch.tensor([0.0, c, 9 * c, 99 * c, 999 * c], dtype=torch.float64, requires_grad=True)
    robust_residual(r, "log", c).sum().backward()
    torch.testing.assert_close(r.grad, torch.tensor([1.0, 0.5, 0.1, 0.01, 0.001], dtype=torch.float64))
    plain = torch.autograd.grad(robust_residual(r, "none", c).sum(), r)[0]
    assert plain.tolist() == [1.0] * 5
    ratio = (r.grad / plain).tolist()
    assert all(a > b for a, b in zip(ratio, ratio[1:])) and ratio[-1] < 1e-2  # the influence falls towards 0
    grid = torch.logspace(-4, 2, 61, dtype=torch.float64)
    f = robust_residual(grid, "log", c)
    assert bool((f <= grid).all()) and bool((f[1:] > f[:-1]).all())  # below the residual, still increasing
    per_unit = f / grid
    assert bool((per_unit[1:] < per_unit[:-1]).all())  # f(r) / r falls: sublinear growth
    assert float(robust_residual(torch.tensor(100 * c), "log", c)) == pytest.approx(c * math.log(101), rel=1e-6)
    assert float(robust_residual(torch.tensor(10000 * c), "log", c)) < 2.1 * float(robust_residual(torch.tensor(100 * c), "log", c))
    x = torch.tensor([0.05, 0.5, 5.0], requires_grad=True)  # huber: influence capped at 1; truncated: 0 beyond c
    robust_residual(x, "huber", 0.1).sum().backward()
    torch.testing.assert_close(x.grad, torch.tensor([0.5, 1.0, 1.0]))
    x.grad = None
    robust_residual(x, "truncated", 0.1).sum().backward()
    assert x.grad.tolist() == [1.0, 0.0, 0.0]


def _pair(depth_src: torch.Tensor, depth_dst: torch.Tensor, s: int = 8):
    """Two views of one camera (same K, T = identity) on h x w cells: each cell of i lands on the same cell of j,
    at depth D* = depth_src there, so the residual of a cell is depth_dst - depth_src at that cell."""
    from udga.losses.overlap import PairBatch

    h, w = depth_src.shape
    K = torch.tensor([[20.0, 0, (w // 2) * s + (s - 1) / 2], [0, 20.0, (h // 2) * s + (s - 1) / 2], [0, 0, 1]])
    ones = torch.ones(1, 1, h, w, dtype=torch.bool)
    return PairBatch(depth_src[None, None], depth_dst[None, None], ones, ones, K[None, None], K[None, None],
                     torch.eye(4)[None, None], torch.ones(1, 1, dtype=torch.bool), float(s))


@pytest.mark.parametrize("kind", ["none", "huber", "log", "truncated"])
def test_robust_gradients_pull_both_depths_together(kind):
    """Residual signs per column: view i 1 m behind, 0.5 m, right, 0.5 m and 1 m in front of view j (10 m). The
    gradient on i's depth has the sign of its error (a descent step moves it towards j), the one on j's depth the
    opposite sign; the log function pulls a 1 m error less than a 0.5 m one relative to the plain residual."""
    from udga.losses.overlap import expected_residuals

    err = torch.tensor([1.0, 0.5, 0.0, -0.5, -1.0])
    src = (10.0 + err).expand(5, 5).clone().requires_grad_(True)
    dst = torch.full((5, 5), 10.0, requires_grad=True)
    res, mask = expected_residuals(_pair(src, dst), "abs", 0.0, 0.0, 0.0, robust=kind, robust_scale=2.0)
    assert bool(mask[0, 0].reshape(5, 5)[1:-1, 1:-1].all())
    res[mask].sum().backward()
    g_src, g_dst = src.grad[1:-1], dst.grad[1:-1]  # interior rows (a border cell may fall outside by rounding)
    for col, e in enumerate(err.tolist()):
        if e == 0.0:
            continue
        assert bool((torch.sign(g_src[:, col]) == math.copysign(1.0, e)).all()), (kind, col, g_src[:, col])
        assert bool((torch.sign(g_dst[:, col]) == -math.copysign(1.0, e)).all()), (kind, col, g_dst[:, col])
    expected = {"none": [1.0, 1.0], "huber": [0.5, 0.25], "log": [1 / 1.5, 1 / 1.25], "truncated": [1.0, 1.0]}[kind]
    torch.testing.assert_close(g_src[:, [0, 1]], torch.tensor(expected).expand(3, 2), atol=1e-4, rtol=1e-4)


def test_far_tolerance_drops_only_what_j_sees_behind_the_point():
    """i at 10 m everywhere; j sees 9 m (closer: occlusion) in column 1, 11 m (farther: i's point in free space
    for j) in column 3. far_tolerance drops column 3 alone, below 10 %; the occlusion test drops column 1 alone."""
    from udga.losses.overlap import correspond, distribution_residuals, expected_residuals

    src = torch.full((5, 5), 10.0)
    dst = src.clone()
    dst[:, 1], dst[:, 3] = 9.0, 11.0
    inner = (slice(1, 4), slice(1, 4))

    def kept(occ: float, far: float) -> list[bool]:
        m = correspond(_pair(src, dst), occ, 0.0, far_tolerance=far).mask[0, 0].reshape(5, 5)[inner]
        assert bool((m == m[:1]).all())  # a column's cells agree
        return m[0].tolist()  # columns 1, 2, 3

    assert kept(0.0, 0.0) == [True, True, True]
    assert kept(0.0, 0.05) == [True, True, False]  # 11 > 1.05 * 10: dropped; 9 m is not a far violation
    assert kept(0.0, 0.15) == [True, True, True]  # 11 <= 1.15 * 10
    assert kept(0.05, 0.0) == [False, True, True]  # the opposite sign is the occlusion test's
    assert kept(0.05, 0.05) == [False, True, False]
    res, mask = expected_residuals(_pair(src, dst), "abs", 0.0, 0.0, 0.0, far_tolerance=0.05)
    res = res[0, 0].reshape(5, 5)[inner]
    assert res[:, 2].tolist() == [0.0] * 3 and res[:, 0].tolist() == pytest.approx([1.0] * 3, abs=1e-4)
    probs = torch.full((1, 1, 4, 5, 5), 0.25)  # the distribution form honours it too
    _, dmask = distribution_residuals(_pair(src, dst), probs, probs, (8.0, 12.0, 1.0), 0.0, 0.0, 0.0, far_tolerance=0.05)
    assert dmask[0, 0].reshape(5, 5)[inner][0].tolist() == [True, True, False]


def test_far_tolerance_on_a_rendered_frame():
    """At the true depth far_tolerance drops few pixels (depth edges); when camera 1 claims everything twice as far,
    the pairs into camera 1 see behind their points and are dropped, so far fewer pixels stay valid."""
    f = render_frame()
    farther = f["depth"].clone()
    farther[:, 1] *= 2.0

    def frac(depth: torch.Tensor, far: float) -> float:
        return float(make_losses(photometric=False, ov={"far_tolerance": far})(depth, **geometry(f), input_hw=(128, 352))["ov_valid_frac"])

    true_plain, true_far = frac(f["depth"], 0.0), frac(f["depth"], 0.15)
    assert true_far <= true_plain and true_far > 0.9 * true_plain, (true_plain, true_far)
    wrong_plain, wrong_far = frac(farther, 0.0), frac(farther, 0.15)
    assert wrong_far < 0.8 * wrong_plain, (wrong_plain, wrong_far)  # measured 0.071 against 0.099


def test_robust_overlap_keeps_every_pixel_and_tempers_an_outlier_patch():
    """The robust L_ov on a rendered frame: no robust function drops a pixel (the valid share is the plain one's),
    each lowers the value (f(r) <= r), with log the true depth stays far below any scale error of one camera, and a patch of camera 0
    claimed at 0.4 x its depth (free-space violations, relative residual 1.5) pulls a far smaller share of the
    gradient with log than without."""
    f = render_frame()
    kw = {"residual": "rel", "robust_scale": 0.02}
    depth = f["depth"].clone()
    depth[:, 0] *= 0.9
    plain = make_losses(photometric=False, ov=kw)(depth, **geometry(f), input_hw=(128, 352))
    for kind in ("huber", "log", "truncated"):
        out = make_losses(photometric=False, ov={**kw, "robust": kind})(depth, **geometry(f), input_hw=(128, 352))
        assert float(out["ov_valid_frac"]) == float(plain["ov_valid_frac"]), kind
        assert float(out["ov_raw"]) < float(plain["ov_raw"]), kind
    log = make_losses(photometric=False, ov={**kw, "robust": "log"})
    values = []
    for scale in (1.0, 0.95, 0.9, 0.8, 0.6):
        d = f["depth"].clone()
        d[:, 0] *= scale
        values.append(float(log(d, **geometry(f), input_hw=(128, 352))["ov_raw"]))
    assert values[0] < 0.01 * min(values[1:]), values  # not ordered beyond: the occlusion test drops more as it grows

    def patch_share(kind: str) -> float:
        d = f["depth"].clone()
        d[0, 0, 4:16, 0:8] *= 0.4  # where camera 0 overlaps its left neighbour
        d.requires_grad_(True)
        make_losses(photometric=False, ov={**kw, "robust": kind})(d, **geometry(f), input_hw=(128, 352))["loss_ov"].backward()
        g = d.grad.abs()
        return float(g[0, 0, 4:16, 0:8].sum() / g.sum())

    share_none, share_log = patch_share("none"), patch_share("log")
    assert share_none > 0.01 and share_log < 0.1 * share_none, (share_none, share_log)  # measured 0.053 and 0.0007
