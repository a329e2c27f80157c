"""Detector API: build from the presets, staged forward, losses (golden value), depth loss, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from udga.engine.schema import load_config
from udga.geometry import camera_to_ego_from_mount
from udga.models.backbone import ImageEncoder
from udga.models.build import build_detector
from udga.utils.tensors import parameter_counts
from udga.models.config import (
    BackboneConfig,
    BEVEncoderConfig,
    DepthNetConfig,
    HeadConfig,
    ModelConfig,
)
from udga.models.detector import lidar_depth_loss

ROOT = Path(__file__).resolve().parents[1]


TINY_INPUT = (32, 64)  # the tiny detector's input (data.input_size)


def tiny_config(**kw) -> ModelConfig:
    """2 cameras at stride 8 (for TINY_INPUT 32x64 images), 8 depth bins, 16x16 BEV."""
    base = dict(
        backbone=BackboneConfig(depth=18, out_stride=8, neck_channels=8),
        num_cameras=2, depth_bins=(2.0, 18.0, 2.0), context_channels=8,
        bev_range=12.8, bev_resolution=1.6,
        depthnet=DepthNetConfig(mid_channels=16, num_res_blocks=1, aspp_channels=8, aspp_dilations=(1, 2, 3), aspp_dropout=0.0),
        bev_encoder=BEVEncoderConfig(channels=(8, 16), blocks=(1, 1), strides=(1, 2), neck_channels=8),
        head=HeadConfig(shared_channels=8, head_channels=8, tasks=[[0], [1]], nms_radius=[2.0, 1.0]),
    )
    base.update(kw)
    return ModelConfig(**base)


def tiny_batch(cfg: ModelConfig, B: int = 2, seed: int = 0, input_size: tuple[int, int] = TINY_INPUT) -> dict:
    gen = torch.Generator().manual_seed(seed)
    N, (H, W), s = cfg.num_cameras, input_size, cfg.backbone.out_stride
    K = torch.tensor([[W / 2.0, 0, (W - 1) / 2], [0, W / 2.0, (H - 1) / 2], [0, 0, 1.0]])
    c2e = torch.stack([torch.tensor(camera_to_ego_from_mount(1.0, 0.0, 1.5, 0.0, 0.0, n * math.pi), dtype=torch.float32) for n in range(N)])
    lidar = torch.rand(B, N, H // s, W // s, generator=gen) * 20
    lidar[lidar < 5] = 0.0  # cells without LiDAR
    return {
        "imgs": torch.randn(B, N, 3, H, W, generator=gen),
        "intrinsics": K.expand(B, N, 3, 3).clone(),
        "cam2ego": c2e.expand(B, N, 4, 4).clone(),
        "img_aug": torch.eye(3).expand(B, N, 3, 3).clone(),
        "bev_aug": torch.eye(4).expand(B, 4, 4).clone(),
        "gt_boxes": [torch.tensor([[6.0, 1.0, 0.8, 4.0, 1.8, 1.5, 0.2], [-5.0, -2.0, 0.9, 0.8, 0.7, 1.7, 1.0]])] * B,
        "gt_labels": [torch.tensor([0, 1])] * B,
        "lidar_depth": lidar,
        "labelled": torch.ones(B, dtype=torch.bool),
    }


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    cfg = tiny_config()
    return cfg, build_detector(cfg, TINY_INPUT)


def test_presets_load_and_build():
    cfg = load_config(ROOT / "configs/model/cpu_small.yaml")
    model = build_detector(cfg.model, cfg.data.input_size)
    assert model.input_size == (96, 256) and model.lift_splat.grid == (64, 64) and parameter_counts(model)["total"] > 1e6
    r50 = load_config(ROOT / "configs/model/bevdepth_r50.yaml")
    assert r50.model.backbone.depth == 50 and r50.data.input_size == (256, 704) and r50.model.head.heads["reg"] == (2, 2)


def test_staged_forward_shapes(tiny):
    cfg, model = tiny
    batch = tiny_batch(cfg)
    preds = model(batch)
    assert preds["depth_logits"].shape == (2, 2, 8, 4, 8)
    assert preds["depth"].shape == batch["lidar_depth"].shape
    assert torch.all((preds["depth"] > 2.0) & (preds["depth"] < 18.0))
    assert preds["bev"].shape == (2, 8, 16, 16)
    assert [o["heatmap"].shape for o in preds["task_outputs"]] == [(2, 1, 16, 16)] * 2
    losses = model.loss(preds, batch)
    assert set(losses) == {"loss_heatmap", "loss_bbox", "loss_depth"}
    sum(losses.values()).backward()
    assert model.depthnet.depth_out.weight.grad.abs().sum() > 0
    assert model.image_encoder.trunk.conv1.weight.grad.abs().sum() > 0


def test_golden_loss():
    """Pinned losses of the seeded tiny model on the seeded tiny batch.

    Computed once with OMP_NUM_THREADS=1 (2 threads agree to 1e-6). Regenerate only after an
    intended change of the model, its initialisation or the losses: run
    ``pytest tests/test_models_detector.py -k golden -s`` and copy the printed dict into GOLDEN.
    """
    GOLDEN = {"loss_heatmap": 4.85485, "loss_bbox": 3.28634, "loss_depth": 9.35745 / 3.0}  # L_d unweighted (λ_d was 3)
    torch.manual_seed(0)
    cfg = tiny_config()
    model = build_detector(cfg, TINY_INPUT)
    batch = tiny_batch(cfg, seed=1)
    losses = {k: float(v.detach()) for k, v in model.loss(model(batch), batch).items()}
    print(losses)
    for key, value in GOLDEN.items():
        assert losses[key] == pytest.approx(value, rel=2e-3), key


def test_depth_loss_hand_value_and_off_switch(tiny):
    logits = torch.zeros(1, 1, 4, 1, 2)  # uniform over 4 bins
    lidar = torch.tensor([[[[3.5, 0.0]]]])  # bin floor((3.5 - 2) / 1) = 1 on cell 0, nothing on cell 1
    value = lidar_depth_loss(logits, lidar, (2.0, 6.0, 1.0))
    expected = -math.log(0.25) - 3 * math.log(0.75)  # BCE over 4 bins of one valid cell
    assert float(value) == pytest.approx(expected, rel=1e-6)
    cfg = tiny_config()
    model = build_detector(cfg, TINY_INPUT)
    batch = tiny_batch(cfg)
    del batch["lidar_depth"]
    assert "loss_depth" not in model.loss(model(batch), batch, depth_loss=False)
    with pytest.raises(KeyError, match="lidar_depth"):
        model.loss(model(batch), batch)


def test_unlabelled_samples_give_no_detection_loss(tiny):
    cfg, model = tiny
    batch = tiny_batch(cfg)
    batch["labelled"] = torch.tensor([False, False])
    losses = model.loss(model(batch), batch)
    assert float(losses["loss_heatmap"].detach()) == 0.0 and float(losses["loss_depth"].detach()) > 0


def test_predict_returns_ego_frame_boxes(tiny):
    cfg, model = tiny
    batch = tiny_batch(cfg)
    model.eval()
    try:
        out = model.predict(batch)
    finally:
        model.train()
    assert len(out) == 2 and out[0]["boxes"].shape[1] == 7
    assert out[0]["boxes"].shape[0] == out[0]["scores"].shape[0] == out[0]["labels"].shape[0]


def test_any_camera_count_when_num_cameras_is_zero():
    """model.num_cameras = 0 accepts rigs of any size (Waymo's 5 -> nuScenes' 6): same per-camera weights."""
    import dataclasses

    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_config(), num_cameras=0)
    model = build_detector(cfg, TINY_INPUT).eval()
    two = tiny_batch(dataclasses.replace(cfg, num_cameras=2), B=1)
    one = {k: (v[:, :1] if k in ("imgs", "intrinsics", "cam2ego", "img_aug", "lidar_depth") else v) for k, v in two.items()}
    with torch.no_grad():
        assert model(two)["depth"].shape[1] == 2
        assert model(one)["depth"].shape[1] == 1
        # the per-camera depth of camera 0 does not depend on how many cameras come with it
        assert torch.allclose(model(two)["depth"][:, :1], model(one)["depth"], atol=1e-5)


def test_camera_mismatch_names_both(tiny):
    cfg, model = tiny
    batch = tiny_batch(cfg)
    bad = {**batch, "imgs": batch["imgs"][:, :1]}
    with pytest.raises(ValueError, match=r"1 cameras.*expects 2"):
        model(bad)
    bad = {**batch, "imgs": torch.zeros(2, 2, 3, 32, 96)}
    with pytest.raises(ValueError, match=r"32x96.*32x64"):
        model(bad)


def test_pretrained_missing_path_and_bad_keys(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pth"):
        ImageEncoder(18, 8, 8, pretrained=str(tmp_path / "nope.pth"))
    good = ImageEncoder(18, 8, 8).trunk.state_dict()
    state = {k: v for k, v in good.items() if k != "layer1.0.conv1.weight"}
    state["extra.weight"] = torch.zeros(1)
    state["fc.weight"] = torch.zeros(1000, 512)  # the ImageNet classifier is ignored
    path = tmp_path / "bad.pth"
    torch.save(state, path)
    with pytest.raises(ValueError, match=r"missing keys \(1\): \['layer1.0.conv1.weight'\][\s\S]*unexpected keys \(1\): \['extra.weight'\]"):
        ImageEncoder(18, 8, 8, pretrained=str(path))
    torch.save({**good, "fc.bias": torch.zeros(1000)}, path)
    enc = ImageEncoder(18, 8, 8, pretrained=str(path), frozen_stages=1)
    torch.testing.assert_close(enc.trunk.conv1.weight, good["conv1.weight"])
    assert not enc.trunk.layer1[0].conv1.weight.requires_grad and enc.trunk.layer2[0].conv1.weight.requires_grad
    enc.train()
    assert not enc.trunk.bn1.training and enc.trunk.layer2.training


def test_truncated_trunk_keeps_first_stages_and_loads_full_weights(tmp_path):
    full = ImageEncoder(18, 8, 8)
    enc = ImageEncoder(18, 8, 8, num_stages=2)
    assert not hasattr(enc.trunk, "layer3") and not hasattr(enc.trunk, "layer4")
    # ResNet-18 stem + layer1 + layer2: 9,536 + 147,968 + 525,568 parameters
    assert sum(p.numel() for p in enc.trunk.parameters()) == 683_072
    out = enc(torch.zeros(2, 3, 32, 64))
    assert out.shape == (2, 2 * 8, 4, 8)  # two levels of 8 channels at stride 8
    path = tmp_path / "r18.pth"
    torch.save(full.trunk.state_dict(), path)  # a whole ResNet-18 file: layer3/layer4 are dropped
    loaded = ImageEncoder(18, 8, 8, pretrained=str(path), num_stages=2)
    torch.testing.assert_close(loaded.trunk.layer2[1].conv2.weight, full.trunk.layer2[1].conv2.weight)
    with pytest.raises(ValueError, match="frozen_stages must be in \\[-1, num_stages=2\\], got 3"):
        ImageEncoder(18, 8, 8, frozen_stages=3, num_stages=2)
    with pytest.raises(ValueError, match="num_stages must be in \\[1, 4\\], got 5"):
        ImageEncoder(18, 8, 8, num_stages=5)


def test_input_size_checked_against_deepest_kept_stage():
    two = tiny_config(backbone=BackboneConfig(depth=18, out_stride=8, neck_channels=8, num_stages=2))
    build_detector(two, (40, 80))  # 40x80 is divisible by 8 (layer2's stride): fine with two stages
    with pytest.raises(ValueError, match=r"data.input_size 40x80 must be divisible by 32.*num_stages=4"):
        build_detector(tiny_config(), (40, 80))
    with pytest.raises(ValueError, match=r"data.input_size 36x64 is not divisible by model.backbone.out_stride 8"):
        build_detector(tiny_config(), (36, 64))


def test_autocast_head_and_depth_loss_in_fp32(tiny):
    cfg, model = tiny
    batch = tiny_batch(cfg)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        preds = model(batch)
        losses = model.loss(preds, batch)
    assert preds["task_outputs"][0]["heatmap"].dtype == torch.float32
    assert all(v.dtype == torch.float32 and torch.isfinite(v) for v in losses.values())


def test_train_step_benchmark_runs():
    from udga.benchmarks.model import benchmark_train_step, random_batch

    res = benchmark_train_step(tiny_config(), TINY_INPUT, steps=1, warmup=0)
    assert res["step_s"] > 0 and res["cameras"] == 2 and res["input_size"] == [32, 64]
    assert random_batch(tiny_config(), TINY_INPUT, batch_size=3)["imgs"].shape == (3, 2, 3, 32, 64)


def test_prev_depth_on_previous_frame():
    torch.manual_seed(0)
    cfg = tiny_config(prev_depth=True)
    model = build_detector(cfg, TINY_INPUT)
    batch = tiny_batch(cfg)
    batch["prev"] = {k: batch[k] for k in ("imgs", "intrinsics", "cam2ego", "img_aug")}  # the same views again
    preds = model(batch)
    assert preds["prev_depth_logits"].shape == preds["depth_logits"].shape and not preds["prev_depth"].requires_grad
    torch.testing.assert_close(preds["prev_depth"], preds["depth"].detach(), rtol=1e-4, atol=1e-4)
    model.eval()
    assert "prev_depth" not in model(batch)


def test_scaled_camera_vector_is_resolution_free_and_has_no_batch_statistics():
    from udga.models.depthnet import DepthNet, camera_vector

    K = torch.tensor([[1266.4, 0.0, 816.3], [0.0, 1266.4, 491.5], [0.0, 0.0, 1.0]])
    half = torch.diag(torch.tensor([0.5, 0.5, 1.0]))
    cam2ego = torch.eye(4)
    cam2ego[:3, 3] = torch.tensor([1.7, 0.0, 1.5])
    bev = torch.eye(4)[None]

    def vec(K_stored, resize, size):  # one camera stored with K_stored, resized by `resize` to the input
        ida = torch.diag(torch.tensor([resize, resize, 1.0]))
        return camera_vector(K_stored[None, None], ida[None, None], bev, cam2ego[None, None], size)[0, 0]

    # the same camera stored at 1600x900 or 800x450, both resized to a 64x160 input: same scaled intrinsics
    a, b = vec(K, 0.1, (64, 160)), vec(half @ K, 0.2, (64, 160))
    torch.testing.assert_close(a[:4], b[:4])
    torch.testing.assert_close(a[:4], torch.tensor([1266.4 * 0.1 / 160, 1266.4 * 0.1 / 64, 816.3 * 0.1 / 160, 491.5 * 0.1 / 64]))
    assert vec(K, 0.1, None)[2] == pytest.approx(816.3)  # BEVDepth's vector: stored pixels
    net = DepthNet(16, 8, 4, 6, 1, 4, (1, 2, 3), 0.0, camera_norm="scaled")
    assert not any("cam_bn" in name for name, _ in net.named_buffers())
    with pytest.raises(ValueError, match="camera_norm must be one of"):
        DepthNet(16, 8, 4, 6, camera_norm="layernorm")
    cfg = tiny_config(depthnet=DepthNetConfig(mid_channels=16, num_res_blocks=1, aspp_channels=8,
                                              aspp_dilations=(1, 2, 3), aspp_dropout=0.0, camera_norm="scaled"))
    model = build_detector(cfg, TINY_INPUT)
    assert model.depthnet.camera_norm == "scaled"
    batch = tiny_batch(cfg)
    losses = model.loss(model(batch), batch)
    assert all(torch.isfinite(v) for v in losses.values())


def test_trunk_stem_equals_the_nchw_reference_bit_for_bit():
    """The stem pools in channels-last memory (a CPU speed-up): values and input gradients must be
    exactly those of torchvision's NCHW stem."""
    enc = ImageEncoder(18, 8, 8, num_stages=2)
    t = enc.trunk
    x = torch.randn(3, 3, 32, 64, requires_grad=True)
    out = t(x)
    ref_x = x.detach().clone().requires_grad_()
    stem = t.maxpool(t.relu(t.bn1(t.conv1(ref_x))))  # NCHW throughout
    c1 = t.layer1(stem)
    ref = [c1, t.layer2(c1)]
    assert all(torch.equal(a, b) for a, b in zip(out, ref))
    g = [torch.randn_like(o) for o in out]
    torch.autograd.backward(out, g)
    torch.autograd.backward(ref, g)
    assert torch.equal(x.grad, ref_x.grad)
