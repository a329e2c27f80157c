"""The dataset: augmentation consistency, LiDAR depth maps, temporal pairs, few labels, collate, bad input."""

from __future__ import annotations

import dataclasses
import logging
import os

import cv2
import numpy as np
import pytest
import torch

from fixtures.nusc_tiny import write_nusc_tiny
from udga.data.augment import bev_aug_matrix, transform_boxes
from udga.data.build import build_dataloader, build_dataset
from udga.data.config import AugmentConfig, DataConfig, DatasetConfig
from udga.data.dataset import DetectionDataset, collate
from udga.data.formats import read_frames
from udga.data.formats.io import DataFileError
from udga.geometry import box_corners, invert_transform, transform_points

MEAN, STD = (0.4, 0.5, 0.6), (0.2, 0.25, 0.3)
STRONG = AugmentConfig(resize_range=(0.9, 1.2), bottom_crop=(0.0, 0.05), flip=True, rotation=(-10, 10),
                       bev_rotation=(-40, 40), bev_scale=(0.9, 1.1), bev_flip_x=0.5, bev_flip_y=0.5)


def make_ds(frames, **kw):
    args = dict(classes=["car"], class_map={"vehicle.car": "car"}, input_size=(32, 48), img_mean=MEAN, img_std=STD,
                depth_stride=8, augment=None, train=False)
    args.update(kw)
    return DetectionDataset(frames, **args)


@pytest.fixture()
def root(tmp_path):
    write_nusc_tiny(str(tmp_path), empty_sample=(1, 2))
    return str(tmp_path)


def test_sample_keys_shapes_and_collate(root):
    ds = make_ds(read_frames("nuscenes", root, "v1.0-trainval", None), load_prev=True)
    s = ds[1]
    assert s["imgs"].shape == (2, 3, 32, 48) and s["imgs"].dtype == torch.float32
    assert s["intrinsics"].shape == (2, 3, 3) and s["cam2ego"].shape == (2, 4, 4) and s["img_aug"].shape == (2, 3, 3)
    assert s["bev_aug"].shape == (4, 4) and s["lidar_depth"].shape == (2, 4, 6)
    assert s["gt_boxes"].shape == (1, 7) and s["gt_labels"].tolist() == [0]  # the pedestrian is not a class
    empty = ds[5]  # a key frame without annotations is valid
    assert empty["gt_boxes"].shape == (0, 7) and empty["gt_labels"].shape == (0,)
    loader = build_dataloader(ds, batch_size=2, num_workers=2, shuffle=True, seed=0)
    b = next(iter(loader))
    assert b["imgs"].shape == (2, 2, 3, 32, 48) and b["lidar_depth"].shape == (2, 2, 4, 6)
    assert b["bev_aug"].shape == (2, 4, 4) and b["labelled"].dtype == torch.bool and b["labelled"].shape == (2,)
    assert len(b["gt_boxes"]) == 2 and len(b["meta"]) == 2 and set(b["meta"][0]) == {"frame_id", "scene_id", "timestamp", "ego2global", "height_scale"}
    assert b["prev"]["imgs"].shape == (2, 2, 3, 32, 48) and b["prev"]["cur_from_prev"].shape == (2, 4, 4)
    assert b["prev"]["valid"].shape == (2,)


def test_prev_frame_motion_and_validity(root):
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    ds = make_ds(frames, load_prev=True)
    first, second = ds[0]["prev"], ds[1]["prev"]
    assert not bool(first["valid"]) and torch.equal(first["cur_from_prev"], torch.eye(4))
    assert bool(second["valid"])
    expected = np.linalg.inv(frames[1].ego2global) @ frames[0].ego2global
    np.testing.assert_allclose(second["cur_from_prev"].numpy(), expected, atol=1e-5)
    np.testing.assert_allclose(second["cam2ego"].numpy(), np.stack([c.cam2ego for c in frames[0].cameras]), atol=1e-6)
    # a static global point seen in the previous ego frame maps to the current one
    p_prev = np.array([5.0, 1.0, 0.5, 1.0])
    np.testing.assert_allclose(frames[1].ego2global @ (expected @ p_prev), frames[0].ego2global @ p_prev, atol=1e-6)


def _place_marked_car(frame, cam_idx, pixel):
    """Put a car so that its corner 0 projects on the integer ``pixel`` (u, v); paint a marker centred there."""
    cam = frame.cameras[cam_idx]
    ray = np.linalg.inv(cam.K) @ np.array([pixel[0], pixel[1], 1.0])
    corner_ego = transform_points(cam.cam2ego, (ray * 12.0)[None])[0]
    yaw, (l, w, h) = 0.4, (4.5, 1.9, 1.6)
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    centre = corner_ego.copy()
    centre[:2] -= R @ np.array([l / 2, w / 2])
    centre[2] += h / 2
    box = np.array([[*centre, l, w, h, yaw]])
    np.testing.assert_allclose(box_corners(box)[0, 0], corner_ego, atol=1e-9)
    img = np.zeros((cam.height, cam.width, 3), np.uint8)
    u, v = pixel
    img[v - 2:v + 3, u - 2:u + 3] = 255
    cv2.imwrite(cam.image_path, img, [cv2.IMWRITE_JPEG_QUALITY, 100])
    return dataclasses.replace(frame, boxes=box, categories=["vehicle.car"], num_lidar_pts=np.array([10]),
                               velocities=np.zeros((1, 2)), attributes=[""], instance_ids=["i"], annotation_ids=["a"])


def _blob_centre(img_chw: torch.Tensor) -> np.ndarray:
    x = img_chw.numpy()[0] * STD[0] + MEAN[0]  # red channel in [0, 1]
    ys, xs = np.nonzero(x > 0.3)
    wts = x[ys, xs]
    return np.array([np.average(xs, weights=wts), np.average(ys, weights=wts)])


def test_gt_corner_lands_on_the_augmented_image_marker(root):
    frame = _place_marked_car(read_frames("nuscenes", root, "v1.0-trainval", None)[0], 0, (36, 20))
    ds = make_ds([frame], augment=STRONG, train=True, input_size=(48, 64))
    flips = set()
    for seed in range(6):
        torch.manual_seed(seed)
        s = ds[0]
        A, K, c2e, M = (s[k].double().numpy() for k in ("img_aug", "intrinsics", "cam2ego", "bev_aug"))
        flips.add(bool(A[0, 0, 0] < 0))
        seen = _blob_centre(s["imgs"][0])
        # 1) the marker moved exactly as img_aug says
        stored = K[0] @ transform_points(invert_transform(c2e[0]), box_corners(frame.boxes)[0, :1])[0]
        np.testing.assert_allclose(seen, (A[0] @ (stored / stored[2]))[:2], atol=0.3)
        # 2) the augmented GT box's corner, back through bev_aug and the augmented camera, lands on it
        corner_aug = box_corners(s["gt_boxes"].double().numpy())[0]  # [8, 3] augmented ego frame
        corner_ego = transform_points(np.linalg.inv(M), corner_aug)
        uvw = (A[0] @ K[0]) @ transform_points(invert_transform(c2e[0]), corner_ego).T  # [3, 8]
        uv = uvw[:2] / uvw[2]  # [2, 8]; a BEV mirror permutes the corner order, so take the nearest corner
        dist = np.sort(np.linalg.norm(uv - seen[:, None], axis=0))
        assert dist[0] < 0.3 and dist[1] > 3.0
        assert not np.allclose(M, np.eye(4))
    assert flips == {True, False}


def test_bev_aug_moves_boxes_like_their_corners():
    rng = np.random.default_rng(0)
    boxes = np.column_stack([rng.uniform(-20, 20, (5, 3)), rng.uniform(1, 5, (5, 3)), rng.uniform(-np.pi, np.pi, 5)])
    for flip_x, flip_y in [(False, False), (True, False), (False, True), (True, True)]:
        M = bev_aug_matrix(33.0, 1.07, flip_x, flip_y)
        out = transform_boxes(boxes, M)
        assert np.all(out[:, 6] >= -np.pi) and np.all(out[:, 6] < np.pi)
        want = transform_points(M, box_corners(boxes))  # [5, 8, 3]
        got = box_corners(out)
        for b in range(5):  # same corner set (a mirror permutes the corner order)
            d = np.linalg.norm(want[b][:, None] - got[b][None], axis=-1)
            assert np.all(d.min(axis=1) < 1e-9)


def test_lidar_depth_matches_direct_projection(root):
    frame = read_frames("nuscenes", root, "v1.0-trainval", None)[2]
    ds = make_ds([frame], augment=STRONG, train=True)
    torch.manual_seed(3)
    s = ds[0]
    pts = np.fromfile(frame.lidar_path, dtype=np.float32).reshape(-1, 5)[:, :3].astype(np.float64)
    ego = pts @ frame.lidar2ego[:3, :3].T + frame.lidar2ego[:3, 3]
    got = s["lidar_depth"].numpy()
    hits = 0
    for n in range(2):
        A, K, c2e = (s[k][n].double().numpy() for k in ("img_aug", "intrinsics", "cam2ego"))
        want = np.zeros((4, 6))
        for p in ego:  # one point at a time: pixel footprint [c*s - 0.5, c*s + s - 0.5) of each cell
            cam = np.linalg.inv(c2e) @ np.append(p, 1.0)
            if cam[2] <= 0.1:
                continue
            u, v, w = A @ K @ cam[:3]
            u, v = u / w, v / w
            c, r = int(np.floor((u + 0.5) / 8)), int(np.floor((v + 0.5) / 8))
            if 0 <= r < 4 and 0 <= c < 6 and (want[r, c] == 0 or cam[2] < want[r, c]):
                want[r, c] = cam[2]
        np.testing.assert_allclose(got[n], want, rtol=1e-5)
        hits += int((want > 0).sum())
    assert hits > 0


def test_few_labels_hide_boxes(root):
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    ds = make_ds(frames, labelled={frames[0].frame_id})
    assert bool(ds[0]["labelled"]) and ds[0]["gt_boxes"].shape[0] == 1
    assert not bool(ds[1]["labelled"]) and ds[1]["gt_boxes"].shape == (0, 7)


def test_missing_and_corrupt_files(root):
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    os.remove(frames[1].cameras[1].image_path)
    with pytest.raises(FileNotFoundError, match=os.path.basename(frames[1].cameras[1].image_path)):
        make_ds(frames)
    ds = make_ds(frames, skip_missing=True, train=True)
    assert len(ds) == 5 and ds.skipped == [(frames[1].frame_id, frames[1].cameras[1].image_path, "missing")]
    with open(frames[2].cameras[0].image_path, "wb") as f:
        f.write(b"\xff\xd8\xff\xe0 not a jpeg")
    with pytest.raises(DataFileError, match=f"{frames[2].frame_id}.*corrupt.*{os.path.basename(frames[2].cameras[0].image_path)}"):
        make_ds([frames[2]])[0]
    s = ds[1]  # training: index 1 is now frames[2] (corrupt): skipped, the next frame is returned
    assert s["meta"]["frame_id"] == frames[3].frame_id and len(ds.skipped) == 2
    assert ds.skipped[1][:2] == (frames[2].frame_id, frames[2].cameras[0].image_path) and "corrupt" in ds.skipped[1][2]
    os.remove(frames[4].lidar_path)
    with pytest.raises(FileNotFoundError, match="LIDAR_TOP"):
        make_ds([frames[4]])


@pytest.fixture()
def dataset_log(caplog):
    logger = logging.getLogger("udga.data.dataset")  # udga loggers may not propagate after setup_logging
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(caplog.handler)
    caplog.set_level(logging.WARNING, logger="udga.data.dataset")
    yield caplog
    logger.removeHandler(caplog.handler)
    logger.propagate = propagate


def test_evaluation_drops_bad_frames_up_front_and_never_substitutes(root, dataset_log):
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    os.remove(frames[1].cameras[1].image_path)
    corrupt = frames[2].cameras[0].image_path
    with open(corrupt, "wb") as f:
        f.write(b"\xff\xd8\xff\xe0 not a jpeg")
    with open(frames[3].lidar_path, "ab") as f:
        f.write(b"\0\0\0\0")  # one float too many: not a whole number of points
    ds = make_ds(frames, skip_missing=True, train=False)
    assert [fr.frame_id for fr in ds.frames] == [frames[i].frame_id for i in (0, 4, 5)]
    assert [(f, p) for f, p, _ in ds.skipped] == [(frames[1].frame_id, frames[1].cameras[1].image_path),
                                                  (frames[2].frame_id, corrupt), (frames[3].frame_id, frames[3].lidar_path)]
    assert ds.skipped[0][2] == "missing" and "corrupt" in ds.skipped[1][2] and "not a multiple" in ds.skipped[2][2]
    msg = "\n".join(r.getMessage() for r in dataset_log.records)
    assert "dropped 3 of 6 frames" in msg and "this process" in msg and corrupt in msg
    assert [ds[i]["meta"]["frame_id"] for i in range(len(ds))] == [fr.frame_id for fr in ds.frames]  # each once
    os.remove(frames[4].cameras[0].image_path)  # a file that breaks after the check: an error, not the next frame
    with pytest.raises(DataFileError, match=f"{frames[4].frame_id}.*never substitutes"):
        ds[1]


def test_class_map_names_must_be_classes_and_left_out_categories_are_one_info_line(root, dataset_log):
    from udga.data import dataset as dataset_module

    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    with pytest.raises(ValueError, match=r"'human.pedestrian.adult' to 'pedestrian'.*\['car'\]"):
        make_ds(frames, class_map={"vehicle.car": "car", "human.pedestrian.adult": "pedestrian"})
    dataset_log.set_level(logging.INFO, logger="udga.data.dataset")
    dataset_module._UNMAPPED_LOGGED.clear()  # this process's record of reported frame sets (other tests built some)
    make_ds(frames)
    make_ds(frames)  # the same dataset built again (as every evaluation does): no second line
    lines = [r for r in dataset_log.records if "leaves out" in r.getMessage()]
    n_ped = sum(c == "human.pedestrian.adult" for fr in frames for c in fr.categories)
    assert n_ped > 0 and len(lines) == 1 and lines[0].levelno == logging.INFO  # by design on a car-only task: no warning
    assert f"'human.pedestrian.adult': {n_ped}" in lines[0].getMessage()
    make_ds(frames[:3])  # another dataset (other frames): its own line
    assert len([r for r in dataset_log.records if "leaves out" in r.getMessage()]) == 2
    assert not [r for r in dataset_log.records if r.levelno >= logging.WARNING]


def test_build_dataset_from_config(root):
    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=root, train_split="train", val_split="train"),
                     input_size=(32, 48))
    tr = build_dataset(cfg, "source", "train", train=True, depth_stride=8)
    ev = build_dataset(cfg, "source", "val", train=False, depth_stride=8)
    assert len(tr) == len(ev) == 6 and ev.augment is None and tr.augment is cfg.augment
    s = ev[0]
    assert torch.equal(s["bev_aug"], torch.eye(4))
    with pytest.raises(ValueError, match="data.target is not set"):
        build_dataset(cfg, "target", "train", train=True, depth_stride=8)
    assert collate([ev[0], ev[1]])["imgs"].shape == (2, 2, 3, 32, 48)


def _handedness(sample) -> np.ndarray:
    """Per camera: sign of det(bev_aug) x det(img_aug): +1 when the network-input image is a real
    (proper) view of the augmented world, -1 when it shows it mirrored."""
    bev = np.linalg.det(sample["bev_aug"][:3, :3].numpy())
    return np.sign(bev * np.linalg.det(sample["img_aug"][:, :2, :2].numpy()))


def test_mirror_consistent_flips_keep_every_view_proper(root):
    """With flip_mode mirror_consistent every camera flips exactly when bev_aug mirrors, so no
    training image shows a car mirrored against its (augmented) heading label; the independent
    BEVDepth coins do so for about half of the views."""
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    torch.manual_seed(0)
    ds = make_ds(frames, augment=dataclasses.replace(STRONG, flip_mode="mirror_consistent"), train=True)
    signs = np.concatenate([_handedness(ds[i % len(ds)]) for i in range(24)])
    assert (signs > 0).all()
    flips = [np.linalg.det(ds[i % len(ds)]["img_aug"][0, :2, :2].numpy()) < 0 for i in range(24)]
    assert 0 < sum(flips) < 24  # flips still happen, as often as the BEV mirrors do
    ind = make_ds(frames, augment=STRONG, train=True)  # the default: BEVDepth's independent coins
    signs = np.concatenate([_handedness(ind[i % len(ind)]) for i in range(24)])
    assert 0.25 < (signs < 0).mean() < 0.75
