"""The Waymo v2 reader on a tiny parquet fixture with the official v2 column names and Arrow types."""

from __future__ import annotations

import os
import re
import sys

import cv2
import numpy as np
import torch
import pytest

pytest.importorskip("pyarrow")

from fixtures.waymo_tiny import (CAM_YAWS, DIST, IMG_H, IMG_W, SEGMENT, SPEED, TIMESTAMPS, YAW0, official_schemas, rz,
                                 vehicle_pose, write_waymo_tiny)
from udga.data.formats import read_frames
from udga.data.formats.io import load_image
from udga.data.formats.waymo import COLUMN_TYPES, WaymoV2Reader


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = str(tmp_path_factory.mktemp("waymo"))
    write_waymo_tiny(r)
    return r


def test_frames_cameras_and_opencv_frame(root):
    frames = read_frames("waymo", root, "training", None)
    assert [f.frame_id for f in frames] == [f"{SEGMENT}_{t}" for t in TIMESTAMPS]
    assert frames[1].prev_id == frames[0].frame_id and frames[1].next_id == frames[2].frame_id
    f = frames[1]
    assert [c.name for c in f.cameras] == ["CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_SIDE_LEFT", "CAM_SIDE_RIGHT"]
    assert f.lidar_path is None
    P = np.array(vehicle_pose(TIMESTAMPS[1])).reshape(4, 4)
    np.testing.assert_allclose(f.ego2global, P)
    front = f.cameras[1]
    np.testing.assert_allclose(front.K, [[40, 0, 23.5], [0, 41, 15.5], [0, 0, 1]])
    np.testing.assert_allclose(front.distortion, DIST)
    # OpenCV axes of the front camera in the vehicle frame: z (optical) = +x, x (right) = -y, y (down) = -z
    np.testing.assert_allclose(front.cam2ego[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    # the image's own pose is 1 cm * camera_name further along the global heading than the frame pose
    expected_t = np.array([1.5, 0.1, 2.1]) + rz(-(10.0 + 2.0)) @ np.array([0.01, 0, 0])
    np.testing.assert_allclose(front.cam2ego[:3, 3], expected_t, atol=1e-9)
    left = f.cameras[3]
    np.testing.assert_allclose(left.cam2ego[:3, 2], rz(CAM_YAWS[4])[:, 0], atol=1e-12)  # looks along +y


def test_boxes_lidar_and_synced(root):
    f = read_frames("waymo", root, "training", None)[0]
    np.testing.assert_allclose(f.boxes, [[10, 2, 0.9, 4.6, 1.9, 1.7, 0.25], [11, 2, 0.9, 4.6, 1.9, 1.7, 0.25]])
    assert f.categories == ["TYPE_VEHICLE", "TYPE_PEDESTRIAN"] and f.num_lidar_pts.tolist() == [30, 31]
    # the world-frame speed rotated into the vehicle frame of frame 0 (heading YAW0)
    np.testing.assert_allclose(f.velocities, [(rz(-YAW0) @ SPEED)[:2]] * 2, atol=1e-12)
    s = WaymoV2Reader(root, "training", box_component="lidar_camera_synced_box", ego_z_offset=0.1).frames()[0]
    np.testing.assert_allclose(s.boxes, [[20, 2.5, 1.0, 4.6, 1.9, 1.7, 0.3]])  # obj1 has no camera-synced box
    assert s.categories == ["TYPE_VEHICLE"] and s.num_lidar_pts.tolist() == [30]
    assert s.cameras[0].cam2ego[2, 3] == pytest.approx(2.1 + 0.1)


def test_undistortion_moves_a_marker_to_its_pinhole_position(tmp_path):
    K = np.array([[40.0, 0, 23.5], [0, 41.0, 15.5], [0, 0, 1]])
    dist = np.array([0.3, 0.0, 0.01, 0.0, 0.0])
    pt_cam = np.array([[0.35, 0.22, 1.0]])  # ideal pinhole pixel: K @ pt
    ideal = (K @ pt_cam[0])[:2]
    distorted, _ = cv2.projectPoints(pt_cam, np.zeros(3), np.zeros(3), K, dist)
    u, v = np.round(distorted[0, 0]).astype(int)
    img = np.zeros((IMG_H, IMG_W, 3), np.uint8)
    img[v - 1:v + 2, u - 1:u + 2] = 255
    path = str(tmp_path / "m.png")
    cv2.imwrite(path, img)
    out = load_image(path, (IMG_H, IMG_W), K, dist)[..., 0].astype(float)
    ys, xs = np.nonzero(out > 60)
    c = np.array([np.average(xs, weights=out[ys, xs]), np.average(ys, weights=out[ys, xs])])
    np.testing.assert_allclose(c, ideal, atol=1.0)  # marker rounding < 0.5 px + interpolation


def test_errors(root, tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="split folder"):
        WaymoV2Reader(root, "validation")
    with pytest.raises(ValueError, match="box_component"):
        WaymoV2Reader(root, "training", box_component="camera_box")
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(ImportError, match=r"pip install udga\[waymo\]"):
        WaymoV2Reader(root, "training").frames()


def test_images_extracted_once_and_match_the_parquet_bytes(root):
    import pyarrow.parquet as pq

    frames = read_frames("waymo", root, "training", None)
    tab = pq.read_table(f"{root}/training/camera_image/{SEGMENT}.parquet").to_pydict()
    row = next(i for i, (t, c) in enumerate(zip(tab["key.frame_timestamp_micros"], tab["key.camera_name"]))
               if t == TIMESTAMPS[2] and c == 1)
    front = frames[2].cameras[1]
    with open(front.image_path, "rb") as f:
        assert f.read() == tab["[CameraImageComponent].image"][row]
    mtime = os.path.getmtime(front.image_path)
    read_frames("waymo", root, "training", None)
    assert os.path.getmtime(front.image_path) == mtime


def test_dataset_on_waymo_undistorts_and_has_no_lidar_depth(root):
    from udga.data.dataset import DetectionDataset

    frames = read_frames("waymo", root, "training", None)
    ds = DetectionDataset(frames, classes=["car"], class_map={"TYPE_VEHICLE": "car"}, input_size=(32, 48),
                          img_mean=(0.0,) * 3, img_std=(1.0,) * 3, depth_stride=8, augment=None, train=False)
    s = ds[0]
    assert s["imgs"].shape == (5, 3, 32, 48) and s["gt_labels"].tolist() == [0]
    assert torch.count_nonzero(s["lidar_depth"]) == 0 and s["lidar_depth"].shape == (5, 4, 6)
    cam = frames[0].cameras[1]
    want = load_image(cam.image_path, (IMG_H, IMG_W), cam.K, cam.distortion)  # undistorted, no resize needed
    raw = load_image(cam.image_path)
    assert not np.array_equal(want, raw)
    np.testing.assert_allclose(s["imgs"][1].permute(1, 2, 0).numpy() * 255, want[:32].astype(np.float32), atol=1e-3)


def test_split_folder_names_select_the_folder(root):
    """train_split: training / val_split: validation read that folder's segments (DatasetConfig has one version)."""
    by_name = read_frames("waymo", root, "validation", "training")
    assert [f.frame_id for f in by_name] == [f.frame_id for f in read_frames("waymo", root, "training", None)]


@pytest.mark.parametrize("speed, expected", [((1.0, 0.0, 0.0), (0.0, -1.0)), ((0.0, 2.0, 0.0), (2.0, 0.0))])
def test_world_frame_speed_is_rotated_into_the_ego_frame(tmp_path, speed, expected):
    """Vehicle heading 90 deg (ego +x = world +y): world +x is the ego's right (-y), world +y its front (+x)."""
    write_waymo_tiny(str(tmp_path), yaw0=90.0, speed=speed)
    f = read_frames("waymo", str(tmp_path), "training", None)[0]
    np.testing.assert_allclose(f.velocities, [expected] * 2, atol=1e-12)
    s = WaymoV2Reader(str(tmp_path), "training", box_component="lidar_camera_synced_box", ego_z_offset=0.3).frames()[0]
    np.testing.assert_allclose(s.velocities, [expected], atol=1e-12)  # same speed for the camera-synced box


def test_testing_split_without_labels_gives_frames_without_boxes(tmp_path):
    root = str(tmp_path)
    write_waymo_tiny(root, "testing", labels=False)
    for component in ("lidar_box", "lidar_camera_synced_box"):
        frames = read_frames("waymo", root, "training", "testing", box_component=component)
        assert [f.frame_id for f in frames] == [f"{SEGMENT}_{t}" for t in TIMESTAMPS]
        for f in frames:
            assert f.boxes.shape == (0, 7) and f.velocities.shape == (0, 2) and f.categories == []
            assert len(f.cameras) == 5 and all(os.path.isfile(c.image_path) for c in f.cameras)
    with pytest.raises(FileNotFoundError, match=r"testing/lidar_box/.*needs box labels"):
        WaymoV2Reader(root, "testing", require_labels=True).frames()
    os.makedirs(tmp_path / "testing" / "lidar_box")  # a lidar_box folder without this segment's file
    with pytest.raises(FileNotFoundError, match="every segment needs its file"):
        WaymoV2Reader(root, "testing").frames()


@pytest.mark.parametrize("split_dir", ["training", "validation"])
def test_labelled_split_without_lidar_box_is_an_error(tmp_path, split_dir):
    root = str(tmp_path)
    write_waymo_tiny(root, split_dir, labels=False)
    want = rf"{split_dir}/lidar_box/{SEGMENT}\.parquet \(split '{split_dir}' needs box labels"
    with pytest.raises(FileNotFoundError, match=want):
        read_frames("waymo", root, split_dir, None)
    assert all(f.num_boxes == 0 for f in WaymoV2Reader(root, split_dir, require_labels=False).frames())


def test_fixture_files_have_the_official_schema_and_the_reader_agrees(root):
    import pyarrow.parquet as pq

    schemas = official_schemas()
    for component, schema in schemas.items():
        got = pq.read_schema(f"{root}/training/{component}/{SEGMENT}.parquet")
        assert got.equals(schema), component  # every official column, in order, with its official type
    official = {n: re.sub(r"<\w+: ", "<", str(t)) for sch in schemas.values() for n, t in zip(sch.names, sch.types)}
    assert {c: official[c] for c in COLUMN_TYPES} == COLUMN_TYPES  # the reader's expectations match the fixture's


def _retype(path: str, column: str, arrow_type, fn=lambda v: v) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tab = pq.read_table(path)
    values = [fn(v) for v in tab.column(column).to_pylist()]
    pq.write_table(tab.set_column(tab.schema.get_field_index(column), column, pa.array(values, type=arrow_type)), path)


_T16 = "fixed_size_list<double>[16]"


@pytest.mark.parametrize("component, column, kind, fn, official", [
    ("camera_calibration", "[CameraCalibrationComponent].extrinsic.transform", "list<float32>", None, _T16),
    ("vehicle_pose", "[VehiclePoseComponent].world_from_vehicle.transform", "list<float32>", None, _T16),
    ("camera_image", "key.camera_name", "string", str, "int8"),
    ("camera_calibration", "[CameraCalibrationComponent].width", "float64", float, "int32"),
    ("lidar_box", "[LiDARBoxComponent].type", "string", str, "int8"),
    ("lidar_box", "[LiDARBoxComponent].box.center.x", "float32", None, "double"),
])
def test_wrong_arrow_type_is_an_error_naming_the_column(tmp_path, component, column, kind, fn, official):
    import pyarrow as pa

    types = {"list<float32>": pa.list_(pa.float32()), "string": pa.string(), "float64": pa.float64(), "float32": pa.float32()}
    write_waymo_tiny(str(tmp_path))
    path = f"{tmp_path}/training/{component}/{SEGMENT}.parquet"
    _retype(path, column, types[kind], fn or (lambda v: v))
    with pytest.raises(ValueError, match=re.escape(f"{path}: column '{column}' has Arrow type")) as err:
        read_frames("waymo", str(tmp_path), "training", None)
    assert f"the Waymo v2 schema has {official}" in str(err.value)


def test_equivalent_arrow_types_read_the_same_frames(tmp_path, root):
    """A variable-size list<double> transform and other integer widths hold the same values: accepted."""
    import pyarrow as pa

    write_waymo_tiny(str(tmp_path))
    base = f"{tmp_path}/training"
    _retype(f"{base}/camera_calibration/{SEGMENT}.parquet", "[CameraCalibrationComponent].extrinsic.transform",
            pa.list_(pa.float64()))
    _retype(f"{base}/camera_image/{SEGMENT}.parquet", "key.camera_name", pa.int64())
    _retype(f"{base}/lidar_box/{SEGMENT}.parquet", "[LiDARBoxComponent].type", pa.int32())
    got, want = read_frames("waymo", str(tmp_path), "training", None), read_frames("waymo", root, "training", None)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g.boxes, w.boxes)
        assert g.categories == w.categories
        for cg, cw in zip(g.cameras, w.cameras):
            np.testing.assert_array_equal(cg.cam2ego, cw.cam2ego)


def test_null_speed_is_an_unknown_velocity(tmp_path):
    """speed is optional in v2 (box.py): a null x or y is NaN, never a number."""
    import pyarrow as pa

    write_waymo_tiny(str(tmp_path))
    _retype(f"{tmp_path}/training/lidar_box/{SEGMENT}.parquet", "[LiDARBoxComponent].speed.x", pa.float64(), lambda v: None)
    f = read_frames("waymo", str(tmp_path), "training", None)[0]
    assert f.velocities.shape == (2, 2) and np.isnan(f.velocities).all()
