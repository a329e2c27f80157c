"""LEDA adapters and SSF: structure, identity at injection, freezing, targeting, bad input."""

from __future__ import annotations

import copy

import pytest
import torch
import torchvision
from test_adapters_toy import make_batch, make_toy
from torch import nn

from udga.adapters.config import (
    ADAPTER_PRESETS,
    AdapterConfig,
    AdapterTargets,
    LocationPrefixes,
    LocationTargets,
)
from udga.adapters.freeze import (
    adapter_counts,
    frozen_batchnorms,
    lr_scale,
    mark_only_adapters_trainable,
    setup_adaptation,
    trainable_parameters,
)
from udga.adapters.inject import inject_adapters
from udga.adapters.layer import AdapterLayer, ConvAdapter, LinearAdapter
from udga.adapters.report import parameter_table
from udga.adapters.ssf import SSFLayer

ALL = LocationPrefixes(backbone=[""], depthnet=["-"], bev_encoder=["-"], head=["-"])  # whole model = backbone


def seq_cfg(**kw) -> AdapterConfig:
    """A config whose 'backbone' location is the whole model (for plain nn.Sequential / ResNets)."""
    kw.setdefault("method", "adapter")
    return AdapterConfig(targets=["backbone"], location_prefixes=copy.deepcopy(ALL), **kw)


def randomise_adapters(model: nn.Module, seed: int = 1) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, (ConvAdapter, LinearAdapter)):
                m.up.weight.copy_(torch.randn(m.up.weight.shape, generator=g) * 0.1)
            if isinstance(m, SSFLayer):
                m.scale.copy_(1 + 0.1 * torch.randn(m.scale.shape, generator=g))
                m.shift.copy_(0.1 * torch.randn(m.shift.shape, generator=g))


def max_diff(a: dict, b: dict) -> float:
    return max((a[k] - b[k]).abs().max().item() for k in a)


# ----------------------------------------------------------------------------- structure


@pytest.mark.parametrize("preset", sorted(ADAPTER_PRESETS))
def test_preset_projection_kinds_and_bottleneck_resolution(preset):
    down, up, mult = ADAPTER_PRESETS[preset]
    model = nn.Sequential(nn.Conv2d(16, 16, 3, padding=1))
    inject_adapters(model, seq_cfg(preset=preset, reduction=4, r=2))
    branch = model[0].adapter
    assert branch.down.kernel_size == ((3, 3) if down == "conv" else (1, 1))
    assert branch.up.kernel_size == ((3, 3) if up == "conv" else (1, 1))
    assert branch.down.out_channels == 4 * mult and isinstance(branch.norm, nn.BatchNorm2d)
    seen = {}
    branch.down.register_forward_hook(lambda m, i, o: seen.update(down=o.shape))
    randomise_adapters(model)
    y = model(torch.randn(2, 16, 15, 11))
    assert seen["down"][-2:] == (8, 6)  # [H/r, W/r], rounded up
    assert y.shape == (2, 16, 15, 11)


@pytest.mark.parametrize(
    "block, x_shape",
    [
        (nn.Conv2d(8, 16, 3, stride=2, padding=1), (2, 8, 15, 15)),  # stride and channels change
        (nn.Conv2d(8, 4, 1), (2, 8, 9, 7)),
        (nn.ConvTranspose2d(16, 8, 2, stride=2), (2, 16, 5, 6)),  # upsampling block
        (torchvision.models.resnet.Bottleneck(64, 32, stride=2, downsample=nn.Sequential(nn.Conv2d(64, 128, 1, stride=2), nn.BatchNorm2d(128))), (2, 64, 12, 12)),
        (nn.Linear(27, 12), (2, 6, 27)),  # [.., C] inputs, e.g. the camera MLP
    ],
)
@pytest.mark.parametrize("preset", ["udga", "adapter_h", "adapter_t"])
def test_adapter_matches_block_output_shape(block, x_shape, preset):
    model = nn.Sequential(block).eval()
    x = torch.randn(*x_shape)
    y0 = model(x)
    types = [type(block).__name__]
    cfg = seq_cfg(preset=preset)
    cfg.adapter_targets.backbone = LocationTargets(types=types, patterns=["0"])
    assert inject_adapters(model, cfg) == ["0"]
    assert model[0].base_layer is block and model[0].training is False
    assert getattr(model[0], "out_channels", None) == getattr(block, "out_channels", None)  # attributes pass through
    assert torch.equal(model(x), y0)  # zero-init φ_up: exact identity
    randomise_adapters(model)
    y1 = model(x)
    assert y1.shape == y0.shape and (y1 - y0).abs().max() > 1e-4  # the branch really contributes


def test_skip_connection_carries_full_resolution_detail():
    """With the skip, a pixel-sized change reaches the output at that pixel; without it, it is blurred."""
    outs = {}
    for skip in (True, False):
        torch.manual_seed(0)
        model = nn.Sequential(nn.Conv2d(8, 8, 3, padding=1)).eval()
        inject_adapters(model, seq_cfg(skip=skip, preset="adapter_t", r=4))
        randomise_adapters(model)
        x = torch.randn(1, 8, 16, 16)
        x2 = x.clone()
        x2[..., 5, 5] += 5.0
        a = model[0].adapter
        outs[skip] = (a(x2, (16, 16)) - a(x, (16, 16))).abs().sum(1)[0]  # [16, 16]
        assert (a.skip is not None) == skip
    # the skip's change is concentrated at the pixel; the pooled path spreads it over the block
    assert outs[True][5, 5] > 2 * outs[False][5, 5]


# ----------------------------------------------------------------------------- identity + coverage


@pytest.mark.parametrize("method, preset", [("adapter", p) for p in sorted(ADAPTER_PRESETS)] + [("ssf", "udga")])
def test_identity_at_injection_resnet18(method, preset):
    torch.manual_seed(0)
    model = torchvision.models.resnet18().eval()
    x = torch.randn(2, 3, 64, 64)
    y0 = model(x)
    names = inject_adapters(model, seq_cfg(method=method, preset=preset))
    assert len(names) == (16 if method == "adapter" else 21)  # 3x3 convs / every conv + fc
    assert (model(x) - y0).abs().max().item() <= 1e-6


@pytest.mark.parametrize("method, preset", [("adapter", p) for p in sorted(ADAPTER_PRESETS)] + [("ssf", "udga")])
def test_every_preset_injects_into_every_location(method, preset):
    model = make_toy()
    y0 = model(make_batch())
    names = inject_adapters(model, AdapterConfig(method=method, preset=preset))
    locs = {".".join(n.split(".")[:2]) if n.startswith("image_encoder") else n.split(".")[0] for n in names}
    assert locs == {"image_encoder.trunk", "image_encoder.neck", "depthnet", "bev_encoder", "head"}
    assert "depthnet.mlp.0" in names and "bev_encoder.0" in names  # Linear block; stride+channel change
    assert max_diff(model(make_batch()), y0) <= 1e-6
    randomise_adapters(model)
    assert max_diff(model(make_batch()), y0) > 1e-4


@pytest.mark.parametrize("loc", AdapterConfig().targets)  # the BEVDepth locations (encoder / decoder: tests/test_bevformer_adapters.py)
def test_single_location(loc):
    model = make_toy()
    names = inject_adapters(model, AdapterConfig(method="adapter", targets=[loc]))
    prefixes = tuple(getattr(AdapterConfig().location_prefixes, loc))
    assert names and all(n.startswith(prefixes) for n in names)


# ----------------------------------------------------------------------------- freezing


def test_exact_trainable_set():
    model = nn.Sequential(nn.Conv2d(4, 8, 3, padding=1), nn.BatchNorm2d(8), nn.ReLU(), nn.Conv2d(8, 8, 1), nn.Flatten(1), nn.Linear(8 * 25, 8))
    cfg = seq_cfg()
    cfg.adapter_targets.backbone = LocationTargets(types=["Conv2d", "Linear"], kernel_sizes=[3])
    assert inject_adapters(model, cfg) == ["0", "5"]
    mark_only_adapters_trainable(model)
    got = {n for n, p in model.named_parameters() if p.requires_grad}
    conv = {f"0.adapter.{m}.{p}" for m in ("norm", "down", "skip", "up") for p in ("weight", "bias")}
    lin = {f"5.adapter.{m}.{p}" for m in ("norm", "down", "up") for p in ("weight", "bias")}
    assert got == conv | lin
    assert {id(p) for p in trainable_parameters(model)} == {id(p) for n, p in model.named_parameters() if n in got}
    assert frozen_batchnorms(model) == ["1"]
    counts = adapter_counts(model)
    assert counts["trainable"] == counts["adapter"] == sum(p.numel() for n, p in model.named_parameters() if n in got)


def _base_state(model: nn.Module) -> dict[str, torch.Tensor]:
    own = {id(t) for m in model.modules() if isinstance(m, (ConvAdapter, LinearAdapter)) for t in list(m.parameters()) + list(m.buffers())}
    own |= {id(m.scale) for m in model.modules() if isinstance(m, SSFLayer)} | {id(m.shift) for m in model.modules() if isinstance(m, SSFLayer)}
    named = dict(model.named_parameters())
    named.update(dict(model.named_buffers()))
    return {k: v.detach().clone() for k, v in named.items() if id(v) not in own}


@pytest.mark.parametrize("method", ["adapter", "ssf"])
def test_only_adapters_move_after_three_steps(method):
    model = make_toy()
    inject_adapters(model, AdapterConfig(method=method))
    mark_only_adapters_trainable(model)
    before = _base_state(model)
    adapters_before = {n: p.detach().clone() for n, p in model.named_parameters() if p.requires_grad}
    opt = torch.optim.SGD(trainable_parameters(model), lr=0.1)
    for step in range(3):
        model.train()  # as a training loop does every epoch
        out = model(make_batch(step))
        loss = sum(v.square().mean() for v in out.values())
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = _base_state(model)
    assert before.keys() == after.keys() and any("running_mean" in k for k in before)
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert changed == []
    moved = [n for n, p in model.named_parameters() if p.requires_grad and not torch.equal(p, adapters_before[n])]
    assert len(moved) > len(adapters_before) // 2


def test_adapter_batchnorm_trains_while_frozen_batchnorm_stays():
    model = make_toy()
    inject_adapters(model, AdapterConfig(method="adapter", targets=["head"]))
    mark_only_adapters_trainable(model)
    model.train()
    adapter_bn = model.head["shared"][0].adapter.norm
    frozen_bn = model.head["shared"][1]
    rm_a, rm_f = adapter_bn.running_mean.clone(), frozen_bn.running_mean.clone()
    model(make_batch())
    assert not torch.equal(adapter_bn.running_mean, rm_a) and torch.equal(frozen_bn.running_mean, rm_f)


def test_frozen_batchnorm_survives_deepcopy_and_repeated_marking():
    model = make_toy()
    inject_adapters(model, AdapterConfig(method="adapter", targets=["head"]))
    mark_only_adapters_trainable(model)
    mark_only_adapters_trainable(model)
    assert len(model.head["shared"][1]._forward_pre_hooks) == 1
    twin = copy.deepcopy(model).train()  # e.g. an EMA copy
    rm = twin.head["shared"][1].running_mean.clone()
    twin(make_batch())
    assert torch.equal(twin.head["shared"][1].running_mean, rm)


def test_full_ft_injects_nothing_and_trains_everything():
    model = make_toy()
    for p in model.parameters():
        p.requires_grad_(False)
    assert AdapterConfig().method == "full_ft"  # the default: pre-training never injects
    assert setup_adaptation(model, AdapterConfig(method="full_ft")) == []
    assert all(p.requires_grad for p in model.parameters())


def test_parameter_table_sums_and_locations():
    model = make_toy()
    cfg = AdapterConfig(method="adapter")
    setup_adaptation(model, cfg)
    rows = parameter_table(model, cfg)
    counts = adapter_counts(model)
    assert rows["all"]["total"] == counts["total"] and rows["all"]["trainable"] == counts["trainable"]
    assert rows["other"]["total"] == 0  # every toy parameter lies in a location
    for loc in AdapterConfig().targets:  # the BEVDepth locations
        assert 0 < rows[loc]["trainable"] == rows[loc]["adapter"] < rows[loc]["total"]


def test_lr_scale():
    cfg = AdapterConfig(lr_scaling="inverse_sqrt", lr_reference_params=1e6)
    assert lr_scale(cfg, 250_000) == pytest.approx(2.0)
    assert lr_scale(AdapterConfig(), 5) == 1.0


# ----------------------------------------------------------------------------- bad input


def test_pattern_matching_nothing_lists_nearby_names():
    model = make_toy()
    cfg = AdapterConfig(method="adapter", targets=["head"])
    cfg.adapter_targets.head = LocationTargets(types=["Conv2d"], patterns=["heatmapp"])
    with pytest.raises(ValueError, match=r"'heatmapp'.*matches no module.*nearby module names.*heatmap"):
        inject_adapters(model, cfg)


def test_location_prefix_matching_nothing():
    cfg = AdapterConfig(method="adapter", targets=["bev_encoder"])
    cfg.location_prefixes.bev_encoder = ["bev_encodr."]
    with pytest.raises(ValueError, match=r"bev_encoder.*no module name starts with.*bev_encoder"):
        inject_adapters(make_toy(), cfg)


def test_reduction_larger_than_channels():
    model = nn.Sequential(nn.Conv2d(3, 16, 3))
    with pytest.raises(ValueError, match=r"'0'.*reduction 8 is larger than the block's channels \(in 3"):
        inject_adapters(model, seq_cfg(reduction=8))


def test_injecting_twice():
    model = make_toy()
    inject_adapters(model, AdapterConfig(method="adapter"))
    with pytest.raises(ValueError, match="already holds injected adapters"):
        inject_adapters(model, AdapterConfig(method="ssf"))


def test_overlapping_targets_and_bad_config():
    model = nn.Sequential(nn.Sequential(nn.Conv2d(8, 8, 3)))
    cfg = seq_cfg()
    cfg.adapter_targets.backbone = LocationTargets(types=["Conv2d", "Sequential"], patterns=["0", "0.0"])
    with pytest.raises(ValueError, match="overlapping targets"):
        inject_adapters(model, cfg)
    with pytest.raises(ValueError, match="unknown preset"):
        AdapterConfig(preset="adapter_x")
    with pytest.raises(ValueError, match="unknown location"):
        AdapterConfig(targets=["neck"])
    with pytest.raises(ValueError, match="targets is empty"):
        inject_adapters(make_toy(), AdapterConfig(method="adapter", targets=[]))
    with pytest.raises(ValueError, match="mark_only_adapters_trainable: the model holds no adapters"):
        mark_only_adapters_trainable(make_toy())


def test_yaml_section_partial_override():
    from udga.engine.schema import config_from_dict

    cfg = config_from_dict({"adapters": {"method": "adapter", "preset": "adapter_s", "adapter_targets": {"head": {"patterns": ["shared.*"]}}}})
    a = cfg.adapters
    assert isinstance(a.adapter_targets, AdapterTargets) and a.adapter_targets.head.patterns == ["shared.*"]
    assert a.adapter_targets.backbone.kernel_sizes == [3]  # untouched locations keep their defaults
    names = inject_adapters(make_toy(), a)
    assert [n for n in names if n.startswith("head.")] == ["head.shared.0"]
    model = make_toy()
    inject_adapters(model, a)
    assert isinstance(model.head["shared"][0], AdapterLayer) and isinstance(model.head["heatmap"], nn.Conv2d)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_identity_and_autocast():
    device = torch.device("cuda")
    model = make_toy().to(device)
    batch = {k: v.to(device) for k, v in make_batch().items()}
    want = model(batch)
    inject_adapters(model, AdapterConfig(method="adapter"))
    assert all(p.device.type == "cuda" for p in model.parameters())
    assert max_diff(model(batch), want) <= 1e-6
    mark_only_adapters_trainable(model)
    model.train()
    with torch.autocast("cuda", dtype=torch.float16):
        out = model(batch)
    sum(v.float().square().mean() for v in out.values()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in trainable_parameters(model))


def test_retired_method_none_is_an_error_in_a_user_config_and_full_ft_in_history(tmp_path, caplog):
    """``adapters.method: none`` trained like ``full_ft``; configs and checkpoints of older runs still load."""
    import logging

    from udga.config import ConfigError, config_to_dict
    from udga.engine.schema import config_from_dict, load_config

    user = tmp_path / "pre.yaml"
    user.write_text("adapters:\n  method: none\n")
    with pytest.raises(ConfigError, match=r"'adapters.method' \(from .*pre.yaml\): 'none' is retired: use 'full_ft'"):
        load_config(user)
    with pytest.raises(ConfigError, match=r"adapters.method.*must be one of \['adapter', 'ssf', 'full_ft'\]"):
        load_config(user, ["adapters.method=nothing"])
    with caplog.at_level(logging.INFO, logger="udga.config"):
        assert load_config(user, history=True).adapters.method == "full_ft"
    assert "adapters.method=none read as full_ft" in caplog.text
    tree = config_to_dict(load_config(user, history=True))
    tree["adapters"]["method"] = "none"  # what checkpoints of older versions store
    assert config_from_dict(tree).adapters == AdapterConfig()
    assert tree["adapters"]["method"] == "none"  # the caller's tree is not edited
    with pytest.raises(ConfigError, match="retired"):
        config_from_dict(tree, history=False)
