"""Training-step timing of a detector preset on a random batch (for ``tools/benchmark.py``).

``benchmark_train_step(cfg.model, cfg.data.input_size)`` builds the detector, makes a batch of ``num_cameras``
cameras on a ring (yaw 360/N apart, 1.6 m up, looking outwards) with random images, two
boxes per sample and random LiDAR depth, and times forward + loss + backward + AdamW step.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Sequence

import torch

from udga.geometry import camera_to_ego_from_mount
from udga.models.build import build_detector
from udga.models.config import ModelConfig
from udga.utils.tensors import parameter_counts

__all__ = ["benchmark_train_step", "random_batch"]


def random_batch(cfg: ModelConfig, input_size: Sequence[int], batch_size: int = 1, seed: int = 0,
                 device: str | torch.device = "cpu") -> dict:
    """A batch following the contract of docs/ARCHITECTURE.md, sized for ``cfg`` and ``input_size`` (H, W)."""
    gen = torch.Generator().manual_seed(seed)
    B, N = batch_size, cfg.num_cameras
    H, W = (int(v) for v in input_size)
    s = cfg.backbone.out_stride
    K = torch.tensor([[W / 2.0, 0.0, (W - 1) / 2], [0.0, W / 2.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
    c2e = torch.stack([torch.tensor(camera_to_ego_from_mount(1.0, 0.0, 1.6, 0.0, 0.0, 2 * math.pi * n / N),
                                    dtype=torch.float32) for n in range(N)])
    boxes = torch.tensor([[10.0, 2.0, 0.8, 4.5, 1.9, 1.6, 0.3], [-15.0, -6.0, 0.9, 4.2, 1.8, 1.5, -1.2]])
    batch = {
        "imgs": torch.randn(B, N, 3, H, W, generator=gen),
        "intrinsics": K.expand(B, N, 3, 3).clone(),
        "cam2ego": c2e.expand(B, N, 4, 4).clone(),
        "img_aug": torch.eye(3).expand(B, N, 3, 3).clone(),
        "img_valid": torch.ones(B, N, H, W, dtype=torch.bool),
        "bev_aug": torch.eye(4).expand(B, 4, 4).clone(),
        "lidar_depth": torch.rand(B, N, H // s, W // s, generator=gen) * 60,
        "labelled": torch.ones(B, dtype=torch.bool),
    }
    batch = {k: v.to(device) for k, v in batch.items()}
    batch["gt_boxes"] = [boxes.to(device)] * B
    batch["gt_labels"] = [torch.zeros(2, dtype=torch.long, device=device)] * B
    return batch


def benchmark_train_step(cfg: ModelConfig, input_size: Sequence[int], batch_size: int = 1, steps: int = 5,
                         warmup: int = 1, device: str | torch.device = "cpu") -> dict:
    """Median seconds of one training step of the ``cfg`` detector on ``input_size`` (H, W) images; returns
    ``{step_s, params_m, threads, batch_size, cameras, input_size}``."""
    torch.manual_seed(0)
    model = build_detector(cfg, input_size).to(device)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    batch = random_batch(cfg, input_size, batch_size, device=device)
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        losses = model.loss(model(batch), batch)
        opt.zero_grad()
        sum(losses.values()).backward()
        opt.step()
        if torch.device(device).type == "cuda":
            torch.cuda.synchronize(device)
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return {"step_s": statistics.median(times), "params_m": parameter_counts(model)["total"] / 1e6,
            "threads": torch.get_num_threads(), "batch_size": batch_size, "cameras": cfg.num_cameras,
            "input_size": [int(v) for v in input_size]}
