"""LEDA on a query-based detector: Eq. 11's LayerNorm adapters beside the encoder and decoder FFNs of the
BEVFormer-style detector, through the generic ``udga.adapters`` API (identity at injection, the exact trainable
set, only the adapters change in an adaptation step)."""

from __future__ import annotations

import copy
from pathlib import Path

import torch

from udga.adapters.config import AdapterConfig, AdapterTargets, LocationTargets
from udga.adapters.freeze import setup_adaptation
from udga.adapters.inject import inject_adapters
from udga.adapters.layer import AdapterLayer, LinearAdapter
from udga.benchmarks.model import random_batch
from udga.engine.schema import load_config
from udga.models.build import build_detector
from udga.models.config import BackboneConfig, BEVFormerConfig, ModelConfig

ROOT = Path(__file__).resolve().parents[1]
FFN_NAMES = ["decoder.layers.0.ffn", "decoder.layers.1.ffn", "encoder.layers.0.ffn"]


def ln_cfg() -> AdapterConfig:
    """The configs' LayerNorm adapter (configs/synthetic/methods/adapt_bevformer.yaml) with hidden 2 x C."""
    ffn = LocationTargets(types=["FeedForward"])
    return AdapterConfig(method="adapter", preset="adapter_t", reduction=1, hidden_multiplier=2, linear_norm="layer",
                         targets=["encoder", "decoder"], adapter_targets=AdapterTargets(encoder=ffn, decoder=copy.deepcopy(ffn)))


def make_model() -> tuple[torch.nn.Module, dict]:
    torch.manual_seed(0)
    cfg = ModelConfig(detector="bevformer", num_cameras=2, backbone=BackboneConfig(depth=18, num_stages=1),
                      bev_range=25.6, bevformer=BEVFormerConfig(embed_dims=32, num_heads=4, ffn_channels=64, bev_size=8,
                                                                encoder_layers=1, decoder_layers=2, num_queries=8,
                                                                sca_points=2, pillar_points=2, tsa_points=2,
                                                                decoder_points=2, dropout=0.0))
    return build_detector(cfg, (32, 64)), random_batch(cfg, (32, 64), batch_size=1)


def randomise_up(model: torch.nn.Module) -> None:
    for m in model.modules():
        if isinstance(m, LinearAdapter):
            torch.nn.init.normal_(m.up.weight, std=0.1)


def test_injected_model_computes_what_the_base_computes():
    model, batch = make_model()
    model.eval()
    base = model(batch)
    names = inject_adapters(model, ln_cfg())
    assert names == FFN_NAMES
    wrapper = model.get_submodule("encoder.layers.0.ffn")
    assert isinstance(wrapper, AdapterLayer) and isinstance(wrapper.adapter.norm, torch.nn.LayerNorm)
    assert wrapper.adapter.down.out_features == 64  # hidden 2 x 32
    out = model(batch)
    assert all(torch.equal(out[k], base[k]) for k in ("cls_logits", "codes", "bev_feats"))
    randomise_up(model)
    assert (model(batch)["codes"] - base["codes"]).abs().max() > 1e-4  # the adapters are in the path


def test_exact_trainable_set():
    model, _ = make_model()
    setup_adaptation(model, ln_cfg())
    got = {n for n, p in model.named_parameters() if p.requires_grad}
    want = {f"{ffn}.adapter.{m}.{p}" for ffn in FFN_NAMES for m in ("norm", "down", "up") for p in ("weight", "bias")}
    assert got == want


def test_only_the_adapters_change_in_an_adaptation_step():
    model, batch = make_model()
    setup_adaptation(model, ln_cfg())
    model.train()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    for _ in range(2):
        loss = sum(model.loss(model(batch), batch).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = model.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(".adapter." in k for k in changed)  # frozen base: weights, norms and BN statistics
    assert any(k.endswith("adapter.up.weight") for k in changed)


def test_paper_preset_adapter_share():
    """The shipped UDGA config on the paper-size preset: ~11.8M adapters, ~35 % of the 33.5M base (paper: 12.2M, 36 %)."""
    cfg = load_config(ROOT / "configs/nusc2lyft_bevformer_udga.yaml")
    with torch.device("meta"):
        model = build_detector(cfg.model, cfg.data.input_size)
        base = sum(p.numel() for p in model.parameters())
        names = setup_adaptation(model, cfg.adapters)
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    assert len(names) == 9  # 3 encoder + 6 decoder FFNs
    assert 0.34 < trainable / base < 0.37 and abs(trainable - 12.2e6) < 0.5e6
