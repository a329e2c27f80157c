"""The released code's ext aug (data.augment.yaw_copies): each frame again with its ego frame yawed by -90, 90 or
180 degrees; boxes turn with it, the images and the LiDAR depth targets do not change."""

from __future__ import annotations

import numpy as np
import pytest

from udga.data.augment import transform_boxes
from udga.data.build import build_dataset
from udga.data.config import AugmentConfig, DataConfig, DatasetConfig
from udga.data.synthetic import generate

STILL = dict(resize_range=(1.0, 1.0), flip=False, rotation=(0.0, 0.0), bev_rotation=(0.0, 0.0), bev_scale=(1.0, 1.0),
             bev_flip_x=0.0, bev_flip_y=0.0)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> str:
    return generate(str(tmp_path_factory.mktemp("yaw")), ["nusc"], scenes=2, frames=2, seed=0, width=192, height=108)["roots"]["nusc"]


def _ds(root: str, train: bool = True, copies: int = 1):
    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=root), input_size=(64, 160), load_prev=True,
                     augment=AugmentConfig(yaw_copies=copies, **STILL))
    return build_dataset(cfg, "source", "train", train=train, depth_stride=8)


def test_a_yawed_copy_has_the_originals_images_and_depth_targets_and_turned_boxes(root):
    ds = _ds(root)
    N = len(ds.frames)
    assert len(ds) == 2 * N and len(_ds(root, train=False)) == N and len(_ds(root, copies=0)) == N
    for i in range(N):
        a, b = ds[i], ds[i + N]
        for key in ("imgs", "lidar_depth", "img_aug", "intrinsics", "cam2ego"):
            np.testing.assert_array_equal(a[key].numpy(), b[key].numpy(), err_msg=key)
        np.testing.assert_array_equal(a["prev"]["cur_from_prev"].numpy(), b["prev"]["cur_from_prev"].numpy())
        np.testing.assert_allclose(a["bev_aug"].numpy(), np.eye(4), atol=1e-6)
        R = b["bev_aug"].numpy().astype(np.float64)
        yaw = round(float(np.degrees(np.arctan2(R[1, 0], R[0, 0]))))
        assert yaw in (-90, 90, 180, -180) and np.allclose(R[2:, 2:], np.eye(2))
        if len(a["gt_boxes"]):
            turned = transform_boxes(a["gt_boxes"].numpy().astype(np.float64), R)
            keep = np.all(np.abs(turned[:, :2]) <= 51.2, axis=1)  # the box range is square: a turn keeps every box
            np.testing.assert_allclose(b["gt_boxes"].numpy(), turned[keep], atol=1e-4)
    assert len(ds[0]["gt_boxes"]) > 0
