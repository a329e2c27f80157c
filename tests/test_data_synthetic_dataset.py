"""The dataset on a generated synthetic root: the real reader path, LiDAR depth vs the renderer's depth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from udga.data.build import build_dataloader, build_dataset
from udga.data.config import AugmentConfig, DataConfig, DatasetConfig
from udga.data.synthetic import generate

W, H, S = 128, 72, 8


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    return generate(str(out), ["nusc"], scenes=2, frames=2, seed=0, width=W, height=H, save_depth=True)["roots"]["nusc"]


def _cfg(root: str, **kw) -> DataConfig:
    return DataConfig(source=DatasetConfig(format="nuscenes", root=root), input_size=(64, 128),
                      load_prev=True, **kw)


def test_lidar_depth_agrees_with_rendered_depth(synth):
    ds = build_dataset(_cfg(synth), "source", "train", train=False, depth_stride=S)
    s = ds[0]
    fr = ds.frames[0]
    assert s["imgs"].shape == (6, 3, 64, 128) and s["lidar_depth"].shape == (6, 8, 16)
    checked = 0
    for n, cam in enumerate(fr.cameras):
        A = s["img_aug"][n].numpy()
        np.testing.assert_allclose(A, [[1, 0, 0], [0, 1, -8], [0, 0, 1]], atol=1e-6)  # eval: crop 8 rows, no resize
        true = np.load(cam.image_path.replace("/samples/", "/depth/").rsplit(".", 1)[0] + ".npz")["depth"][8:]  # [64, 128]
        true = np.where(true > 0, true, np.nan)
        lidar = s["lidar_depth"][n].numpy()
        for r, c in zip(*np.nonzero(lidar)):
            win = true[max(0, r * S - 1): r * S + S + 1, max(0, c * S - 1): c * S + S + 1]  # the cell, dilated by 1 px
            if np.all(np.isnan(win)):
                continue
            lo, hi = np.nanmin(win), np.nanmax(win)
            assert lo * 0.97 - 0.05 <= lidar[r, c] <= hi * 1.03 + 0.05, (cam.name, r, c, lidar[r, c], lo, hi)
            checked += 1
    assert checked > 100


def test_training_batch_on_generated_root(synth):
    aug = AugmentConfig(resize_range=(1.0, 1.2), rotation=(-3, 3))
    ds = build_dataset(_cfg(synth, augment=aug), "source", "train", train=True, depth_stride=S)
    b = next(iter(build_dataloader(ds, batch_size=2, num_workers=0, shuffle=False, seed=0)))
    assert b["imgs"].shape == (2, 6, 3, 64, 128) and b["prev"]["valid"].tolist() == [False, True]
    for boxes, labels, m in zip(b["gt_boxes"], b["gt_labels"], b["meta"]):
        fr = next(f for f in ds.frames if f.frame_id == m["frame_id"])
        n_cars = sum(c == "vehicle.car" for c in fr.categories)
        assert 0 < boxes.shape[0] <= n_cars and torch.all(labels == 0)
    assert float((b["lidar_depth"] > 0).float().mean()) > 0.3
