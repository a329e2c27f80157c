"""The native-resolution data path: reduced JPEG decoding (data.reduced_decode) against a full decode + resize, the
same geometry either way, and the batched moving-object ray test against its one-box-at-a-time original."""

from __future__ import annotations

import numpy as np
import pytest

from udga.data import dataset as dataset_module
from udga.data.augment import ImageAugParams, decode_reduction, sample_image_aug, warp_image
from udga.data.config import AugmentConfig
from udga.data.dataset import DetectionDataset
from udga.data.formats import read_frames
from udga.data.formats.io import DataFileError, decode_image, load_image
from udga.data.motion import ray_box_hits

HW, INPUT = (180, 320), (64, 160)  # stored image, network input: the evaluation scale is 0.5, decoded at 1/2
# measured on this world (and on 1600x900 -> 256x704 frames): mean |difference| 0.7-1.1 of 255 levels, 99th
# percentile 13 (edges); the bounds leave room for other JPEG libraries
MEAN_BOUND, P99_BOUND = 2.0, 20.0


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    from udga.data.synthetic import generate

    out = tmp_path_factory.mktemp("world320")
    generate(str(out), ["nusc"], scenes=1, frames=2, seed=0, width=HW[1], height=HW[0])
    return read_frames("nuscenes", str(out / "nusc"), "v1.0-trainval", None, index_cache="off")


def _dataset(frames, reduced: bool, train: bool) -> DetectionDataset:
    return DetectionDataset(frames, classes=["car"], class_map={"vehicle.car": "car"}, input_size=INPUT,
                            img_mean=(0.485, 0.456, 0.406), img_std=(0.229, 0.224, 0.225), depth_stride=16,
                            augment=AugmentConfig() if train else None, train=train, load_prev=True, reduced_decode=reduced)


def test_decode_reduction_follows_the_resize():
    p = ImageAugParams(scale=704 / 1600, crop=(0, 0), flip=False, rotation=0.0)
    assert decode_reduction((900, 1600), p) == 2  # nuScenes: 1600 -> 704
    assert decode_reduction((900, 1600), ImageAugParams(0.2, (0, 0), False, 0.0)) == 4  # 900 / 8 is no integer
    assert decode_reduction((1080, 1920), ImageAugParams(0.12, (0, 0), False, 0.0)) == 8
    assert decode_reduction((900, 1600), ImageAugParams(0.55, (0, 0), False, 0.0)) == 1  # would enlarge 800 x 450
    assert decode_reduction((901, 1600), p) == 1


def test_reduced_decode_is_close_to_full_decode_and_resize(frames):
    diffs = []
    for cam in frames[0].cameras:
        p = sample_image_aug(np.random.default_rng(0), HW, INPUT, None)
        assert decode_reduction(HW, p) == 2
        reduced = decode_image(cam.image_path, HW, reduce=2)
        assert reduced.shape == (HW[0] // 2, HW[1] // 2, 3)
        full = warp_image(decode_image(cam.image_path, HW), INPUT, p).astype(np.int16)
        diffs.append(np.abs(warp_image(reduced, INPUT, p, HW).astype(np.int16) - full))
    d = np.stack(diffs)
    assert 0 < d.mean() <= MEAN_BOUND and np.percentile(d, 99) <= P99_BOUND
    with pytest.raises(DataFileError, match="decoded at 1/2"):
        decode_image(frames[0].cameras[0].image_path, (HW[0] + 2, HW[1]), reduce=2)
    assert np.array_equal(load_image(frames[0].cameras[0].image_path), decode_image(frames[0].cameras[0].image_path)[..., ::-1])


@pytest.mark.parametrize("train", [False, True])
def test_reduced_decode_keeps_the_geometry(frames, train, monkeypatch):
    import torch

    used = []
    real = dataset_module.decode_image
    monkeypatch.setattr(dataset_module, "decode_image", lambda *a, **k: used.append(k.get("reduce", 1)) or real(*a, **k))
    samples = {}
    for reduced in (False, True):
        torch.manual_seed(0)
        samples[reduced] = [_dataset(frames, reduced, train)[i] for i in range(len(frames))]
    assert 2 in used and 1 in used  # both paths ran
    for full, red in zip(samples[False], samples[True]):
        for key in ("intrinsics", "cam2ego", "img_aug", "img_valid", "lidar_depth", "gt_boxes", "moving", "bev_aug"):
            assert torch.equal(full[key], red[key]), key
        for key in ("img_aug", "img_valid", "intrinsics", "cur_from_prev", "moving"):
            assert torch.equal(full["prev"][key], red["prev"][key]), key
        levels = (full["imgs"] - red["imgs"]).abs() * 0.226 * 255  # normalised -> 8-bit levels (std ~0.226)
        assert levels.mean() <= MEAN_BOUND


def test_normalisation_table_equals_the_arithmetic(frames):
    ds = _dataset(frames, False, False)
    out = ds[0]["imgs"].numpy()
    for n, cam in enumerate(frames[0].cameras):
        p = sample_image_aug(np.random.default_rng(0), HW, INPUT, None)
        rgb = warp_image(load_image(cam.image_path, HW), INPUT, p).astype(np.float32).transpose(2, 0, 1) / 255.0
        assert np.array_equal(out[n], (rgb - ds.mean) / ds.std)  # bit for bit


def _ray_box_hits_one_by_one(origin, dirs, boxes, margin):
    """The loop over boxes that ray_box_hits replaced (its reference)."""
    hit = np.zeros(dirs.shape[0], dtype=bool)
    for box in np.asarray(boxes, dtype=np.float64).reshape(-1, 7):
        c, s = np.cos(box[6]), np.sin(box[6])
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        o, d = R @ (origin - box[:3]), dirs @ R.T
        half = box[3:6] / 2.0 + margin
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-half - o) / d, (half - o) / d
        inside_slab = np.abs(o) <= half
        lo = np.where(d == 0, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2)).max(1)
        hi = np.where(d == 0, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2)).min(1)
        hit |= (hi >= np.maximum(lo, 0.0)) & (hi > 0)
    return hit


def test_batched_ray_box_hits_equal_the_loop():
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(400, 3))
    dirs[:40, 2] = 0.0  # rays parallel to a slab
    dirs[40:60, :2] = 0.0
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    boxes = np.concatenate([rng.uniform(-10, 10, (150, 3)), rng.uniform(1, 5, (150, 3)), rng.uniform(-3, 3, (150, 1))], 1)
    boxes[0, :3] = 0.0  # the origin inside a box
    for origin in (np.zeros(3), np.array([1.5, -2.0, 0.5])):
        for k in (0, 1, 70, 150):  # none, one, a batch and more than a batch
            got, ref = ray_box_hits(origin, dirs, boxes[:k], 0.25), _ray_box_hits_one_by_one(origin, dirs, boxes[:k], 0.25)
            assert np.array_equal(got, ref)
    assert ref.any() and not ref.all()
