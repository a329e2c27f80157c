"""The rig-and-log format: conversion from a nuScenes-schema root agrees with its reader, the dataset on it,
bad input (one line naming the file and the field), undistortion on load, tools/convert.py and make_synthetic."""

from __future__ import annotations

import copy
import importlib.util
import json
import os
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np
import pytest
import yaml

from udga.data.build import build_dataset
from udga.data.config import DataConfig, DatasetConfig
from udga.data.formats import read_frames
from udga.data.formats.io import _undistort_maps, load_image
from udga.data.formats.rig_log import RigLogError, RigLogReader
from udga.data.formats.rig_log_write import check_fixed_rig, convert_to_rig_log
from udga.data.synthetic import generate
from udga.engine.cli import run_cli

REPO = Path(__file__).resolve().parents[1]
W, H = 64, 36
OFFSET = 0.25  # ego_z_offset written into rig.yaml and given to the nuScenes reader
VERSION = "v1.0-trainval"
FORWARD = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]  # OpenCV camera looking along ego +x


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> tuple[str, str]:
    """(nuScenes-schema synthetic root, its rig_log conversion in another folder)."""
    out = tmp_path_factory.mktemp("rig_log")
    root = generate(str(out / "synth"), ["nusc"], scenes=2, frames=3, seed=0, width=W, height=H, val_scenes=1)["roots"]["nusc"]
    convert_to_rig_log("nuscenes", root, VERSION, ["train", "val"], str(out / "rl"), ego_z_offset=OFFSET)
    return root, str(out / "rl")


def _assert_same_record(a, b) -> None:
    assert (a.frame_id, a.scene_id, a.timestamp, a.prev_id, a.next_id) == (b.frame_id, b.scene_id, b.timestamp, b.prev_id, b.next_id)
    np.testing.assert_allclose(b.ego2global, a.ego2global, atol=1e-9)
    assert [c.name for c in a.cameras] == [c.name for c in b.cameras]
    for ca, cb in zip(a.cameras, b.cameras):
        assert os.path.samefile(ca.image_path, cb.image_path)
        assert (ca.width, ca.height, ca.distortion) == (cb.width, cb.height, cb.distortion)
        np.testing.assert_allclose(cb.K, ca.K, atol=1e-12)
        np.testing.assert_allclose(cb.cam2ego, ca.cam2ego, atol=1e-9)
    np.testing.assert_allclose(b.boxes, a.boxes, atol=1e-9)
    np.testing.assert_allclose(b.velocities, a.velocities, atol=1e-12)  # NaN where unknown, in both
    assert b.categories == a.categories and b.attributes == a.attributes
    assert b.instance_ids == a.instance_ids and b.annotation_ids == a.annotation_ids
    assert b.num_lidar_pts.tolist() == a.num_lidar_pts.tolist()
    assert b.lidar_path is None and a.lidar_path is not None  # rig_log has no LiDAR


@pytest.mark.parametrize("split", ["train", "val", None])
def test_conversion_reads_back_the_nuscenes_records(world, split):
    root, rl = world
    want = read_frames("nuscenes", root, VERSION, split, ego_z_offset=OFFSET)
    got = read_frames("rig_log", rl, "unused", split)
    assert [f.frame_id for f in got] == [f.frame_id for f in want] and len(got) == (3 if split else 6)
    assert sum(f.num_boxes for f in got) > 0 and got[1].prev_id == got[0].frame_id
    for a, b in zip(want, got):
        _assert_same_record(a, b)


def _cfg(fmt: str, root: str) -> DataConfig:
    return DataConfig(source=DatasetConfig(format=fmt, root=root, ego_z_offset=OFFSET if fmt == "nuscenes" else 0.0),
                      input_size=(32, 64), load_prev=True)


def test_dataset_on_rig_log_gives_the_nuscenes_sample_with_its_previous_frame(world):
    root, rl = world
    ds = build_dataset(_cfg("rig_log", rl), "source", "train", train=False, depth_stride=8)
    ref = build_dataset(_cfg("nuscenes", root), "source", "train", train=False, depth_stride=8)
    s, r = ds[1], ref[1]
    assert s["imgs"].shape == (6, 3, 32, 64) and bool(s["prev"]["valid"]) and not bool(ds[0]["prev"]["valid"])
    assert float(s["lidar_depth"].abs().sum()) == 0.0  # no LiDAR
    for key in ("imgs", "img_aug", "gt_labels"):
        assert np.array_equal(s[key].numpy(), r[key].numpy()), key  # the same pixels
    for key in ("intrinsics", "cam2ego", "gt_boxes"):
        np.testing.assert_allclose(s[key].numpy(), r[key].numpy(), atol=1e-6, err_msg=key)  # the same geometry
    for key in ("imgs", "cur_from_prev", "cam2ego"):
        np.testing.assert_allclose(s["prev"][key].numpy(), r["prev"][key].numpy(), atol=1e-6)
    train = build_dataset(_cfg("rig_log", rl), "source", "train", train=True, depth_stride=8)
    assert train[2]["prev"]["imgs"].shape == (6, 3, 32, 64)


# ---------------------------------------------------------------------- hand-written roots
def _camera(**kw: Any) -> dict:
    cam = {"name": "CAM_A", "width": 48, "height": 32, "fx": 40.0, "fy": 41.0, "cx": 23.5, "cy": 15.5,
           "rotation": FORWARD, "translation": [1.5, 0.0, 1.6]}
    cam.update(kw)
    return {k: v for k, v in cam.items() if v is not None}  # None: leave the key out


def _write(root: Path, rig: Optional[dict] = None, frames: Optional[list] = None, labels: Optional[list] = None,
           splits: Optional[dict] = None) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    rig = {"cameras": [_camera()]} if rig is None else rig
    if frames is None:
        frames = [{"frame": f"f{i}", "log": "log0", "timestamp": 1000 + 500_000 * i, "images": {"CAM_A": f"img/{i}.png"},
                   "ego_pose": {"translation": [10.0 * i, 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]}} for i in range(2)]
    labels = [{"frame": "f0", "box": [10.0, 1.0, 0.8, 4.5, 1.9, 1.6, 0.1], "class": "car"}] if labels is None else labels
    (root / "rig.yaml").write_text(yaml.safe_dump(rig), encoding="utf-8")
    (root / "frames.jsonl").write_text("".join(json.dumps(r) + "\n" for r in frames), encoding="utf-8")
    (root / "labels.jsonl").write_text("".join(json.dumps(r) + "\n" for r in labels), encoding="utf-8")
    if splits is not None:
        (root / "splits.yaml").write_text(yaml.safe_dump(splits), encoding="utf-8")
    return root


def test_hand_written_root_poses_links_splits(tmp_path):
    root = _write(tmp_path / "r", rig={"cameras": [_camera(quaternion=[0.5, -0.5, 0.5, -0.5], rotation=None)], "ego_z_offset": 0.3},
                  splits={"train": ["log0"], "val": []})
    frames = RigLogReader(str(root)).frames("train")
    np.testing.assert_allclose(frames[0].cameras[0].cam2ego[:3, :3], FORWARD, atol=1e-12)  # the quaternion of FORWARD
    assert frames[0].cameras[0].cam2ego[2, 3] == pytest.approx(1.9) and frames[0].boxes[0, 2] == pytest.approx(1.1)
    assert (frames[0].next_id, frames[1].prev_id, frames[1].next_id) == ("f1", "f0", None)
    motion = np.linalg.inv(frames[1].ego2global) @ frames[0].ego2global
    np.testing.assert_allclose(motion[:3, 3], [-10.0, 0.0, 0.0], atol=1e-12)
    assert frames[0].velocities.shape == (1, 2) and np.isnan(frames[0].velocities).all() and frames[1].num_boxes == 0
    (tmp_path / "logs.txt").write_text("log0\n")
    assert len(read_frames("rig_log", str(root), "", str(tmp_path / "logs.txt"))) == 2
    with pytest.raises(ValueError, match="unknown split 'test'.*'train', 'val'"):
        RigLogReader(str(root)).frames("test")
    with pytest.raises(ValueError, match="none of its 0 logs"):
        RigLogReader(str(root)).frames("val")
    no_pose = _write(tmp_path / "np", frames=[{"frame": f"f{i}", "log": "a", "timestamp": i, "images": {"CAM_A": "x.png"}} for i in range(2)])
    assert [f.prev_id for f in RigLogReader(str(no_pose)).frames()] == [None, None]  # no poses: no temporal pairs


def test_a_rotation_typed_with_three_decimals_is_made_exactly_rigid(tmp_path):
    """A team's calibration sheet rounds: a 55-degree yaw typed to 3 decimals is accepted as its nearest rotation."""
    typed = [[0.819, 0.0, 0.574], [-0.574, 0.0, 0.819], [0.0, -1.0, 0.0]]
    root = _write(tmp_path / "r", rig={"cameras": [_camera(rotation=typed)]})
    R = RigLogReader(str(root)).frames()[0].cameras[0].cam2ego[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, typed, atol=1e-3)


def _frame(**kw: Any) -> dict:
    row = {"frame": "f0", "log": "log0", "timestamp": 0, "images": {"CAM_A": "img/0.png"}}
    row.update(kw)
    return row


BAD = {  # name: (rig, frames, labels, file, field, message)
    "missing image": (None, [_frame(images={})], [], "frames.jsonl:1", "images.CAM_A", "missing"),
    "not orthonormal": ({"cameras": [_camera(rotation=[[1, 0, 0], [0, 1, 0], [0, 0, 1.1]])]}, None, None, "rig.yaml",
                        "cameras[0].rotation", "not orthonormal"),
    "principal point": ({"cameras": [_camera(cx=60.0)]}, None, None, "rig.yaml", "cameras[0].cx", "outside the 48x32 image"),
    "label range": (None, None, [{"frame": "f0", "box": [900.0, 2, 0, 4, 2, 1.5, 0], "class": "car"}], "labels.jsonl:1", "box",
                    "outside the ego range"),
    "unknown rig key": ({"cameras": [_camera(focal=3)]}, None, None, "rig.yaml", "cameras[0].focal", "unknown field"),
    "unknown frame key": (None, [_frame(speed=2.0)], [], "frames.jsonl:1", "speed", "unknown field"),
    "unknown label key": (None, None, [{"frame": "f0", "box": [1, 2, 0, 4, 2, 1.5, 0], "class": "car", "colour": "red"}],
                          "labels.jsonl:1", "colour", "unknown field"),
    "camera not in rig": (None, [_frame(images={"CAM_A": "a.png", "CAM_B": "b.png"})], [], "frames.jsonl:1", "images.CAM_B",
                          "camera not in rig.yaml"),
    "quaternion norm": (None, [_frame(ego_pose={"translation": [0, 0, 0], "quaternion": [1.0, 0.1, 0, 0]})], [], "frames.jsonl:1",
                        "ego_pose.quaternion", "norm"),
    "unknown label frame": (None, None, [{"frame": "nope", "box": [1, 2, 0, 4, 2, 1.5, 0], "class": "car"}], "labels.jsonl:1",
                            "frame", "not a frame"),
    "duplicate frame": (None, [_frame(), _frame(timestamp=5)], [], "frames.jsonl:2", "frame", "duplicate"),
    "negative size": (None, None, [{"frame": "f0", "box": [1, 2, 0, -4, 2, 1.5, 0], "class": "car"}], "labels.jsonl:1", "box",
                      "positive"),
    **{f"label frame {kind}": (None, None, [{"frame": value, "box": [1, 2, 0, 4, 2, 1.5, 0], "class": "car"}],
                               "labels.jsonl:1", "frame", "expected a non-empty string")
       for kind, value in (("list", ["f0"]), ("object", {"id": "f0"}), ("bool", True), ("null", None), ("number", 3.0),
                           ("empty", ""))},
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_is_one_line_naming_file_and_field(tmp_path, name):
    rig, frames, labels, file, field, message = BAD[name]
    root = _write(tmp_path, rig=rig, frames=frames, labels=labels)
    with pytest.raises(RigLogError) as info:
        RigLogReader(str(root)).frames()
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{root / file}: field '{field}'") and message in text, text
    assert isinstance(info.value, ValueError)  # tools map it to exit code 2 (run_cli)


def test_a_key_given_twice_is_an_error(tmp_path):
    root = _write(tmp_path)
    text = (root / "rig.yaml").read_text()
    (root / "rig.yaml").write_text(text.replace("fx: 40.0", "fx: 40.0\n  fx: 41.0"))
    with pytest.raises(RigLogError, match=r"rig.yaml: not valid YAML: field 'fx' appears twice"):
        RigLogReader(str(root))
    root = _write(tmp_path / "b")
    (root / "frames.jsonl").write_text('{"frame": "f0", "log": "a", "log": "b", "timestamp": 0, "images": {"CAM_A": "a.png"}}\n')
    with pytest.raises(RigLogError, match=r"frames.jsonl:1: field 'log': appears twice"):
        RigLogReader(str(root))


def test_distorted_images_are_undistorted_on_load_with_tables_made_once(tmp_path):
    dist = [0.6, 0.0, 0.01, 0.0, 0.0]
    root = _write(tmp_path, rig={"cameras": [_camera(distortion=dist)]})
    cam = RigLogReader(str(root)).frames()[0].cameras[0]
    p_ego = np.array([7.5, -2.4, 0.1])  # 6 m in front of the camera, off-centre (normalised (0.4, 0.25))
    p_cam = np.linalg.inv(cam.cam2ego) @ np.append(p_ego, 1.0)
    raw_uv = cv2.projectPoints(p_cam[None, :3], np.zeros(3), np.zeros(3), cam.K, np.asarray(dist))[0][0, 0]
    pinhole_uv = (cam.K @ p_cam[:3])[:2] / p_cam[2]
    assert np.abs(raw_uv - pinhole_uv).max() > 1.5  # the lens moves it by pixels
    u, v = np.round(raw_uv).astype(int)
    img = np.zeros((32, 48, 3), np.uint8)
    img[v - 1:v + 2, u - 1:u + 2] = 255  # the point, drawn where the distorted lens images it
    os.makedirs(os.path.dirname(cam.image_path))
    cv2.imwrite(cam.image_path, img)
    _undistort_maps.cache_clear()
    for _ in range(2):
        out = load_image(cam.image_path, (cam.height, cam.width), cam.K, cam.distortion)[..., 0].astype(float)
        ys, xs = np.nonzero(out > 60)
        centre = np.array([np.average(xs, weights=out[ys, xs]), np.average(ys, weights=out[ys, xs])])
        np.testing.assert_allclose(centre, pinhole_uv, atol=1.0)  # the plain K projection of the undistorted image
    assert _undistort_maps.cache_info().misses == 1 and _undistort_maps.cache_info().hits == 1


def test_converter_refuses_a_changing_calibration(world):
    root, _ = world
    frames = read_frames("nuscenes", root, VERSION, "train")
    assert len(check_fixed_rig(frames)) == 6
    moved = copy.deepcopy(frames[2])
    moved.cameras[1].cam2ego[0, 3] += 0.01
    with pytest.raises(ValueError, match=f"frame {moved.frame_id} camera CAM_FRONT: cam2ego differs .* by 0.01"):
        check_fixed_rig(frames[:2] + [moved])


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool


def test_tools_convert_and_make_synthetic(world, tmp_path, capsys):
    root, _ = world
    convert = _tool("convert")
    out = tmp_path / "copied"
    assert convert.main(["--root", root, "--splits", "val", "--out", str(out), "--copy-images", "--cameras", "CAM_FRONT,CAM_BACK"]) == 0
    frames = read_frames("rig_log", str(out), "", "val")
    assert len(frames) == 3 and [c.name for c in frames[0].cameras] == ["CAM_FRONT", "CAM_BACK"]
    assert frames[0].cameras[0].image_path.startswith(str(out / "images" / frames[0].scene_id / "CAM_FRONT"))  # per log
    with pytest.raises(SystemExit) as exited:  # the files exist: one line on stderr, exit code 2
        run_cli(convert.main, ["--root", root, "--splits", "val", "--out", str(out)])
    assert exited.value.code == 2
    assert "already holds" in capsys.readouterr().err
    synth = _tool("make_synthetic")
    assert synth.main(["--out", str(tmp_path / "s"), "--scenes", "1", "--frames", "2", "--width", "32", "--height", "18",
                       "--format", "rig_log"]) == 0
    made = read_frames("rig_log", str(tmp_path / "s" / "nusc"), "", "train")
    assert len(made) == 2 and made[1].prev_id == made[0].frame_id


def test_shipped_example_reads():
    frames = RigLogReader(str(REPO / "examples" / "rig_log")).frames("train")
    assert frames and all(f.lidar_path is None for f in frames) and frames[1].prev_id == frames[0].frame_id
    assert frames[0].cameras[0].distortion is not None and frames[0].num_boxes >= 1


def test_a_4x4_ego_pose_typed_with_three_decimals_is_made_exactly_rigid(tmp_path):
    """As the dict form: the 4x4 matrix's rotation is replaced by its nearest rotation, its translation kept."""
    typed = [[0.819, -0.574, 0.0, 100.0], [0.574, 0.819, 0.0, 20.0], [0.0, 0.0, 1.0, 0.5], [0, 0, 0, 1]]
    frames = [_frame(ego_pose=typed), _frame(frame="f1", timestamp=500_000, ego_pose=typed)]
    root = _write(tmp_path / "r", frames=frames)
    pose = RigLogReader(str(root)).frames()[0].ego2global
    R = pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, np.asarray(typed)[:3, :3], atol=1e-3)
    np.testing.assert_allclose(pose[:2, 3], [100.0, 20.0], atol=1e-12)


def test_a_split_is_a_key_of_splits_yaml_before_any_file(tmp_path, monkeypatch):
    frames = [_frame(frame=f"f{i}", log=f"log{i}", timestamp=i) for i in range(3)]
    root = _write(tmp_path / "r", frames=frames, labels=[], splits={"train": ["log0"], "val": ["log1"]})
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    (work / "train").write_text("log2\n")  # a stray file named like a key, in the working directory
    (work / "other.txt").write_text("log2\n")
    (root / "mine.txt").write_text("log1\nlog2\n")
    reader = RigLogReader(str(root))
    assert reader.split_logs("train") == ["log0"]  # the key wins
    assert reader.split_logs("mine.txt") == ["log1", "log2"]  # a file under the root
    assert reader.split_logs("./other.txt") == ["log2"] and reader.split_logs(str(work / "other.txt")) == ["log2"]
    with pytest.raises(ValueError, match=r"unknown split 'other.txt'.*write ./other.txt"):
        reader.split_logs("other.txt")  # a bare name is not looked up in the working directory


def _images(root: Path, *paths: str) -> None:
    for i, rel in enumerate(paths):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / rel), np.full((32, 48, 3), 10 * i, np.uint8))


def test_copy_images_keeps_logs_apart_and_refuses_a_collision(tmp_path):
    from udga.data.formats.rig_log_write import write_rig_log

    frames = [_frame(frame="a0", log="drive_a", images={"CAM_A": "a/0.png"}),
              _frame(frame="b0", log="drive_b", timestamp=1, images={"CAM_A": "b/0.png"})]  # one file name, two logs
    src = _write(tmp_path / "src", frames=frames, labels=[])
    _images(src, "a/0.png", "b/0.png")
    write_rig_log({"all": RigLogReader(str(src)).frames()}, str(tmp_path / "out"), copy_images=True)
    got = {f.frame_id: cv2.imread(f.cameras[0].image_path) for f in RigLogReader(str(tmp_path / "out")).frames()}
    assert int(got["a0"][0, 0, 0]) == 0 and int(got["b0"][0, 0, 0]) == 10  # each log its own image
    assert (tmp_path / "out/images/drive_a/CAM_A/0.png").is_file() and (tmp_path / "out/images/drive_b/CAM_A/0.png").is_file()
    clash = [_frame(frame="a0", images={"CAM_A": "a/0.png"}), _frame(frame="a1", timestamp=1, images={"CAM_A": "b/0.png"})]
    src2 = _write(tmp_path / "src2", frames=clash, labels=[])
    _images(src2, "a/0.png", "b/0.png")
    with pytest.raises(FileExistsError, match=r"would both be copied to .*images/log0/CAM_A/0.png; nothing was written"):
        write_rig_log({"all": RigLogReader(str(src2)).frames()}, str(tmp_path / "out2"), copy_images=True)
    assert not (tmp_path / "out2" / "rig.yaml").exists() and not (tmp_path / "out2" / "images").exists()


def _yaw_pose(x: float, yaw_deg: float) -> list:
    a = np.radians(yaw_deg)
    return [[np.cos(a), -np.sin(a), 0.0, x], [np.sin(a), np.cos(a), 0.0, 2.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1]]


def test_per_camera_exposures_compose_into_cam2ego(tmp_path):
    """A camera exposed at its own ego pose (given, or interpolated at its timestamp) is mounted in the key frame's
    ego frame through inv(ego2global_key) @ ego2global_camera @ cam2ego, as the nuScenes reader composes."""
    mount = np.eye(4)
    mount[:3, :3], mount[:3, 3] = FORWARD, [1.5, 0.0, 1.6]
    frames = [_frame(frame="f0", timestamp=0, ego_pose=_yaw_pose(0.0, 0.0),
                     cameras={"CAM_A": {"ego_pose": _yaw_pose(0.5, 0.0)}}),
              _frame(frame="f1", timestamp=100_000, ego_pose=_yaw_pose(10.0, 10.0),
                     cameras={"CAM_A": {"timestamp": 150_000}}),
              _frame(frame="f2", timestamp=200_000, ego_pose=_yaw_pose(20.0, 20.0), cameras={"CAM_A": {"timestamp": 200_000}}),
              _frame(frame="f3", timestamp=300_000, ego_pose=_yaw_pose(30.0, 30.0))]
    root = _write(tmp_path / "r", rig={"cameras": [_camera()], "ego_z_offset": 0.3}, frames=frames, labels=[])
    got = {f.frame_id: f.cameras[0].cam2ego for f in RigLogReader(str(root)).frames()}
    shift = np.eye(4)
    shift[2, 3] = 0.3
    given = np.linalg.inv(_yaw_pose(0.0, 0.0)) @ np.array(_yaw_pose(0.5, 0.0)) @ mount  # the camera's own pose
    np.testing.assert_allclose(got["f0"], shift @ given, atol=1e-12)
    np.testing.assert_allclose(got["f0"][:3, 3], [2.0, 0.0, 1.9], atol=1e-12)  # exposed 0.5 m further along x
    halfway = np.linalg.inv(_yaw_pose(10.0, 10.0)) @ np.array(_yaw_pose(15.0, 15.0)) @ mount  # 150 ms: between f1 and f2
    np.testing.assert_allclose(got["f1"], shift @ halfway, atol=1e-9)
    np.testing.assert_allclose(got["f2"], shift @ mount, atol=1e-12)  # at its own frame's time: the rig's mount
    np.testing.assert_allclose(got["f3"], shift @ mount, atol=1e-12)  # no entry: at the key frame


BAD_CAMERAS = {  # name: (frames, field, message)
    "outside the log": ([_frame(ego_pose=_yaw_pose(0, 0), cameras={"CAM_A": {"timestamp": 5}})],
                        "cameras.CAM_A.timestamp", "outside its log"),
    "no frame pose": ([_frame(cameras={"CAM_A": {"timestamp": 0}})], "cameras", "need the frame's own ego_pose"),
    "unknown camera": ([_frame(ego_pose=_yaw_pose(0, 0), cameras={"CAM_B": {"timestamp": 0}})], "cameras.CAM_B",
                       "camera not in rig.yaml"),
    "unknown key": ([_frame(ego_pose=_yaw_pose(0, 0), cameras={"CAM_A": {"exposure": 3}})], "cameras.CAM_A.exposure",
                    "unknown field"),
    "bad pose": ([_frame(ego_pose=_yaw_pose(0, 0), cameras={"CAM_A": {"ego_pose": [[1, 0], [0, 1]]}})],
                 "cameras.CAM_A.ego_pose", "expected shape [4, 4]"),
}


@pytest.mark.parametrize("name", sorted(BAD_CAMERAS))
def test_bad_per_camera_exposures_are_one_line(tmp_path, name):
    frames, field, message = BAD_CAMERAS[name]
    root = _write(tmp_path, frames=frames, labels=[])
    with pytest.raises(RigLogError) as info:
        RigLogReader(str(root)).frames()
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{root / 'frames.jsonl'}:1: field '{field}'") and message in text, text
