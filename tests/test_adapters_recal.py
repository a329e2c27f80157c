"""Label-free BatchNorm recalibration (AdaBN): only the running statistics change, they are the plain
average over the batches, they travel in the adapter / statistics files, and the base without them
is the source model bit for bit."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from test_adapters_toy import ToyDetector
from udga.adapters.checkpoint import (BaseMismatchError, adapter_state_dict, base_fingerprint, bnstats_state_dict,
                                      load_adapter_state_dict, load_bnstats_state_dict)
from udga.adapters.config import AdapterConfig
from udga.adapters.freeze import frozen_batchnorms, mark_only_adapters_trainable
from udga.adapters.inject import inject_adapters
from udga.adapters.recal import base_batchnorms, bn_statistics, recalibrate_batchnorm, source_statistics


def _batches(n: int = 3, shift: float = 2.0, seed: int = 1) -> list[dict]:
    g = torch.Generator().manual_seed(seed)
    return [{"imgs": shift + torch.randn(2, 3, 32, 48, generator=g), "cams": 50 + 10 * torch.randn(2, 27, generator=g)}
            for _ in range(n)]


def _trained_toy() -> nn.Module:
    torch.manual_seed(0)
    model = ToyDetector()
    model.train()
    with torch.no_grad():
        for b in _batches(4, shift=0.0, seed=0):  # "source" statistics
            model(b)
    return model.eval()


def test_only_running_statistics_change_and_equal_the_batch_average():
    model = _trained_toy()
    before = copy.deepcopy(model.state_dict())
    params = {k: v.clone() for k, v in model.named_parameters()}
    batches = _batches()
    # the hand-computed target: the first BatchNorm's input per batch, its mean and unbiased variance averaged
    inputs = []
    hook = model.image_encoder["trunk"][1].register_forward_hook(lambda m, i, o: inputs.append(i[0].detach()))
    used = recalibrate_batchnorm(model, batches, lambda m, b: m(b))
    hook.remove()
    assert used == 3 and not model.training
    bn = model.image_encoder["trunk"][1]
    mean = torch.stack([x.mean((0, 2, 3)) for x in inputs]).mean(0)
    var = torch.stack([x.var((0, 2, 3), unbiased=True) for x in inputs]).mean(0)
    assert torch.allclose(bn.running_mean, mean, atol=1e-5) and torch.allclose(bn.running_var, var, rtol=1e-4)
    assert bn.momentum == 0.1  # restored
    after = model.state_dict()
    changed = {k for k in after if not torch.equal(after[k], before[k])}
    assert changed and all(k.endswith(("running_mean", "running_var", "num_batches_tracked")) for k in changed)
    assert all(torch.equal(p, params[k]) for k, p in model.named_parameters())
    assert source_statistics(model) is not None
    assert all(torch.equal(source_statistics(model)[k], before[k]) for k in source_statistics(model))
    with pytest.raises(ValueError, match="no batches"):
        recalibrate_batchnorm(_trained_toy(), [], lambda m, b: m(b))


def test_adapter_file_carries_the_statistics_and_the_base_alone_is_the_source_model(tmp_path):
    base = _trained_toy()
    torch.save(base.state_dict(), tmp_path / "base.pt")
    source_state = copy.deepcopy(base.state_dict())
    fp = base_fingerprint(base)
    model = copy.deepcopy(base)
    recalibrate_batchnorm(model, _batches(), lambda m, b: m(b))
    assert base_fingerprint(model) == fp  # a recalibrated base is still the same base
    inject_adapters(model, AdapterConfig(method="adapter", preset="udga"))
    mark_only_adapters_trainable(model)
    assert len(base_batchnorms(model)) == len(base_batchnorms(base))  # the adapters' own BatchNorms are not the base's
    state = adapter_state_dict(model, tmp_path / "base.pt")
    assert set(state["bn_statistics"]) == set(bn_statistics(base))
    fresh = _trained_toy()
    fresh.load_state_dict(torch.load(tmp_path / "base.pt"))
    load_adapter_state_dict(fresh, state, tmp_path / "base.pt")
    for key, value in bn_statistics(model).items():
        assert torch.equal(bn_statistics(fresh)[key], value)
    x = _batches(1, seed=5)[0]
    with torch.no_grad():
        assert torch.equal(fresh.eval()(x)["heatmap"], model.eval()(x)["heatmap"])
    # "adapters removed": the base file alone is the source model, statistics included, bit for bit
    plain = _trained_toy()
    plain.load_state_dict(torch.load(tmp_path / "base.pt"))
    assert all(torch.equal(plain.state_dict()[k], v) for k, v in source_state.items())


def test_statistics_file_round_trip_and_wrong_base(tmp_path):
    base = _trained_toy()
    torch.save(base.state_dict(), tmp_path / "base.pt")
    model = copy.deepcopy(base)
    recalibrate_batchnorm(model, _batches(), lambda m, b: m(b))
    state = bnstats_state_dict(model, tmp_path / "base.pt", frames=6)
    assert state["frames"] == 6 and state["format"] == "udga-bnstats-v1"
    target = copy.deepcopy(base)
    load_bnstats_state_dict(target, state, tmp_path / "base.pt")
    assert all(torch.equal(bn_statistics(target)[k], v) for k, v in bn_statistics(model).items())
    other = copy.deepcopy(base)
    with torch.no_grad():
        next(other.parameters()).add_(1.0)
    with pytest.raises(BaseMismatchError, match="different base"):
        load_bnstats_state_dict(other, state)
    with pytest.raises(ValueError, match="not recalibrated"):
        bnstats_state_dict(copy.deepcopy(base))


def test_frozen_batchnorms_stay_frozen_after_recalibration():
    model = _trained_toy()
    inject_adapters(model, AdapterConfig(method="adapter", preset="udga"))
    mark_only_adapters_trainable(model)
    frozen = frozen_batchnorms(model)
    model.train()
    recalibrate_batchnorm(model, _batches(), lambda m, b: m(b))
    assert frozen_batchnorms(model) == frozen and model.training
    assert not any(m.training for n, m in model.named_modules() if n in frozen)
    stats = bn_statistics(model)
    model(_batches(1, seed=7)[0])  # a training-mode forward leaves the frozen statistics alone
    assert all(torch.equal(bn_statistics(model)[k], v) for k, v in stats.items())
