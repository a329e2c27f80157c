"""voxel_pool against the dense reference and QuickCumsum: values and gradients."""

from __future__ import annotations

import pytest
import torch

from udga.ops import quick_cumsum_pool, voxel_pool, voxel_pool_reference
from udga.ops.benchmark import benchmark_voxel_pool, make_pool_inputs


def _inputs(seed: int, B=2, N=3, D=7, H=4, W=5, C=6, grid=(9, 8), dtype=torch.float64):
    gen = torch.Generator().manual_seed(seed)
    X, Y = grid
    depth = torch.rand(B, N, D, H, W, generator=gen, dtype=dtype).softmax(2)
    context = torch.randn(B, N, C, H, W, generator=gen, dtype=dtype)
    # a third of the points outside the grid (negative, too large, and the caller's -1)
    cx = torch.randint(-3, X + 3, (B, N, D, H, W), generator=gen)
    cy = torch.randint(-3, Y + 3, (B, N, D, H, W), generator=gen)
    coords = torch.stack([cx, cy], -1)
    coords[:, :, 0] = -1  # bin 0 marked out of the z range
    return depth, context, coords, grid


def _run(fn, depth, context, coords, grid, grad_seed=1):
    d = depth.clone().requires_grad_(True)
    c = context.clone().requires_grad_(True)
    out = fn(d, c, coords, grid)
    g = torch.randn(out.shape, generator=torch.Generator().manual_seed(grad_seed), dtype=out.dtype)
    (out * g).sum().backward()
    return out.detach(), d.grad, c.grad


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_voxel_pool_matches_reference_values_and_grads(seed):
    args = _inputs(seed)
    ours = _run(voxel_pool, *args)
    ref = _run(voxel_pool_reference, *args)
    assert ours[0].shape == (2, 6, 8, 9)
    for a, b, name in zip(ours, ref, ("out", "grad depth", "grad context")):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9, msg=f"{name} differs")
    assert ours[0].abs().sum() > 0 and ours[1].abs().sum() > 0


def test_quick_cumsum_matches_reference():
    args = _inputs(3)
    for a, b in zip(_run(quick_cumsum_pool, *args), _run(voxel_pool_reference, *args)):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_out_of_grid_points_are_dropped_and_get_zero_depth_grad():
    depth, context, coords, grid = _inputs(4)
    out, gd, _ = _run(voxel_pool, depth, context, coords, grid)
    X, Y = grid
    outside = (coords[..., 0] < 0) | (coords[..., 0] >= X) | (coords[..., 1] < 0) | (coords[..., 1] >= Y)
    assert outside.any() and (~outside).any()
    assert torch.all(gd[outside] == 0)
    # moving every outside point elsewhere outside changes nothing
    moved = coords.clone()
    moved[outside] = -7
    torch.testing.assert_close(voxel_pool(depth, context, moved, grid), out)


def test_hand_computed_cell():
    depth = torch.zeros(1, 1, 3, 1, 2)
    depth[0, 0, 1, 0, 1] = 0.25
    depth[0, 0, 2, 0, 1] = 0.5
    context = torch.zeros(1, 1, 2, 1, 2)
    context[0, 0, :, 0, 1] = torch.tensor([2.0, -4.0])
    coords = torch.full((1, 1, 3, 1, 2, 2), -1, dtype=torch.long)
    coords[0, 0, 1, 0, 1] = torch.tensor([3, 1])  # x cell 3, y cell 1
    coords[0, 0, 2, 0, 1] = torch.tensor([3, 1])
    out = voxel_pool(depth, context, coords, (4, 2))
    expected = torch.zeros(1, 2, 2, 4)
    expected[0, :, 1, 3] = 0.75 * torch.tensor([2.0, -4.0])
    torch.testing.assert_close(out, expected)


def test_bad_shapes_are_named():
    depth, context, coords, grid = _inputs(5)
    with pytest.raises(ValueError, match="coords"):
        voxel_pool(depth, context, coords[..., :1, :], grid)
    with pytest.raises(TypeError, match="integer"):
        voxel_pool(depth, context, coords.double(), grid)


def test_autocast_keeps_fp32_sum():
    depth, context, coords, grid = _inputs(6, dtype=torch.float32)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = voxel_pool(depth, context, coords, grid)
    torch.testing.assert_close(out, voxel_pool_reference(depth, context, coords, grid), rtol=1e-5, atol=1e-5)


def test_benchmark_returns_numbers_on_tiny_size():
    res = benchmark_voxel_pool(repeats=1, warmup=0, N=2, D=8, H=4, W=6, C=4, grid=(16, 16))
    for key in ("voxel_pool_ms", "quick_cumsum_ms", "speedup", "voxel_pool_peak_mib", "quick_cumsum_peak_mib"):
        assert isinstance(res[key], float)
    assert res["max_abs_diff"] < 1e-4
    assert make_pool_inputs(N=1, D=2, H=2, W=2, C=1, grid=(4, 4))["coords"].shape == (1, 1, 2, 2, 2, 2)


def _one_cell_inputs(dtype: torch.dtype, device: str = "cpu", B=1, N=2, D=64, H=4, W=8, C=3):
    """Every frustum point in cell (0, 0): one sum of B*N*D*H*W = 4096 positive products per channel."""
    gen = torch.Generator().manual_seed(7)
    depth = torch.rand(B, N, D, H, W, generator=gen).to(device, dtype)
    context = (0.5 + torch.rand(B, N, C, H, W, generator=gen)).to(device, dtype)
    coords = torch.zeros(B, N, D, H, W, 2, dtype=torch.long, device=device)
    return depth, context, coords, (4, 4)


def test_low_precision_inputs_under_autocast_are_summed_in_fp32():
    """bf16 depth and context (what an autocast depth net hands over) under CPU autocast: only the
    result is rounded to bf16; a bf16 running sum of 4096 terms of ~0.5 stalls far from it."""
    depth, context, coords, grid = _one_cell_inputs(torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = voxel_pool(depth, context, coords, grid)
    exact = (depth.double()[:, :, :, None] * context.double()[:, :, None]).sum((0, 1, 2, 4, 5))  # [C]
    assert out.dtype == torch.bfloat16 and out.shape == (1, 3, 4, 4)
    torch.testing.assert_close(out[0, :, 0, 0].double(), exact, rtol=2**-8, atol=0)  # one bf16 rounding
    assert out[0, :, 1:, :].abs().sum() == 0 and out[0, :, 0, 1:].abs().sum() == 0
    running = torch.zeros((), dtype=torch.bfloat16)
    for v in (depth[:, :, :, None] * context[:, :, None])[:, :, :, 0].flatten():
        running = running + v  # what accumulating in bf16 would give
    assert abs(float(running) - float(exact[0])) > 20 * 2**-8 * float(exact[0])


def test_gradients_under_autocast_match_fp32():
    depth, context, coords, grid = _inputs(8, dtype=torch.float32)
    want = _run(voxel_pool_reference, depth, context, coords, grid)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = _run(voxel_pool, depth, context, coords, grid)
    for a, b, name in zip(got, want, ("out", "grad depth", "grad context")):
        assert a.dtype == torch.float32, name
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5, msg=f"{name} differs")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32], ids=["fp64", "fp32"])
def test_cuda_matches_the_reference_values_and_grads(dtype):
    args = _inputs(9, dtype=torch.float64)
    ref = _run(voxel_pool_reference, *args)  # on the CPU, float64
    depth, context, coords, grid = (a.to("cuda") if isinstance(a, torch.Tensor) else a for a in args)
    d = depth.to(dtype).requires_grad_(True)
    c = context.to(dtype).requires_grad_(True)
    out = voxel_pool(d, c, coords, grid)
    g = torch.randn(out.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64).to("cuda", dtype)
    (out * g).sum().backward()
    tol = 1e-9 if dtype == torch.float64 else 1e-5
    for a, b, name in zip((out, d.grad, c.grad), ref, ("out", "grad depth", "grad context")):
        assert a.is_cuda and a.dtype == dtype, name
        torch.testing.assert_close(a.detach().cpu().double(), b, rtol=tol, atol=tol, msg=f"{name} differs on CUDA")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_fp16_autocast_sums_in_fp32():
    depth, context, coords, grid = _one_cell_inputs(torch.float16, "cuda")
    with torch.autocast("cuda", dtype=torch.float16):
        out = voxel_pool(depth, context, coords, grid)
    exact = (depth.double()[:, :, :, None] * context.double()[:, :, None]).sum((0, 1, 2, 4, 5))
    assert out.dtype == torch.float16
    torch.testing.assert_close(out[0, :, 0, 0].double(), exact, rtol=2**-10, atol=0)
    big = make_pool_inputs(N=6, D=112, H=16, W=44, C=80, device="cuda")  # BEVDepth's size, against QuickCumsum
    torch.testing.assert_close(voxel_pool(big["depth"], big["context"], big["coords"], big["grid"]),
                               quick_cumsum_pool(big["depth"], big["context"], big["coords"], big["grid"]),
                               rtol=1e-4, atol=1e-4)
