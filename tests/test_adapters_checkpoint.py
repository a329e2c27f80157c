"""Adapter-only checkpoints: round trip, wrong base, atomic save, SSF folding, merged checkpoints."""

from __future__ import annotations

import logging

import pytest
import torch
from test_adapters_core import max_diff, randomise_adapters
from test_adapters_toy import make_batch, make_toy

from udga.adapters.checkpoint import (
    adapter_state_dict,
    base_fingerprint,
    BaseMismatchError,
    load_adapter_checkpoint,
    load_adapter_state_dict,
    load_merged_checkpoint,
    merge_and_unload,
    merged_checkpoint,
    save_adapter_checkpoint,
)
from udga.adapters.config import AdapterConfig
from udga.adapters.freeze import mark_only_adapters_trainable
from udga.adapters.inject import inject_adapters, wrapper_modules
from udga.adapters.ssf import SSFLayer


@pytest.fixture()
def base(tmp_path):
    """A base model and the file it was 'loaded from'."""
    model = make_toy(seed=0)
    path = tmp_path / "base.pth"
    torch.save(model.state_dict(), path)
    return model, path


def fresh_from(path) -> torch.nn.Module:
    model = make_toy(seed=5)  # different init, then the base weights are loaded
    model.load_state_dict(torch.load(path, weights_only=True))
    return model


@pytest.mark.parametrize("method", ["adapter", "ssf"])
def test_round_trip_with_non_identity_adapters(base, tmp_path, method):
    model, base_path = base
    fp_plain = base_fingerprint(model)
    inject_adapters(model, AdapterConfig(method=method, preset="adapter_h"))
    assert base_fingerprint(model) == fp_plain  # the fingerprint ignores the wrappers
    mark_only_adapters_trainable(model)
    randomise_adapters(model)
    model.train()
    model(make_batch(3))  # moves the adapters' own BatchNorm statistics
    model.eval()
    want = model(make_batch())
    out = save_adapter_checkpoint(model, tmp_path / "ckpt" / "adapters.pth", base_checkpoint=base_path)
    assert not (tmp_path / "ckpt" / "adapters.pth.tmp").exists()
    n_bytes = sum(t.numel() * t.element_size() for t in adapter_state_dict(model)["tensors"].values())
    assert out.stat().st_size < n_bytes + 200_000  # adapter tensors only, no base weights

    plain = fresh_from(base_path).eval()
    assert max_diff(plain(make_batch()), want) > 1e-4  # the adapters matter
    names = load_adapter_checkpoint(plain, out, base_checkpoint=base_path)  # injects, then loads
    assert names == [n for n, _ in wrapper_modules(model)]
    assert max_diff(plain(make_batch()), want) == 0.0

    injected = fresh_from(base_path).eval()
    inject_adapters(injected, AdapterConfig(method=method, preset="adapter_h"))
    load_adapter_checkpoint(injected, out, base_checkpoint=base_path)
    assert max_diff(injected(make_batch()), want) == 0.0


def test_state_holds_only_adapter_tensors(base):
    model, base_path = base
    inject_adapters(model, AdapterConfig(method="adapter"))
    state = adapter_state_dict(model, base_path)
    assert state["base_sha256"] and state["config"]["method"] == "adapter"
    assert all(".adapter." in k for k in state["tensors"]) and any(k.endswith("norm.running_mean") for k in state["tensors"])


def test_wrong_base_fails_with_message(base, tmp_path, caplog, monkeypatch):
    model, base_path = base
    inject_adapters(model, AdapterConfig(method="adapter"))
    randomise_adapters(model)
    ckpt = save_adapter_checkpoint(model, tmp_path / "a.pth", base_checkpoint=base_path)

    other = make_toy(seed=9)
    other_path = tmp_path / "other.pth"
    torch.save(other.state_dict(), other_path)
    with pytest.raises(BaseMismatchError, match=r"different base model.*other\.pth.*SHA-256.*ignore_base_mismatch"):
        load_adapter_checkpoint(other, ckpt, base_checkpoint=other_path)
    assert next(wrapper_modules(other), None) is None  # nothing changed on failure
    with pytest.raises(BaseMismatchError, match="fingerprint"):  # no file given: the weights are checked
        load_adapter_checkpoint(make_toy(seed=9), ckpt)
    monkeypatch.setattr(logging.getLogger("udga"), "propagate", True)
    with caplog.at_level(logging.WARNING, logger="udga"):
        names = load_adapter_checkpoint(other, ckpt, base_checkpoint=other_path, ignore_base_mismatch=True)
    assert names and "loading anyway" in caplog.text


def test_config_mismatch_and_non_checkpoint(base, tmp_path):
    model, base_path = base
    inject_adapters(model, AdapterConfig(method="adapter", preset="udga"))
    state = adapter_state_dict(model, base_path)
    other = fresh_from(base_path)
    inject_adapters(other, AdapterConfig(method="adapter", preset="adapter_t"))
    with pytest.raises(ValueError, match=r"config differs.*preset"):
        load_adapter_state_dict(other, state, base_path)
    with pytest.raises(ValueError, match="not an adapter checkpoint"):
        load_adapter_state_dict(other, {"state_dict": {}})
    with pytest.raises(FileNotFoundError, match="nowhere.pth"):
        load_adapter_checkpoint(other, tmp_path / "nowhere.pth")
    with pytest.raises(ValueError, match="holds no adapters"):
        adapter_state_dict(make_toy())


def test_ssf_folds_exactly_into_a_plain_model(base):
    model, _ = base
    plain_keys = set(model.state_dict())
    inject_adapters(model, AdapterConfig(method="ssf"))
    randomise_adapters(model)
    want = model(make_batch())
    folded = merge_and_unload(model)
    assert folded and next(wrapper_modules(model), None) is None
    assert set(model.state_dict()) - plain_keys <= {k for k in model.state_dict() if k.endswith(".bias")}
    assert max_diff(model(make_batch()), want) < 1e-5
    assert not any(isinstance(m, SSFLayer) for m in model.modules())


def test_bottleneck_is_not_folded_but_merged_checkpoint_round_trips(base, tmp_path):
    model, base_path = base
    inject_adapters(model, AdapterConfig(method="adapter"))
    randomise_adapters(model)
    want = model(make_batch())
    with pytest.raises(ValueError, match="cannot fold bottleneck adapters"):
        merge_and_unload(model)
    path = tmp_path / "merged.pth"
    torch.save(merged_checkpoint(model), path)
    fresh = make_toy(seed=7)
    load_merged_checkpoint(fresh, torch.load(path, weights_only=True))
    assert max_diff(fresh.eval()(make_batch()), want) == 0.0
