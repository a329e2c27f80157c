"""Adapters on the real detector: identity at injection, only adapters move, coverage, counts."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
from test_adapters_core import randomise_adapters
from test_models_detector import tiny_batch

from udga.adapters.checkpoint import adapter_state_dict, load_adapter_state_dict
from udga.adapters.config import ADAPTER_PRESETS, AdapterConfig
from udga.adapters.freeze import mark_only_adapters_trainable, setup_adaptation, trainable_parameters
from udga.adapters.inject import inject_adapters, wrapper_modules
from udga.adapters.report import method_parameter_counts
from udga.engine.schema import Config, load_config
from udga.models.build import build_detector

ROOT = Path(__file__).resolve().parents[1]
METHODS = [("adapter", p) for p in sorted(ADAPTER_PRESETS)] + [("ssf", "udga")]


def preset_model(name: str) -> tuple[torch.nn.Module, Config]:
    torch.manual_seed(0)
    cfg = load_config(ROOT / "configs" / "model" / f"{name}.yaml")
    return build_detector(cfg.model, cfg.data.input_size), cfg


def detector_batch(cfg: Config, seed: int = 0) -> dict:
    """One sample per the batch contract (the models tests' batch helper) for the preset ``cfg``."""
    return tiny_batch(cfg.model, B=1, seed=seed, input_size=cfg.data.input_size)


def tensors(preds: dict) -> dict[str, torch.Tensor]:
    out = {k: v for k, v in preds.items() if isinstance(v, torch.Tensor)}
    for t, task in enumerate(preds["task_outputs"]):
        out.update({f"task{t}.{k}": v for k, v in task.items()})
    return out


@pytest.fixture(scope="module")
def cpu_base():
    model, cfg = preset_model("cpu_small")
    batch = detector_batch(cfg)
    with torch.no_grad():
        want = tensors(model.eval()(batch))
    return model, batch, want, cfg


@pytest.mark.parametrize("method, preset", METHODS)
def test_identity_on_the_detector(cpu_base, method, preset):
    base, batch, want, _ = cpu_base
    model = copy.deepcopy(base)
    names = inject_adapters(model, AdapterConfig(method=method, preset=preset))
    assert {n.split(".")[0] for n in names} == {"image_encoder", "depthnet", "bev_encoder", "head"}
    with torch.no_grad():
        got = tensors(model(batch))
    assert max((got[k] - want[k]).abs().max().item() for k in want) <= 1e-6


def test_only_adapters_move_with_the_detection_loss(cpu_base):
    base, batch, _, cfg = cpu_base
    model = copy.deepcopy(base)
    setup_adaptation(model, AdapterConfig(method="adapter"))
    before = adapter_state_dict(model)
    own = set(before["tensors"])
    frozen = {k: v.detach().clone() for k, v in model.state_dict().items() if k not in own}
    opt = torch.optim.AdamW(trainable_parameters(model), lr=1e-3)
    for step in range(3):
        model.train()
        b = detector_batch(cfg, seed=step)
        losses = model.loss(model(b), b)
        opt.zero_grad()
        sum(losses.values()).backward()
        opt.step()
    after = model.state_dict()
    assert [k for k, v in frozen.items() if not torch.equal(v, after[k])] == []
    moved = [k for k, v in adapter_state_dict(model)["tensors"].items() if not torch.equal(v, before["tensors"][k])]
    assert len(moved) > len(before["tensors"]) // 2
    assert adapter_state_dict(model)["base_fingerprint"] == before["base_fingerprint"]


def test_round_trip_on_the_detector(cpu_base):
    base, batch, _, cfg = cpu_base
    model = copy.deepcopy(base)
    inject_adapters(model, AdapterConfig(method="adapter", preset="adapter_s"))
    randomise_adapters(model)
    state = adapter_state_dict(model)
    plain = copy.deepcopy(base)
    load_adapter_state_dict(plain, state)
    with torch.no_grad():
        a, b, c = tensors(model(batch)), tensors(plain(batch)), tensors(base(batch))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert (a["task0.heatmap"] - c["task0.heatmap"]).abs().max() > 1e-4  # non-identity adapters


def test_every_preset_covers_every_location_of_the_r50_preset():
    with torch.device("meta"):  # shapes only: counts without allocating 66M+ parameters
        base, _ = preset_model("bevdepth_r50")
    trainable_before = [n for n, p in base.named_parameters() if p.requires_grad]
    table = method_parameter_counts(base, AdapterConfig(), METHODS)
    # untouched: no wrapper left behind, and the same parameters trainable (the preset freezes its stem)
    assert not any(True for _ in wrapper_modules(base))
    assert [n for n, p in base.named_parameters() if p.requires_grad] == trainable_before
    for key, rows in table.items():
        assert rows["other"]["total"] == 0  # every parameter lies in one of the four locations
        assert rows["all"]["total"] - rows["all"]["adapter"] == sum(p.numel() for p in base.parameters())
        for loc in AdapterConfig().targets:  # the BEVDepth locations
            assert 0 < rows[loc]["trainable"] == rows[loc]["adapter"] < rows[loc]["total"], (key, loc)


def test_frozen_parts_of_the_detector():
    model, _ = preset_model("cpu_small")
    inject_adapters(model, AdapterConfig(method="adapter", targets=["head"]))
    counts = mark_only_adapters_trainable(model)
    assert 0 < counts["trainable"] == counts["adapter"] < counts["total"]
    assert all(n.startswith("head.") for n, p in model.named_parameters() if p.requires_grad)
