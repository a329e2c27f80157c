"""L_p (Eq. 5): signal across adjacent synthetic cameras, SSIM definition, resolution and masks."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from test_losses_scene import geometry, make_losses, render_frame
from udga.losses.photometric import SSIM_C1, SSIM_C2, photometric_error, photometric_error_reference, ssim_dissimilarity, upsample_depth


@pytest.mark.parametrize("scale", [0.25, 0.5])
def test_true_depth_has_the_lowest_photometric_error(scale):
    f = render_frame()
    losses = make_losses(overlap=False, ph={"scale": scale})
    p = {}
    for label, depth in (("true", f["depth"]), ("x0.8", f["depth"] * 0.8), ("+2m", torch.where(f["depth"] > 0, f["depth"] + 2, f["depth"]))):
        out = losses(depth, **geometry(f), images=f["images"])
        p[label] = float(out["p_raw"])
        assert float(out["p_valid_frac"]) > 0.1
    assert p["true"] < p["x0.8"] and p["true"] < p["+2m"], p


def test_ssim_matches_the_3x3_definition_at_one_pixel():
    torch.manual_seed(0)
    x, y = torch.rand(1, 1, 6, 7), torch.rand(1, 1, 6, 7)
    r, c = 2, 3
    px, py = x[0, 0, r - 1:r + 2, c - 1:c + 2], y[0, 0, r - 1:r + 2, c - 1:c + 2]
    mx, my = px.mean(), py.mean()
    vx, vy = (px * px).mean() - mx**2, (py * py).mean() - my**2
    cxy = (px * py).mean() - mx * my
    ssim = (2 * mx * my + SSIM_C1) * (2 * cxy + SSIM_C2) / ((mx**2 + my**2 + SSIM_C1) * (vx + vy + SSIM_C2))
    assert float(ssim_dissimilarity(x, y)[0, 0, r, c]) == pytest.approx(float((1 - ssim) / 2), abs=1e-6)
    assert float(ssim_dissimilarity(x, x).abs().max()) < 1e-6


def test_photometric_error_weights_ssim_and_l1():
    """With a zero-SSIM-weight loss, L_p is the plain L1 of the warp; alpha = 0.85 mixes in SSIM."""
    f = render_frame()
    l1 = float(make_losses(overlap=False, ph={"ssim_weight": 0.0})(f["depth"] * 0.8, **geometry(f), images=f["images"])["p_raw"])
    mix = float(make_losses(overlap=False)(f["depth"] * 0.8, **geometry(f), images=f["images"])["p_raw"])
    assert l1 > 0 and mix > 0 and mix != pytest.approx(l1)


@pytest.mark.parametrize("chunk_elements", [1, 3 * 8 * 10 * 3, 1 << 19])
def test_chunked_photometric_error_equals_the_one_pass_reference_to_the_bit(chunk_elements):
    """Output and gradient of the chunked error (1 image, 3 images and all at once per chunk) are the reference's."""
    g = torch.Generator().manual_seed(0)
    x, y0 = torch.rand(2, 5, 3, 8, 10, generator=g), torch.rand(2, 5, 3, 8, 10, generator=g)
    got_y, ref_y = y0.clone().requires_grad_(True), y0.clone().requires_grad_(True)
    got = photometric_error(x, got_y, 0.85, chunk_elements=chunk_elements)
    ref = photometric_error_reference(x, ref_y, 0.85)
    assert got.shape == ref.shape == (2, 5, 8, 10)
    weights = torch.rand(ref.shape, generator=g)
    (got * weights).sum().backward()
    (ref * weights).sum().backward()
    assert torch.equal(got, ref) and torch.equal(got_y.grad, ref_y.grad)


def test_upsampled_depth_is_exact_on_a_plane_and_masks_invalid_cells():
    """Inverse depth of a plane is affine in the pixel: its upsampling is exact; invalid cells spread."""
    h, w, out = 4, 6, (16, 24)
    v, u = torch.meshgrid(torch.arange(h) * 4 + 1.5, torch.arange(w) * 4 + 1.5, indexing="ij")
    inv = 0.05 + 0.002 * u + 0.004 * v  # input-pixel coordinates of the cell centres
    valid = torch.ones(1, 1, h, w, dtype=torch.bool)
    valid[0, 0, 0, 0] = False
    d, ok = upsample_depth((1 / inv)[None, None], valid, out)
    V, U = torch.meshgrid(torch.arange(16) * 1.0, torch.arange(24) * 1.0, indexing="ij")
    expect = 1 / (0.05 + 0.002 * U + 0.004 * V)
    inner = (slice(2, -2), slice(2, -2))
    assert torch.allclose(d[0, 0][inner], expect[inner], rtol=1e-5)
    assert not ok[0, 0, 0, 0] and ok[0, 0, -1, -1]


def test_photometric_needs_images():
    f = render_frame()
    with pytest.raises(ValueError, match="images"):
        make_losses(overlap=False)(f["depth"], **geometry(f), input_hw=(128, 352))


def test_the_photometric_error_benchmark_times_both_and_finds_them_identical():
    from udga.benchmarks.losses import benchmark_photometric_error

    r = benchmark_photometric_error(shape=(1, 20, 3, 64, 160), repeats=1)  # 20 images of 3 x 64 x 160: two chunks of 17 and 3
    assert r["identical"] is True and r["chunked_ms"] > 0 and r["reference_ms"] > 0
