"""The virtual camera at evaluation (data.<domain>.virtual_focal) and the padding mask of the lift
(model.mask_padding_context): a zero-label way to put a target rig's images at the source rig's focal length."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from udga.benchmarks.model import random_batch
from udga.data.augment import image_aug_matrix, sample_image_aug, valid_region, virtual_camera_aug, warp_image
from udga.data.build import build_dataset
from udga.data.config import DataConfig, DatasetConfig
from udga.data.synthetic import generate
from udga.engine.schema import load_config
from udga.models.build import build_detector

K = np.array([[300.0, 0, 170.0], [0, 300.0, 95.0], [0, 0, 1]])  # a stored 352x198 image
HW, OUT = (198, 352), (64, 160)


@pytest.mark.parametrize("focal", [60.0, 90.0, 140.0])
def test_virtual_camera_puts_the_focal_length_and_keeps_the_principal_point(focal):
    p = virtual_camera_aug(HW, OUT, K, focal)
    KA = image_aug_matrix(HW, OUT, p) @ K
    plain = image_aug_matrix(HW, OUT, sample_image_aug(np.random.default_rng(0), HW, OUT, None)) @ K
    assert KA[0, 0] == pytest.approx(focal, rel=0.02) and KA[1, 1] == pytest.approx(focal, rel=0.02)  # the resized size is whole pixels
    np.testing.assert_allclose(KA[:2, 2], plain[:2, 2], atol=0.5)


@pytest.mark.parametrize("focal", [60.0, 140.0])
def test_a_point_lands_where_the_resampled_image_shows_it(focal):
    """A bright dot of the stored image appears in the warped input at img_aug @ (u, v, 1), to 0.2 px."""
    p = virtual_camera_aug(HW, OUT, K, focal)
    A = image_aug_matrix(HW, OUT, p)
    vv, uu = np.mgrid[0:HW[0], 0:HW[1]].astype(np.float64)
    for u, v in ((150.3, 80.7), (200.0, 120.2)):
        img = np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / (2 * 6.0 ** 2))
        out = warp_image((img[..., None].repeat(3, 2) * 250).astype(np.float32), OUT, p)[..., 0]
        ys, xs = np.mgrid[0:OUT[0], 0:OUT[1]]
        w = np.clip(out - out.max() * 0.2, 0, None)
        got = np.array([(xs * w).sum() / w.sum(), (ys * w).sum() / w.sum()])
        want = (A @ np.array([u, v, 1.0]))[:2]
        np.testing.assert_allclose(got, want, atol=0.2)
    assert (not valid_region(HW, OUT, p).all()) == (focal < 90.0)  # zooming out pads the input


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> str:
    return generate(str(tmp_path_factory.mktemp("vcam")), ["nusc"], scenes=2, frames=2, seed=0, width=192, height=108)["roots"]["nusc"]


def test_the_evaluation_dataset_resamples_the_named_cameras(root):
    def cfg(vf):
        return DataConfig(source=DatasetConfig(format="nuscenes", root=root, virtual_focal=vf), input_size=(64, 160))
    plain = build_dataset(cfg({}), "source", "val", train=False, depth_stride=8)[0]
    virt = build_dataset(cfg({"CAM_FRONT": 70.0, "*": 50.0}), "source", "val", train=False, depth_stride=8)
    s = virt[0]
    names = [c.name for c in virt.frames[0].cameras]
    f = (s["img_aug"] @ s["intrinsics"])[:, 0, 0].numpy()
    for n, name in enumerate(names):
        assert f[n] == pytest.approx(70.0 if name == "CAM_FRONT" else 50.0, rel=0.02)
    assert not bool(s["img_valid"].all()) and bool(plain["img_valid"].all())
    with pytest.raises(ValueError, match="CAM_NOSE"):
        build_dataset(cfg({"CAM_NOSE": 70.0}), "source", "val", train=False, depth_stride=8)
    with pytest.raises(ValueError, match="augmentation"):
        build_dataset(cfg({"*": 70.0}), "source", "train", train=True, depth_stride=8)


def test_padding_cells_lift_no_context():
    cfg = load_config("configs/synthetic/lyft2nusc_dt.yaml")
    size = tuple(cfg.data.input_size)
    batch = random_batch(cfg.model, size)
    batch["img_valid"][:, :, :, :40] = False  # the left quarter is padding: 5 of 20 cell columns
    torch.manual_seed(0)
    plain = build_detector(cfg.model, size).eval()
    masked = build_detector(dataclasses.replace(cfg.model, mask_padding_context=True), size).eval()
    masked.load_state_dict(plain.state_dict())
    with torch.no_grad():
        a, b = plain(batch), masked(batch)
    assert float(b["context"][..., :5].abs().max()) == 0.0 and float(a["context"][..., :5].abs().max()) > 0
    torch.testing.assert_close(a["context"][..., 5:], b["context"][..., 5:])
    del batch["img_valid"]
    with pytest.raises(KeyError, match="img_valid"):
        masked(batch)


def test_the_zero_label_config_puts_each_nusc_camera_at_the_lyft_cameras_input_focal():
    """configs/synthetic/lyft2nusc_dt_vcam.yaml: per channel, the focal length the evaluation transform gives the lyft
    camera of that name at the network input (the source rig the DT base was trained on), and the lift's padding mask."""
    from udga.data.synthetic.rigs import load_rig

    cfg = load_config("configs/synthetic/lyft2nusc_dt_vcam.yaml", [])
    out = tuple(cfg.data.input_size)
    source = {}
    for cam in load_rig("lyft").cameras:
        Kc = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
        hw = (cam.height, cam.width)
        source[cam.name] = (image_aug_matrix(hw, out, sample_image_aug(np.random.default_rng(0), hw, out, None)) @ Kc)[0, 0]
    assert set(cfg.data.target.virtual_focal) == set(source)
    for name, focal in cfg.data.target.virtual_focal.items():
        assert focal == pytest.approx(source[name], rel=1e-6), name
    assert cfg.model.mask_padding_context and not cfg.data.source.virtual_focal
