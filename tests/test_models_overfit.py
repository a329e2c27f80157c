"""Overfit one real synthetic frame with the CPU preset: the detection loss halves and decoded boxes match GT.

The frame is rendered by ``udga.data.synthetic.generate`` and read back through the real
nuScenes-schema reader and ``DetectionDataset`` (no augmentation), so the whole chain
frame record -> batch -> geometry -> loss -> decode -> un-augmented ego frame is exercised.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from udga.data.build import build_dataset
from udga.data.config import DataConfig, DatasetConfig
from udga.data.dataset import collate
from udga.data.synthetic import generate
from udga.engine.schema import load_config
from udga.models.build import build_detector

ROOT = Path(__file__).resolve().parents[1]
STEPS = 60


@pytest.mark.slow
def test_overfit_one_synthetic_frame(tmp_path):
    cfg = load_config(ROOT / "configs/model/cpu_small.yaml")
    H, W = cfg.data.input_size
    root = generate(str(tmp_path), ["nusc"], scenes=1, frames=1, seed=0, width=W, height=H + 16)["roots"]["nusc"]
    data_cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=root), input_size=(H, W))
    batch = collate([build_dataset(data_cfg, "source", "train", train=False, depth_stride=cfg.model.backbone.out_stride)[0]])
    gt = batch["gt_boxes"][0]
    assert gt.shape[0] >= 5, "the synthetic frame should hold several cars in range"

    torch.manual_seed(0)
    model = build_detector(cfg.model, cfg.data.input_size)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
    det_losses = []
    for _ in range(STEPS):
        losses = model.loss(model(batch), batch)
        det_losses.append(float((losses["loss_heatmap"] + losses["loss_bbox"]).detach()))
        opt.zero_grad()
        sum(losses.values()).backward()
        opt.step()
    assert det_losses[-1] <= 0.5 * det_losses[0], det_losses

    model.eval()
    det = model.predict(batch)[0]
    boxes = det["boxes"][det["scores"] >= 0.3]
    dist = torch.cdist(gt[:, :2], boxes[:, :2])  # [M_gt, M_det] metres, key-frame ego frame (bev_aug = I)
    recall = float((dist.min(1).values < 1.0).float().mean())
    top = torch.cdist(det["boxes"][: gt.shape[0], :2], gt[:, :2]).min(1).values  # best detections -> nearest GT
    precision = float((top < 1.0).float().mean())
    print(f"recall {recall:.3f} precision {precision:.3f} det loss {det_losses[0]:.3f} -> {det_losses[-1]:.3f}")
    assert recall >= 0.9 and precision >= 0.9, (recall, precision, dist.min(1).values.tolist())
