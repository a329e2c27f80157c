"""The nuScenes-schema reader on a hand-written tiny root: composition, boxes, splits, Lyft quirks, bad input."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pyquaternion import Quaternion

from fixtures.nusc_tiny import write_nusc_tiny
from udga.data.formats import NuScenesSchemaReader, estimate_ground_offset, read_frames
from udga.data.formats.io import DataFileError, load_lidar_points


def _tm(rec: dict) -> np.ndarray:
    T = Quaternion(rec["rotation"]).transformation_matrix
    T[:3, 3] = rec["translation"]
    return T


def by_token(rows):
    return {r["token"]: r for r in rows}


@pytest.fixture(scope="module")
def nusc(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("nusc"))
    tables = write_nusc_tiny(root, empty_sample=(1, 2))
    return root, tables


def test_frames_order_links_and_paths(nusc):
    root, _ = nusc
    frames = read_frames("nuscenes", root, "v1.0-trainval", None)
    assert [f.frame_id for f in frames] == [f"sample_{s}_{i}" for s in range(2) for i in range(3)]
    assert frames[0].prev_id is None and frames[0].next_id == "sample_0_1" and frames[2].next_id is None
    assert [c.name for c in frames[0].cameras] == ["CAM_FRONT", "CAM_BACK"]
    for f in frames:
        assert os.path.isfile(f.lidar_path) and all(os.path.isfile(c.image_path) for c in f.cameras)
        assert (f.cameras[0].width, f.cameras[0].height) == (64, 48)
    assert frames[5].num_boxes == 0 and frames[5].boxes.shape == (0, 7) and frames[5].categories == []


def test_sensor_poses_composed_into_key_frame_ego(nusc):
    root, T = nusc
    sd, poses, cs = by_token(T["sample_data"]), by_token(T["ego_pose"]), by_token(T["calibrated_sensor"])
    frames = NuScenesSchemaReader(root, "v1.0-trainval").frames()
    f = frames[4]
    E_key = _tm(poses[sd[f"sd_{f.frame_id}_LIDAR_TOP"]["ego_pose_token"]])
    for cam in f.cameras:
        rec = sd[f"sd_{f.frame_id}_{cam.name}"]
        expected = np.linalg.inv(E_key) @ _tm(poses[rec["ego_pose_token"]]) @ _tm(cs[rec["calibrated_sensor_token"]])
        np.testing.assert_allclose(cam.cam2ego, expected, atol=1e-9)
        # the camera ego pose differs from the key pose, so composition matters
        assert not np.allclose(cam.cam2ego, _tm(cs[rec["calibrated_sensor_token"]]), atol=1e-3)
        np.testing.assert_allclose(cam.K, cs[rec["calibrated_sensor_token"]]["camera_intrinsic"])
    np.testing.assert_allclose(f.lidar2ego, _tm(cs["cs_LIDAR_TOP"]), atol=1e-9)
    np.testing.assert_allclose(f.ego2global, E_key, atol=1e-9)


def test_boxes_in_key_frame_ego(nusc):
    root, T = nusc
    sd, poses, anns = by_token(T["sample_data"]), by_token(T["ego_pose"]), by_token(T["sample_annotation"])
    f = read_frames("nuscenes", root, "v1.0-trainval", None)[1]
    E_inv = np.linalg.inv(_tm(poses[sd[f"sd_{f.frame_id}_LIDAR_TOP"]["ego_pose_token"]]))
    for i, atok in enumerate(f.annotation_ids):
        a = anns[atok]
        B = E_inv @ _tm(a)
        np.testing.assert_allclose(f.boxes[i, :3], B[:3, 3], atol=1e-9)
        np.testing.assert_allclose(f.boxes[i, 3:6], [a["size"][1], a["size"][0], a["size"][2]])
        yaw = np.arctan2(B[1, 0], B[0, 0])
        assert abs(((f.boxes[i, 6] - yaw) + np.pi) % (2 * np.pi) - np.pi) < 1e-9
    assert f.categories == ["vehicle.car", "human.pedestrian.adult"]
    assert f.attributes == ["vehicle.moving", ""] and f.num_lidar_pts.tolist() == [12, 13]
    # velocity: the car moves +2 m in global x per 0.5 s -> (4, 0) m/s global, rotated into ego
    v = E_inv[:3, :3] @ np.array([4.0, 0.0, 0.0])
    np.testing.assert_allclose(f.velocities[0], v[:2], atol=1e-6)


def test_splits_official_json_and_file(tmp_path, nusc):
    root, _ = nusc
    r = NuScenesSchemaReader(root, "v1.0-trainval")
    assert len(r.frames("train")) == 6  # scene-0001 and scene-0002 are in the official train list
    with pytest.raises(ValueError, match="none of its 150 scenes"):
        r.frames("val")
    with pytest.raises(ValueError, match="unknown split 'nope'"):
        r.frames("nope")
    lst = tmp_path / "val.txt"
    lst.write_text("scene-0002\n")
    assert {f.scene_id for f in r.frames(str(lst))} == {"scene_1"}
    root2 = str(tmp_path / "custom")
    write_nusc_tiny(root2, splits={"train": ["scene-0002"], "val": ["scene-0001"]})
    r2 = NuScenesSchemaReader(root2, "v1.0-trainval")
    assert [f.scene_id for f in r2.frames("val")] == ["scene_0"] * 3
    assert [f.scene_id for f in r2.frames("train")] == ["scene_1"] * 3


def test_lyft_quirks_and_lidar_length(tmp_path):
    root = str(tmp_path)
    write_nusc_tiny(root, version="v1.01-train", lyft=True)
    frames = read_frames("lyft", root, "v1.01-train", None)
    f = frames[0]
    assert [c.name for c in f.cameras] == ["CAM_FRONT", "CAM_BACK"]  # CAM_FRONT_ZOOMED ignored
    assert isinstance(f.timestamp, int) and f.timestamp == 1_600_000_000_000_000
    assert f.num_lidar_pts.tolist() == [-1, -1] and f.categories == ["car", "pedestrian"]
    assert "train_images" in f.cameras[0].image_path and os.path.isfile(f.cameras[0].image_path)
    assert "train_lidar" in f.lidar_path and os.path.isfile(f.lidar_path)
    # truncate the LiDAR file by 2 floats: a clear error naming it, or padded when repair is on
    raw = np.fromfile(f.lidar_path, dtype=np.float32)
    raw[:-2].tofile(f.lidar_path)
    with pytest.raises(DataFileError, match=os.path.basename(f.lidar_path)):
        load_lidar_points(f.lidar_path, repair=f.lidar_repair)
    g = read_frames("lyft", root, "v1.01-train", None, repair_lidar=True)[0]
    pts = load_lidar_points(g.lidar_path, repair=g.lidar_repair)
    assert pts.shape == (200, 5) and np.all(pts[-1, 3:] == 0) and np.allclose(pts[:-1], raw.reshape(-1, 5)[:-1])


def test_ego_z_offset_shifts_every_sensor(nusc):
    root, _ = nusc
    a = read_frames("nuscenes", root, "v1.0-trainval", None)[0]
    b = read_frames("nuscenes", root, "v1.0-trainval", None, ego_z_offset=0.3)[0]
    np.testing.assert_allclose(b.boxes[:, 2], a.boxes[:, 2] + 0.3)
    np.testing.assert_allclose(b.cameras[0].cam2ego[2, 3], a.cameras[0].cam2ego[2, 3] + 0.3)
    np.testing.assert_allclose(b.lidar2ego[2, 3], a.lidar2ego[2, 3] + 0.3)
    p_ego_b = np.array([1.0, 2.0, 0.3 + 0.5, 1.0])  # same global point in both ego frames
    np.testing.assert_allclose(b.ego2global @ p_ego_b, a.ego2global @ (p_ego_b - [0, 0, 0.3, 0]))
    off = estimate_ground_offset([a], ["vehicle.car"])
    np.testing.assert_allclose(off, -(a.boxes[0, 2] - a.boxes[0, 5] / 2))


def _edit(root, table, fn):
    path = os.path.join(root, "v1.0-trainval", f"{table}.json")
    with open(path) as f:
        rows = json.load(f)
    fn(rows)
    with open(path, "w") as f:
        json.dump(rows, f)


def test_missing_table_names_path(tmp_path):
    write_nusc_tiny(str(tmp_path))
    os.remove(tmp_path / "v1.0-trainval" / "ego_pose.json")
    with pytest.raises(FileNotFoundError, match="ego_pose.json"):
        NuScenesSchemaReader(str(tmp_path), "v1.0-trainval")
    with pytest.raises(FileNotFoundError, match="sample.json"):
        NuScenesSchemaReader(str(tmp_path), "v9")


def test_quaternion_tolerance(tmp_path):
    root = str(tmp_path)
    write_nusc_tiny(root, n_scenes=1, n_samples=1)

    def scale(f):
        def fn(rows):
            for r in rows:
                if r["token"] == "cs_CAM_FRONT":
                    r["rotation"] = [f * v for v in r["rotation"]]
        return fn

    _edit(root, "calibrated_sensor", scale(1 + 5e-4))
    cam = read_frames("nuscenes", root, "v1.0-trainval", None)[0].cameras[0]
    R = cam.cam2ego[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    _edit(root, "calibrated_sensor", scale(1.01))
    with pytest.raises(ValueError, match="calibrated_sensor cs_CAM_FRONT.*quaternion norm"):
        read_frames("nuscenes", root, "v1.0-trainval", None)


@pytest.mark.parametrize("K, msg", [([[50.0, 0, 3], [0, 50, 3]], "must be 3x3"),
                                    ([[0.0, 0, 3], [0, 50, 3], [0, 0, 1]], "focal lengths must be positive")])
def test_bad_intrinsics(tmp_path, K, msg):
    root = str(tmp_path)
    write_nusc_tiny(root, n_scenes=1, n_samples=1)

    def fn(rows):
        for r in rows:
            if r["token"] == "cs_CAM_BACK":
                r["camera_intrinsic"] = K
    _edit(root, "calibrated_sensor", fn)
    with pytest.raises(ValueError, match=f"cs_CAM_BACK.*{msg}"):
        read_frames("nuscenes", root, "v1.0-trainval", None)


def test_camera_selection(nusc):
    root, _ = nusc
    f = read_frames("nuscenes", root, "v1.0-trainval", None, cameras=["CAM_BACK"])[0]
    assert [c.name for c in f.cameras] == ["CAM_BACK"]
    with pytest.raises(ValueError, match=r"CAM_SIDE.*available: \['CAM_FRONT', 'CAM_BACK'\]"):
        read_frames("nuscenes", root, "v1.0-trainval", None, cameras=["CAM_SIDE"])


def test_unknown_format():
    with pytest.raises(ValueError, match="available"):
        read_frames("kitti", "/nonexistent", "v", None)


@pytest.mark.parametrize("layout, version, tables, files", [
    ("kaggle", "v1.01-train", "v1.01-train", ("train_images", "train_lidar")),
    ("kaggle_data", "v1.01-train", "train_data", ("train_images", "train_lidar")),
    ("mmdet3d", "v1.01-train", "v1.01-train/v1.01-train", ("v1.01-train/images", "v1.01-train/lidar")),
])
def test_lyft_layouts_resolve_tables_and_files(tmp_path, layout, version, tables, files):
    """mmdetection3d's data/lyft/v1.01-train/{v1.01-train, images, lidar, maps} and Kaggle's folder names."""
    root = str(tmp_path / layout)
    write_nusc_tiny(root, version=version, lyft=True, layout=layout)
    r = NuScenesSchemaReader(root, version, lyft=True)
    assert r.table_dir == tmp_path / layout / tables
    frames = r.frames()
    assert len(frames) == 6 and frames[0].num_boxes == 2
    for f in frames:
        assert f.lidar_path.startswith(os.path.join(root, files[1], "")) and os.path.isfile(f.lidar_path)
        for c in f.cameras:
            assert c.image_path.startswith(os.path.join(root, files[0], "")) and os.path.isfile(c.image_path)
    # the layout changes where files are, nothing else
    ref = str(tmp_path / "ref")
    write_nusc_tiny(ref, version=version, lyft=True)
    for f, g in zip(frames, read_frames("lyft", ref, version, None)):
        np.testing.assert_array_equal(f.boxes, g.boxes)
        np.testing.assert_array_equal(f.cameras[0].cam2ego, g.cameras[0].cam2ego)


@pytest.mark.parametrize("layout", ["mmdet3d", "kaggle_data"])
def test_lyft_test_set_without_annotation_tables(tmp_path, layout):
    root = str(tmp_path)
    write_nusc_tiny(root, version="v1.01-test", lyft=True, layout=layout, labels=False)
    frames = read_frames("lyft", root, "v1.01-test", None)
    assert len(frames) == 6
    for f in frames:
        assert f.boxes.shape == (0, 7) and f.velocities.shape == (0, 2) and f.categories == [] and f.num_lidar_pts.shape == (0,)
        assert os.path.isfile(f.lidar_path) and all(os.path.isfile(c.image_path) for c in f.cameras)
    assert all(os.path.relpath(c.image_path, root).split(os.sep)[0] in ("v1.01-test", "test_images") for c in frames[0].cameras)
    with pytest.raises(FileNotFoundError, match="sample_annotation.json"):
        NuScenesSchemaReader(root, "v1.01-test", lyft=True, require_labels=True)


@pytest.mark.parametrize("table", ["instance", "sample_annotation"])
@pytest.mark.parametrize("lyft", [False, True])
def test_trainval_without_an_annotation_table_is_an_error(tmp_path, table, lyft):
    version = "v1.01-train" if lyft else "v1.0-trainval"
    write_nusc_tiny(str(tmp_path), version=version, lyft=lyft)
    os.remove(tmp_path / version / f"{table}.json")
    with pytest.raises(FileNotFoundError, match=rf"{version}/{table}\.json \(only a test set"):
        read_frames("lyft" if lyft else "nuscenes", str(tmp_path), version, None)
