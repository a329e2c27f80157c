"""Activation checkpointing of the image trunk and the DepthNet's residual blocks (model.backbone.checkpointing,
model.depthnet.checkpointing): the same loss, gradients and BatchNorm running statistics as without it."""

from __future__ import annotations

import torch

from udga.benchmarks.model import random_batch
from udga.engine.schema import load_config
from udga.models.blocks import run_checkpointed
from udga.models.build import build_detector


def _step(model: torch.nn.Module, batch: dict) -> tuple[float, dict[str, torch.Tensor]]:
    torch.manual_seed(1)  # the ASPP dropout draws the same mask in both models
    losses = model.loss(model(batch), batch)
    total = sum(losses.values())
    total.backward()
    return float(total.detach()), {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}


def test_checkpointing_keeps_loss_gradients_and_running_statistics():
    cfg = load_config("configs/model/cpu_tiny.yaml", ["model.depthnet.num_res_blocks=2"])
    torch.manual_seed(0)
    plain = build_detector(cfg.model, cfg.data.input_size).train()
    torch.manual_seed(0)
    ckpt = build_detector(load_config("configs/model/cpu_tiny.yaml", ["model.depthnet.num_res_blocks=2", "model.backbone.checkpointing=true",
                                                                      "model.depthnet.checkpointing=true"]).model, cfg.data.input_size).train()
    ckpt.load_state_dict(plain.state_dict())
    assert ckpt.image_encoder.trunk.checkpointing and ckpt.depthnet.checkpointing and not plain.depthnet.checkpointing
    batch = random_batch(cfg.model, cfg.data.input_size, batch_size=1, seed=3)
    loss0, grads0 = _step(plain, batch)
    loss1, grads1 = _step(ckpt, batch)
    assert loss0 == loss1
    assert grads0.keys() == grads1.keys() and len(grads0) > 10
    for name in grads0:
        torch.testing.assert_close(grads1[name], grads0[name], rtol=1e-5, atol=1e-7, msg=name)
    for (name, b0), (_, b1) in zip(plain.named_buffers(), ckpt.named_buffers()):  # updated once, not twice
        torch.testing.assert_close(b1, b0, rtol=0, atol=0, msg=name)


def test_run_checkpointed_recomputes_without_touching_batchnorm_statistics():
    block = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3, padding=1), torch.nn.BatchNorm2d(4), torch.nn.ReLU()).train()
    x = torch.randn(2, 3, 8, 8, requires_grad=True)
    y = run_checkpointed(block, x)
    mean, tracked = block[1].running_mean.clone(), int(block[1].num_batches_tracked)
    y.sum().backward()  # the recomputation runs the block again in training mode
    assert torch.equal(block[1].running_mean, mean) and int(block[1].num_batches_tracked) == tracked == 1
    assert block[1].momentum == 0.1 and x.grad is not None
    with torch.no_grad():  # no backward follows: a plain call
        assert torch.equal(run_checkpointed(block.eval(), x), block(x))
