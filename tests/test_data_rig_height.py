"""Camera-height normalisation and augmentation (udga/data/rig_height.py, data.camera_height,
data.augment.height_scale): the twin camera sees the scaled world exactly as the real one sees the real world, the
twin's road depth is the renderer's true depth of the warped image on every rig, the LiDAR depth labels follow,
a rig normalised to its own height is unchanged, and predictions come back to the real frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from udga.data.build import build_dataset
from udga.data.config import AugmentConfig, DataConfig, DatasetConfig
from udga.data.depth import true_depth_cells
from udga.data.rig_height import normalise_frame, rig_height, scale_frame, unscale_boxes
from udga.data.synthetic import generate
from udga.engine.evaluate import predictions_to_frames
from udga.geometry import camera_to_ego_from_mount, height_scaling_homography, invert_transform
from udga.models.geometry_maps import geometry_maps

from test_models_geometry_maps import FAR, INPUT, S, road_matches

RIGS = ("lyft", "nusc_height", "nusc_pitch")


def project(K: np.ndarray, cam2ego: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ego points [P, 3] -> (pixels [P, 2], camera z [P])."""
    X = (invert_transform(cam2ego) @ np.c_[pts, np.ones(len(pts))].T)[:3]
    uv = K @ X
    return (uv[:2] / uv[2]).T, X[2]


@pytest.mark.parametrize("pitch,roll,scale", [(0.0, 0.0, 0.7), (5.0, 0.0, 1.3), (-3.0, 2.0, 0.85)])
def test_the_twin_sees_the_scaled_world_as_the_camera_sees_the_real_one(pitch, roll, scale) -> None:
    """A point's real pixel through H lands where the twin projects the scaled point; a level camera's depth is
    unchanged; the twin keeps the camera's orientation, x and y, at the scaled height; for a level camera H is the
    stretch about the horizon row."""
    K = np.array([[800.0, 0, 410], [0, 790, 230], [0, 0, 1]])
    real = camera_to_ego_from_mount(1.5, 0.3, 2.1, math.radians(roll), math.radians(pitch), math.radians(40))
    twin, H = height_scaling_homography(K, real, scale)
    rng = np.random.default_rng(0)
    heading = math.radians(40)
    r = rng.uniform(5, 40, 50)
    pts = np.stack([1.5 + r * math.cos(heading) + rng.uniform(-3, 3, 50), 0.3 + r * math.sin(heading), rng.uniform(-0.5, 2.5, 50)], 1)
    uv, z = project(K, real, pts)
    warped = H @ np.c_[uv, np.ones(len(uv))].T
    uv_twin, z_twin = project(K, twin, pts * [1.0, 1.0, scale])
    np.testing.assert_allclose((warped[:2] / warped[2]).T, uv_twin, atol=1e-9)
    if pitch == roll == 0.0:
        np.testing.assert_allclose(z_twin, z, rtol=1e-12)
        stretch = np.array([[1.0, 0, 0], [0, scale, 230 * (1 - scale)], [0, 0, 1]])
        np.testing.assert_allclose(H, stretch, atol=1e-9)
    np.testing.assert_allclose(twin[:3, :3], real[:3, :3], atol=0)
    np.testing.assert_allclose(twin[:3, 3], [1.5, 0.3, 2.1 * scale], atol=1e-12)


@pytest.fixture(scope="module")
def roots(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("height")
    return generate(str(out), list(RIGS), scenes=2, frames=2, seed=0, width=256, height=144, save_depth=True)["roots"]


def twin_depth(cam_real, cam_twin) -> tuple[np.ndarray, np.ndarray]:
    """The renderer's true depth [H0, W0] of the real camera converted to the twin's z (its coordinates are
    ``R^T diag(1, 1, s) R`` of the real ones), and the real-pixel -> twin-pixel homography (the record's prewarp)."""
    depth = np.load(cam_real.image_path.replace("/samples/", "/depth/").rsplit(".", 1)[0] + ".npz")["depth"].astype(np.float64)
    H0, W0 = depth.shape
    K = np.asarray(cam_real.K, np.float64)
    R = cam_real.cam2ego[:3, :3]
    A = R.T @ np.diag([1.0, 1.0, cam_twin.cam2ego[2, 3] / cam_real.cam2ego[2, 3]]) @ R
    v, u = np.mgrid[0:H0, 0:W0]
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    factor = (A @ rays)[2].reshape(H0, W0)
    return depth * factor, cam_twin.prewarp


@pytest.mark.parametrize("rig", RIGS)
def test_the_twins_road_depth_is_the_true_depth_of_the_warped_image(roots, rig) -> None:
    """With data.camera_height and the height augmentation, the ground-depth map of each sample's cameras (twins at
    the scaled height) equals the renderer's true depth of the road where the warped image shows it (within 1 %, most
    road cells)."""
    aug = AugmentConfig(resize_range=(0.9, 1.2), rotation=(-5, 5), flip=True, height_scale=(0.7, 1.4))
    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=roots[rig]), input_size=INPUT, augment=aug,
                     camera_height=1.7)
    ds = build_dataset(cfg, "source", "train", train=True, depth_stride=S)
    real = build_dataset(DataConfig(source=cfg.source, input_size=INPUT), "source", "train", train=False, depth_stride=S)
    torch.manual_seed(0)
    matched = total = 0
    for i in range(len(ds)):
        s = ds[i]
        scale = s["meta"]["height_scale"]
        fr = scale_frame(ds.frames[i], scale / ds.frames[i].height_scale)  # this sample's world
        assert math.isclose(rig_height(fr), 1.7 * scale / ds.frames[i].height_scale, rel_tol=1e-9)
        g = geometry_maps(("ground_depth",), s["intrinsics"][None], s["img_aug"][None], s["cam2ego"][None], INPUT,
                          (INPUT[0] // S, INPUT[1] // S), FAR, None, None)[0]
        for n, (cam, twin) in enumerate(zip(real.frames[i].cameras, fr.cameras)):
            np.testing.assert_allclose(s["cam2ego"][n].numpy(), twin.cam2ego, atol=1e-5)
            depth, H = twin_depth(cam, twin)
            true = true_depth_cells(depth, s["img_aug"][n].numpy().astype(np.float64) @ H, INPUT, S)
            m, t = road_matches(g[n], true, (rig, cam.name))
            matched, total = matched + m, total + t
    assert total > 200 and matched > 0.5 * total, (rig, matched, total)


def lidar_misfit(ds, real) -> float:
    """Mean |log(LiDAR cell depth / true depth at the cell centre)| over the cells that have both (the LiDAR cell
    holds its nearest point, so even right labels are off by some per cent: compare with the plain dataset's)."""
    logs = []
    for i in range(len(ds)):
        s = ds[i]
        for n, (cam, twin) in enumerate(zip(real.frames[i].cameras, ds.frames[i].cameras)):
            depth, H = twin_depth(cam, twin) if twin.prewarp is not None else (np.load(
                cam.image_path.replace("/samples/", "/depth/").rsplit(".", 1)[0] + ".npz")["depth"], np.eye(3))
            true = true_depth_cells(depth, s["img_aug"][n].numpy().astype(np.float64) @ H, INPUT, S)
            lid = s["lidar_depth"][n].numpy()
            hit = (lid > 0) & (true > 0)
            logs.append(np.abs(np.log(lid[hit] / true[hit])))
    logs = np.concatenate(logs)
    assert logs.size > 500
    return float(logs.mean())


@pytest.mark.parametrize("rig", RIGS)
def test_the_lidar_depth_labels_follow_the_twin(roots, rig) -> None:
    """The LiDAR depth labels of the height-normalised samples fit the warped true depth about as well as the plain
    labels fit the plain images (measured: 1.08-1.20x; leaving the LiDAR points unscaled gives 1.7x)."""
    src = DatasetConfig(format="nuscenes", root=roots[rig])
    plain = build_dataset(DataConfig(source=src, input_size=INPUT), "source", "train", train=False, depth_stride=S)
    ds = build_dataset(DataConfig(source=src, input_size=INPUT, camera_height=1.7), "source", "train", train=False,
                       depth_stride=S)
    assert lidar_misfit(ds, plain) < 1.35 * lidar_misfit(plain, plain)


@pytest.mark.parametrize("rig", RIGS)
def test_a_rig_normalised_to_its_own_height_is_unchanged(roots, rig) -> None:
    """At camera_height = its rig height the samples are the plain ones (pitched rigs too)."""
    src = DatasetConfig(format="nuscenes", root=roots[rig])
    plain = build_dataset(DataConfig(source=src, input_size=INPUT), "source", "val", train=False, depth_stride=S)
    same = build_dataset(DataConfig(source=src, input_size=INPUT, camera_height=rig_height(plain.frames[0])),
                         "source", "val", train=False, depth_stride=S)
    a, b = plain[0], same[0]
    for key in ("imgs", "lidar_depth", "img_valid", "gt_boxes"):
        assert torch.equal(a[key], b[key]), key
    torch.testing.assert_close(a["cam2ego"], b["cam2ego"], atol=1e-6, rtol=0)


def test_a_taller_rig_is_squeezed_about_its_horizon(roots) -> None:
    """Normalised 0.65 m lower, nusc_height's images shrink towards the horizon row: padding above and below, the
    boxes' z and h scale by s, and the evaluation's boxes come back to the real frame."""
    src = DatasetConfig(format="nuscenes", root=roots["nusc_height"])
    plain = build_dataset(DataConfig(source=src, input_size=INPUT), "source", "val", train=False, depth_stride=S)
    h = rig_height(plain.frames[0])
    ds = build_dataset(DataConfig(source=src, input_size=INPUT, camera_height=h - 0.65), "source", "val", train=False,
                       depth_stride=S)
    s = ds[0]
    scale = s["meta"]["height_scale"]
    assert math.isclose(scale, (h - 0.65) / h, rel_tol=1e-9)
    valid = s["img_valid"].numpy()
    assert not valid[:, 0].any() and not valid[:, -1].any() and valid[:, INPUT[0] // 2].all()
    boxes = plain[0]["gt_boxes"].numpy()
    np.testing.assert_allclose(s["gt_boxes"].numpy()[:, [0, 1, 3, 4, 6]], boxes[:, [0, 1, 3, 4, 6]], atol=1e-5)
    np.testing.assert_allclose(s["gt_boxes"].numpy()[:, [2, 5]], boxes[:, [2, 5]] * scale, rtol=1e-5)
    batch = {"meta": [s["meta"]]}
    det = {"boxes": s["gt_boxes"], "scores": torch.ones(len(boxes)), "labels": torch.zeros(len(boxes), dtype=torch.long)}
    back = predictions_to_frames([det], batch, ["car"])[s["meta"]["frame_id"]]
    np.testing.assert_allclose(back.boxes, boxes, atol=1e-5)
    np.testing.assert_allclose(unscale_boxes(s["gt_boxes"].numpy(), scale), boxes, atol=1e-5)


def test_bad_heights_are_named(roots) -> None:
    fr = build_dataset(DataConfig(source=DatasetConfig(format="nuscenes", root=roots["lyft"]), input_size=INPUT),
                       "source", "val", train=False, depth_stride=S).frames[0]
    with pytest.raises(ValueError, match="data.camera_height must be > 0"):
        normalise_frame(fr, 0.0)
    with pytest.raises(ValueError, match="data.augment.height_scale"):
        build_dataset(DataConfig(source=DatasetConfig(format="nuscenes", root=roots["lyft"]), input_size=INPUT,
                                 augment=AugmentConfig(height_scale=(0.0, 1.2))), "source", "train", train=True, depth_stride=S)


def test_the_previous_frame_shares_the_samples_scale(roots) -> None:
    """With the height augmentation, the previous key frame is seen through the same twins (same cam2ego) and its
    motion maps the previous scaled world into the current one (a rigid motion: the synthetic ego drives on the road)."""
    aug = AugmentConfig(height_scale=(0.7, 1.4))
    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=roots["nusc_pitch"]), input_size=INPUT, augment=aug,
                     load_prev=True)
    ds = build_dataset(cfg, "source", "train", train=True, depth_stride=S)
    torch.manual_seed(1)
    s = next(ds[i] for i in range(len(ds)) if ds.prev_frame(i % len(ds.frames)) is not None)
    assert s["prev"]["valid"] and s["meta"]["height_scale"] != 1.0
    torch.testing.assert_close(s["prev"]["cam2ego"], s["cam2ego"], atol=1e-5, rtol=0)
    R = s["prev"]["cur_from_prev"][:3, :3].double()
    torch.testing.assert_close(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5, rtol=0)


def test_the_onnx_export_refuses_a_height_normalised_model(roots) -> None:
    from udga.deploy.export import camera_recipes

    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=roots["lyft"]), input_size=INPUT, camera_height=1.5)
    with pytest.raises(ValueError, match="data.camera_height"):
        camera_recipes(build_dataset(cfg, "source", "val", train=False, depth_stride=S))
