"""udga.ops.deform_attn: the grid_sample deformable attention equals its plain reference (values and gradients)."""

from __future__ import annotations

import pytest
import torch

from udga.ops import deformable_attention, deformable_attention_reference
from udga.ops.benchmark import benchmark_deform_attn, make_deform_inputs

SHAPES = [(5, 7), (3, 4)]


def make_inputs(seed: int = 0, dtype: torch.dtype = torch.float64, Q: int = 6, M: int = 2, Cd: int = 3, P: int = 3):
    g = torch.Generator().manual_seed(seed)
    S = sum(h * w for h, w in SHAPES)
    value = torch.randn(2, S, M, Cd, generator=g, dtype=dtype)
    # locations spill over the edges, so the zero padding is exercised too
    locations = torch.rand(2, Q, M, len(SHAPES), P, 2, generator=g, dtype=dtype) * 1.4 - 0.2
    weights = torch.rand(2, Q, M, len(SHAPES), P, generator=g, dtype=dtype).softmax(-1)
    return value, locations, weights


def test_values_agree_with_the_reference():
    value, loc, w = make_inputs()
    fast = deformable_attention(value, SHAPES, loc, w)
    ref = deformable_attention_reference(value, SHAPES, loc, w)
    assert fast.shape == (2, 6, 6)
    assert torch.allclose(fast, ref, atol=1e-10)
    assert ref.abs().max() > 0.1  # not two zeros agreeing


def test_gradients_agree_with_the_reference():
    value, loc, w = make_inputs(seed=1)
    grads = []
    for fn in (deformable_attention, deformable_attention_reference):
        inputs = [t.clone().requires_grad_(True) for t in (value, loc, w)]
        out = fn(inputs[0], SHAPES, inputs[1], inputs[2])
        (out * torch.linspace(-1, 1, out.numel(), dtype=out.dtype).view_as(out)).sum().backward()
        grads.append([t.grad for t in inputs])
    for fast, ref, name in zip(*grads, ("value", "locations", "weights")):
        assert torch.allclose(fast, ref, atol=1e-9), name
        assert ref.abs().max() > 1e-3, name


def test_cell_centre_samples_the_cell():
    """A location at a cell centre returns that cell's value exactly (the pixel convention)."""
    value = torch.arange(12.0).view(1, 12, 1, 1)  # one level 3x4, one head, one channel
    loc = torch.tensor([(2 + 0.5) / 4, (1 + 0.5) / 3]).view(1, 1, 1, 1, 1, 2)
    out = deformable_attention(value, [(3, 4)], loc, torch.ones(1, 1, 1, 1, 1))
    assert out.item() == pytest.approx(1 * 4 + 2)


def test_gradcheck_fast():
    value, loc, w = make_inputs(seed=2, Q=2, P=2)
    inputs = tuple(t.requires_grad_(True) for t in (value, loc * 0.8 + 0.1, w))
    assert torch.autograd.gradcheck(lambda v, l, a: deformable_attention(v, SHAPES, l, a), inputs)


def test_bad_shapes_are_errors():
    value, loc, w = make_inputs()
    with pytest.raises(ValueError, match="level shapes"):
        deformable_attention(value, [(5, 7)], loc, w)


def test_benchmark_returns_numbers_on_tiny_size():
    res = benchmark_deform_attn(repeats=1, warmup=0, B=2, Q=5, M=2, Cd=4, shapes=((3, 4), (2, 2)), P=3)
    for key in ("grid_sample_ms", "reference_ms", "speedup", "grid_sample_peak_mib", "reference_peak_mib"):
        assert isinstance(res[key], float)
    assert res["shape_BQMCdLP"] == [2, 5, 2, 4, 2, 3]
    assert res["max_abs_diff"] < 1e-5
    inputs = make_deform_inputs(B=1, Q=3, M=2, Cd=4, shapes=((2, 3),), P=2)
    assert inputs["value"].shape == (1, 6, 2, 4) and inputs["locations"].shape == (1, 3, 2, 1, 2, 2)
    torch.testing.assert_close(inputs["weights"].sum((-2, -1)), torch.ones(1, 3, 2))
