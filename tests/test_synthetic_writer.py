"""The generator writes complete nuScenes roots that read back exactly, identical across rigs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from udga.data.synthetic import generate, load_rig, render_frame, sample_world
from udga.data.synthetic.writer import VERSION, token
from udga.geometry import box_corners, invert_transform, transform_points, wrap_angle

TABLES = ["attribute", "calibrated_sensor", "category", "ego_pose", "instance", "log", "map", "sample",
          "sample_annotation", "sample_data", "scene", "sensor", "visibility"]
SEED, SCENES, FRAMES, W, H = 4, 2, 3, 160, 90


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    summary = generate(root, ["nusc", "nusc_all"], scenes=SCENES, frames=FRAMES, seed=SEED, width=W, height=H, save_depth=True)
    return root, summary


def _table(root: Path, name: str) -> list:
    return json.loads((root / VERSION / f"{name}.json").read_text())


def test_every_table_and_file_is_written(out):
    root, summary = out
    nusc = root / "nusc"
    for name in TABLES:
        assert (nusc / VERSION / f"{name}.json").is_file(), name
    splits = json.loads((nusc / VERSION / "splits.json").read_text())
    assert splits == {"train": ["scene-0000"], "val": ["scene-0001"]}
    sd = _table(nusc, "sample_data")
    assert len(sd) == SCENES * FRAMES * 7
    for row in sd:
        assert (nusc / row["filename"]).is_file(), row["filename"]
    assert {s["channel"] for s in _table(nusc, "sensor")} >= {"LIDAR_TOP", "CAM_FRONT", "CAM_BACK_LEFT"}
    cats = {c["name"] for c in _table(nusc, "category")}
    assert {"vehicle.car", "human.pedestrian.adult"} <= cats
    depth_files = list((nusc / "depth" / "CAM_FRONT").glob("*.npz"))
    assert len(depth_files) == SCENES * FRAMES
    d = np.load(depth_files[0])["depth"]
    assert d.shape == (H, W) and d.dtype == np.float32 and d.max() > 10


def test_annotations_link_and_move_consistently(out):
    root, _ = out
    anns = {a["token"]: a for a in _table(root / "nusc", "sample_annotation")}
    samples = {s["token"]: s for s in _table(root / "nusc", "sample")}
    for inst in _table(root / "nusc", "instance"):
        chain, tok = [], inst["first_annotation_token"]
        while tok:
            chain.append(anns[tok])
            tok = anns[tok]["next"]
        assert len(chain) == inst["nbr_annotations"] == FRAMES and chain[-1]["token"] == inst["last_annotation_token"]
        xyz = np.array([a["translation"] for a in chain])
        t = np.array([samples[a["sample_token"]]["timestamp"] for a in chain]) * 1e-6
        vel = np.diff(xyz, axis=0) / np.diff(t)[:, None]
        np.testing.assert_allclose(vel, vel[:1].repeat(len(vel), 0), atol=1e-6)  # constant velocity
        np.testing.assert_allclose(xyz[:, 2] - chain[0]["size"][2] / 2, 0.0, atol=1e-9)  # on the road (global z = 0)
    for pose in _table(root / "nusc", "ego_pose"):
        assert pose["translation"][2] == 0.0


def test_num_lidar_pts_counts_points_of_the_written_cloud(out):
    root, _ = out
    sd = [r for r in _table(root / "nusc", "sample_data") if "LIDAR_TOP" in r["filename"]][0]
    pts = np.fromfile(root / "nusc" / sd["filename"], dtype=np.float32)
    assert pts.size % 5 == 0
    pts = pts.reshape(-1, 5)
    pose = [p for p in _table(root / "nusc", "ego_pose") if p["token"] == sd["ego_pose_token"]][0]
    world = sample_world(SEED, 0, FRAMES)
    from udga.data.synthetic.rigs import lidar_to_ego

    pg = transform_points(world.ego_pose(0.0) @ lidar_to_ego(), pts[:, :3].astype(np.float64))
    np.testing.assert_allclose(world.ego_pose(0.0)[:3, 3], pose["translation"])
    anns = [a for a in _table(root / "nusc", "sample_annotation") if a["sample_token"] == sd["sample_token"]]
    for a, box in zip(anns, world.boxes_at(0.0)):
        local = pg[:, :2] - box[:2]
        c, s = np.cos(box[6]), np.sin(box[6])
        lx, ly = local[:, 0] * c + local[:, 1] * s, -local[:, 0] * s + local[:, 1] * c
        inside = (np.abs(lx) <= box[3] / 2 + 1e-3) & (np.abs(ly) <= box[4] / 2 + 1e-3) & (pg[:, 2] > 1e-3) & (pg[:, 2] <= box[5] + 1e-3)
        # the same points (float32 storage may move a grazing hit across a face: a point or two)
        assert abs(int(inside.sum()) - a["num_lidar_pts"]) <= 2 + 0.005 * a["num_lidar_pts"], a["token"]
    assert sum(a["num_lidar_pts"] > 0 for a in anns) >= 5


def test_rigs_share_the_world_and_differ_only_in_calibration(out):
    root, _ = out
    a, b = root / "nusc", root / "nusc_all"
    for name in TABLES:
        ta, tb = _table(a, name), _table(b, name)
        if name == "calibrated_sensor":
            cams_a = {r["sensor_token"]: r for r in ta}
            moved = [r for r in tb if r["translation"] != cams_a[r["sensor_token"]]["translation"]]
            assert len(moved) == 6  # every camera moved, the LiDAR did not
        elif name == "sample_data":
            strip = lambda rows: [{k: v for k, v in r.items() if k != "calibrated_sensor_token"} for r in rows]  # noqa: E731
            assert strip(ta) == strip(tb)
        else:
            assert ta == tb, name
    lid = sorted((a / "samples" / "LIDAR_TOP").iterdir())
    assert all(p.read_bytes() == (b / "samples" / "LIDAR_TOP" / p.name).read_bytes() for p in lid)
    img = sorted((a / "samples" / "CAM_FRONT").iterdir())[0]
    assert img.read_bytes() != (b / "samples" / "CAM_FRONT" / img.name).read_bytes()


@pytest.mark.parametrize("rig", ["nusc", "nusc_all"])
def test_generator_reader_round_trip(out, rig):
    import udga.data.formats as formats
    root, _ = out
    frames = formats.read_frames("nuscenes", str(root / rig), VERSION, "train") + formats.read_frames("nuscenes", str(root / rig), VERSION, "val")
    assert len(frames) == SCENES * FRAMES
    cams = load_rig(rig).scaled(W, H)
    for fr in frames:
        idx = [token("scene", SEED, i) for i in range(SCENES)].index(fr.scene_id)
        f = [token("sample", SEED, idx, k) for k in range(FRAMES)].index(fr.frame_id)
        world = sample_world(SEED, idx, FRAMES)
        gen = render_frame(world, cams, f, lidar=False)
        order = [[token("instance", SEED, idx, m) for m in range(len(world.kinds))].index(t) for t in fr.instance_ids]
        want = gen["boxes_ego"][order]
        np.testing.assert_allclose(fr.boxes[:, :6], want[:, :6], atol=1e-6)
        np.testing.assert_allclose(wrap_angle(fr.boxes[:, 6] - want[:, 6]), 0.0, atol=1e-6)
        np.testing.assert_allclose(box_corners(fr.boxes), box_corners(want), atol=1e-5)
        np.testing.assert_allclose(fr.ego2global, gen["ego2global"], atol=1e-6)
        assert [c.name for c in fr.cameras] == cams.names or sorted(c.name for c in fr.cameras) == sorted(cams.names)
        for rec in fr.cameras:
            c = cams.names.index(rec.name)
            np.testing.assert_allclose(rec.K, gen["K"][c], atol=1e-9)
            np.testing.assert_allclose(rec.cam2ego, gen["cam2ego"][c], atol=1e-9)
            assert (rec.width, rec.height) == (W, H) and Path(rec.image_path).is_file()
        from udga.data.synthetic.rigs import lidar_to_ego

        np.testing.assert_allclose(fr.lidar2ego, lidar_to_ego(), atol=1e-9)
        assert fr.categories == [world.categories[m] for m in order]


def test_loads_in_the_official_devkit(out):
    nuscenes = pytest.importorskip("nuscenes")
    root, _ = out
    nusc = nuscenes.NuScenes(version=VERSION, dataroot=str(root / "nusc"), verbose=False)
    assert len(nusc.scene) == SCENES and len(nusc.sample) == SCENES * FRAMES
    sample = nusc.sample[0]
    assert set(sample["data"]) >= {"LIDAR_TOP", "CAM_FRONT"}
    path, boxes, K = nusc.get_sample_data(sample["data"]["CAM_FRONT"])
    assert Path(path).is_file() and K.shape == (3, 3)
    box = nusc.get_box(sample["anns"][0])
    assert box.wlh.shape == (3,)
    from nuscenes.utils.data_classes import LidarPointCloud

    pc = LidarPointCloud.from_file(nusc.get_sample_data_path(sample["data"]["LIDAR_TOP"]))
    assert pc.points.shape[0] == 4 and pc.points.shape[1] > 1000


def test_parallel_workers_write_the_same_roots(tmp_path):
    a = generate(tmp_path / "one", ["nusc"], scenes=2, frames=1, seed=9, width=96, height=54, workers=1)
    b = generate(tmp_path / "two", ["nusc"], scenes=2, frames=1, seed=9, width=96, height=54, workers=2)
    assert a["tables"] == b["tables"]
    ra, rb = Path(a["roots"]["nusc"]), Path(b["roots"]["nusc"])
    for name in TABLES:
        assert _table(ra, name) == _table(rb, name), name
    files = sorted(p.relative_to(ra) for p in (ra / "samples").rglob("*") if p.is_file())
    assert len(files) == 2 * 7
    assert all((ra / f).read_bytes() == (rb / f).read_bytes() for f in files)


def test_cli_writes_a_root_per_rig_and_rejects_unknown_names(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_synthetic", Path(__file__).resolve().parents[1] / "tools" / "make_synthetic.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.main(["--out", str(tmp_path), "--rigs", "nusc,waymo", "--preset", "tiny", "--frames", "1", "--scenes", "1",
                      "--width", "96", "--height", "54"]) == 0
    assert (tmp_path / "nusc" / VERSION / "sample.json").is_file() and (tmp_path / "waymo" / VERSION / "sample.json").is_file()
    assert len(_table(tmp_path / "waymo", "sensor")) == 6  # 5 cameras + LIDAR_TOP
    assert _image_size(tmp_path / "waymo") == (96, 54)
    with pytest.raises(ValueError, match="nusc_height"):
        tool.main(["--out", str(tmp_path), "--rigs", "nusc_tall", "--preset", "tiny"])
    with pytest.raises(ValueError, match="demo"):
        tool.main(["--out", str(tmp_path), "--preset", "large"])


def _image_size(root: Path) -> tuple:
    import cv2

    img = cv2.imread(str(next((root / "samples" / "CAM_FRONT").iterdir())))
    return img.shape[1], img.shape[0]


def test_benchmark_reports_rates():
    from udga.benchmarks.generation import benchmark_generation

    r = benchmark_generation(width=96, height=54, scenes=1, frames=2, workers=1)
    assert r["frames"] == 2 and r["cameras"] == 6 and r["wall_s"] > 0
    assert r["frames_per_s"] > 0 and r["steady_frames_per_s"] >= r["frames_per_s"]
    assert r["camera_images_per_s"] == pytest.approx(6 * r["frames_per_s"])


def test_val_scenes_are_the_last_scenes_and_leave_train_unchanged(tmp_path):
    a = generate(tmp_path / "q", ["nusc"], scenes=4, frames=1, seed=9, width=96, height=54)
    b = generate(tmp_path / "h", ["nusc"], scenes=4, frames=1, seed=9, width=96, height=54, val_scenes=2)
    split_a = json.loads((Path(a["roots"]["nusc"]) / VERSION / "splits.json").read_text())
    split_b = json.loads((Path(b["roots"]["nusc"]) / VERSION / "splits.json").read_text())
    assert len(split_a["val"]) == 1 and len(split_b["val"]) == 2  # default: a quarter
    assert split_b["train"] == split_a["train"][:2] and split_b["val"][-1] == split_a["val"][-1]
    with pytest.raises(ValueError, match="val_scenes"):
        generate(tmp_path / "x", ["nusc"], scenes=2, frames=1, seed=9, width=96, height=54, val_scenes=2)
    from udga.data.synthetic import get_preset

    demo = get_preset("demo")
    assert demo.val_scenes * demo.frames >= 144 and (demo.scenes - demo.val_scenes) * demo.frames == 144


def test_extra_train_scenes_grow_train_and_keep_val_frame_for_frame(tmp_path):
    from udga.data.formats import read_frames

    a = generate(tmp_path / "base", ["nusc"], scenes=3, frames=2, seed=9, width=96, height=54, val_scenes=1)
    b = generate(tmp_path / "big", ["nusc"], scenes=3, frames=2, seed=9, width=96, height=54, val_scenes=1, extra_train_scenes=2)
    ra, rb = Path(a["roots"]["nusc"]), Path(b["roots"]["nusc"])
    split_a = json.loads((ra / VERSION / "splits.json").read_text())
    split_b = json.loads((rb / VERSION / "splits.json").read_text())
    assert split_b["val"] == split_a["val"] and len(split_a["train"]) == 2 and len(split_b["train"]) == 4
    assert split_b["train"][:2] == split_a["train"] and b["scenes"] == 5
    va, vb = (read_frames("nuscenes", str(r), VERSION, "val") for r in (ra, rb))
    assert [f.frame_id for f in va] == [f.frame_id for f in vb] and len(va) == 2
    for fa, fb in zip(va, vb):
        assert np.array_equal(fa.boxes, fb.boxes) and np.array_equal(fa.ego2global, fb.ego2global)
        for ca, cb in zip(fa.cameras, fb.cameras):
            assert Path(ca.image_path).read_bytes() == Path(cb.image_path).read_bytes()
    assert len(read_frames("nuscenes", str(rb), VERSION, "train")) == 8
    with pytest.raises(ValueError, match="extra_train_scenes"):
        generate(tmp_path / "x", ["nusc"], scenes=2, frames=1, seed=9, width=96, height=54, extra_train_scenes=-1)
