"""The synthetic renderer agrees with udga.geometry, with its own LiDAR, and across overlapping cameras."""

from __future__ import annotations

import numpy as np
import pytest

from udga.data.synthetic import load_rig, render_frame, sample_world
from udga.geometry import box_corners, invert_transform, project_points, transform_points, unproject_points

W, H = 256, 144


@pytest.fixture(scope="module")
def frame():
    world = sample_world(seed=3, index=0, num_frames=2)
    rig = load_rig("nusc").scaled(W, H)
    return world, rig, render_frame(world, rig, 0)


def test_outputs_have_the_documented_shapes(frame):
    world, rig, fr = frame
    n = len(rig.cameras)
    assert fr["images"].shape == (n, H, W, 3) and fr["images"].dtype == np.uint8
    assert fr["depths"].shape == (n, H, W) and fr["ids"].shape == (n, H, W)
    assert fr["lidar"].shape[1] == 5 and len(fr["lidar"]) > 10000
    assert set(np.unique(fr["lidar"][:, 4]).astype(int)) <= set(range(32))
    assert fr["boxes_ego"].shape == (len(world.kinds), 7)
    # ego frame z = 0 is the road: every object stands on it
    np.testing.assert_allclose(fr["boxes_ego"][:, 2] - fr["boxes_ego"][:, 5] / 2, 0.0, atol=1e-9)


def test_projected_corners_bound_each_visible_cars_pixels(frame):
    world, rig, fr = frame
    corners_ego = box_corners(fr["boxes_ego"])  # [M, 8, 3]
    fills = []
    for c in range(len(rig.cameras)):
        cam_from_ego = invert_transform(fr["cam2ego"][c])
        for m in np.unique(fr["ids"][c]):
            if m < 0 or world.kinds[m] != "car":
                continue
            vs, us = np.nonzero(fr["ids"][c] == m)
            if len(us) < 30:
                continue
            pts = transform_points(cam_from_ego, corners_ego[m])
            if (pts[:, 2] <= 0.1).any():
                continue  # a corner behind the camera: its projection does not bound the box
            uv, _ = project_points(fr["K"][c], pts)
            assert us.min() >= uv[:, 0].min() - 1 and us.max() <= uv[:, 0].max() + 1, (rig.names[c], m)
            assert vs.min() >= uv[:, 1].min() - 1 and vs.max() <= uv[:, 1].max() + 1, (rig.names[c], m)
            lo, hi = np.clip(uv.min(0), 0, [W - 1, H - 1]), np.clip(uv.max(0), 0, [W - 1, H - 1])
            fills.append(len(us) / ((hi - lo + 1).prod()))
    assert len(fills) >= 3
    assert max(fills) > 0.4  # the bound is tight for unoccluded cars, not vacuous


def test_lidar_depth_agrees_with_the_rendered_depth(frame):
    """Where a LiDAR return projects into a camera, the rendered depth there is the same surface.

    The camera cannot see *through* a LiDAR return (rendered depth > LiDAR depth would be a
    bug); it may see a nearer surface where the roof sensor looks past an occluder (parallax).
    """
    world, rig, fr = frame
    pts_ego = transform_points(fr["lidar2ego"], fr["lidar"][:, :3].astype(np.float64))
    compared = 0
    for c in range(len(rig.cameras)):
        pc = transform_points(invert_transform(fr["cam2ego"][c]), pts_ego)
        uv, z = project_points(fr["K"][c], pc)
        u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        ok = (z > 0.5) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        d = fr["depths"][c][v[ok], u[ok]]
        rel = (d - z[ok]) / z[ok]
        assert (d > 0).all(), "a LiDAR return projects onto sky"
        assert np.median(np.abs(rel)) < 0.01, rig.names[c]
        assert (rel > 0.05).mean() < 0.03, rig.names[c]  # seeing through a return: only at pixel-rounded edges
        assert (np.abs(rel) < 0.05).mean() > 0.75, rig.names[c]
        compared += ok.sum()
    assert compared > 5000


def _ground_pixels(fr, c, pts_ego):
    """(uv [P, 2], visible [P]) of ego-frame ground points in camera c: in the image and not occluded."""
    pc = transform_points(invert_transform(fr["cam2ego"][c]), pts_ego)
    uv, z = project_points(fr["K"][c], pc)
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (z > 0.5) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    vis = inside.copy()
    vis[inside] = np.abs(fr["depths"][c][v[inside], u[inside]] - z[inside]) < 0.01 * z[inside]
    return np.stack([u, v], 1), vis


def test_adjacent_cameras_overlap_and_see_the_same_ground_colour(frame):
    """Ground points in the overlap of CAM_FRONT and CAM_FRONT_LEFT look the same in both images."""
    _, rig, fr = frame
    front, left = rig.names.index("CAM_FRONT"), rig.names.index("CAM_FRONT_LEFT")
    a, r = np.meshgrid(np.radians(np.linspace(25, 31, 7)), np.linspace(4, 20, 17))
    pts = np.stack([1.6 + r.ravel() * np.cos(a.ravel()), 0.3 + r.ravel() * np.sin(a.ravel()), np.zeros(a.size)], 1)
    cols_f, cols_l = [], []
    for world_index in range(4):  # parked cars may hide the overlap in one scene; pool a few scenes
        world = sample_world(seed=3, index=world_index, num_frames=1)
        view = fr if world_index == 0 else render_frame(world, rig, 0, lidar=False)
        uv_f, vis_f = _ground_pixels(view, front, pts)
        uv_l, vis_l = _ground_pixels(view, left, pts)
        both = vis_f & vis_l
        cols_f.append(view["images"][front][uv_f[both, 1], uv_f[both, 0]].astype(float))
        cols_l.append(view["images"][left][uv_l[both, 1], uv_l[both, 0]].astype(float))
    col_f, col_l = np.concatenate(cols_f), np.concatenate(cols_l)
    assert len(col_f) >= 20, "CAM_FRONT and CAM_FRONT_LEFT do not share visible ground"
    same = np.abs(col_f - col_l).mean()
    shuffled = np.abs(col_f - np.roll(col_l, 3, axis=0)).mean()
    assert same < 12.0
    assert same < 0.6 * shuffled  # the texture carries signal: wrong correspondences look different


def test_ground_texture_is_anchored_in_the_world():
    """Road points seen in key frame 0 keep their colour in key frame 1 (the ego moved metres)."""
    world = sample_world(seed=5, index=1, num_frames=2)
    rig = load_rig("nusc").scaled(W, H)
    f0, f1 = render_frame(world, rig, 0, lidar=False), render_frame(world, rig, 1, lidar=False)
    c = rig.names.index("CAM_FRONT")
    vs, us = np.nonzero((f0["depths"][c] > 9) & (f0["depths"][c] < 30))
    pick = np.random.default_rng(0).choice(len(us), min(len(us), 3000), replace=False)
    uv = np.stack([us[pick], vs[pick]], 1).astype(float)
    pc = unproject_points(f0["K"][c], uv, f0["depths"][c][vs[pick], us[pick]])
    pts_g = transform_points(f0["ego2global"] @ f0["cam2ego"][c], pc)
    pts_g = pts_g[np.abs(pts_g[:, 2]) < 1e-3]  # ground points only
    uv0, vis0 = _ground_pixels(f0, c, transform_points(invert_transform(f0["ego2global"]), pts_g))
    uv1, vis1 = _ground_pixels(f1, c, transform_points(invert_transform(f1["ego2global"]), pts_g))
    both = vis0 & vis1
    assert both.sum() >= 50
    moved = np.linalg.norm(uv0[both] - uv1[both], axis=1).mean()
    assert moved > 5  # the pixels moved: the colour match is not trivial
    col0 = f0["images"][c][uv0[both, 1], uv0[both, 0]].astype(float)
    col1 = f1["images"][c][uv1[both, 1], uv1[both, 0]].astype(float)
    # median over points: the shadows of moving cars legitimately move across a few of them
    same = np.median(np.abs(col0 - col1).mean(1))
    assert same < 8.0
    assert same < 0.5 * np.median(np.abs(col0 - np.roll(col1, 5, axis=0)).mean(1))


def _footprints_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two boxes (x, y, z, l, w, h, yaw) intersect (separating axes in xy, interval in z)."""
    if a[2] + a[5] / 2 <= b[2] - b[5] / 2 or b[2] + b[5] / 2 <= a[2] - a[5] / 2:
        return False
    ca, cb = box_corners(a)[:4, :2], box_corners(b)[:4, :2]
    for box in (a, b):
        for ang in (box[6], box[6] + np.pi / 2):
            axis = np.array([np.cos(ang), np.sin(ang)])
            pa, pb = ca @ axis, cb @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


@pytest.mark.parametrize("index", range(6))
def test_objects_never_intersect_each_other_or_the_scenery(index):
    world = sample_world(seed=11, index=index, num_frames=8)
    for f in (0, 7):
        boxes = world.boxes_at(f * 0.5)
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not _footprints_overlap(boxes[i], boxes[j]), (f, world.kinds[i], world.kinds[j])
            for k, sc in enumerate(world.scenery):
                assert not _footprints_overlap(boxes[i], sc), (f, world.kinds[i], world.scenery_kind[k])
        ego = world.ego_pose(f * 0.5)
        ego_box = np.array([ego[0, 3] + 1.3 * ego[0, 0], ego[1, 3] + 1.3 * ego[1, 0], 0.8, 4.8, 1.9, 1.6, np.arctan2(ego[1, 0], ego[0, 0])])
        for i in range(len(boxes)):
            assert not _footprints_overlap(ego_box, boxes[i]), (f, "ego", world.kinds[i])


def test_world_is_seeded_and_cars_differ():
    a, b = sample_world(7, 2, 4), sample_world(7, 2, 4)
    np.testing.assert_array_equal(a.boxes0, b.boxes0)
    assert not np.array_equal(a.boxes0, sample_world(7, 3, 4).boxes0)
    cars = [i for i, k in enumerate(a.kinds) if k == "car"]
    assert 10 <= len(cars) <= 30
    assert len({tuple(np.round(a.colour[i], 2)) for i in cars}) > len(cars) // 2
    assert len(np.unique(a.pattern[cars, 2])) == len(cars)  # per-car textures
    speeds = np.hypot(*a.velocity[cars].T)
    assert (speeds == 0).any() and (speeds > 0).any()  # parked and moving
    assert 5 <= a.ego_speed <= 12


def test_a_cars_heading_shows_in_its_pixels_at_the_quickstart_input():
    """Turning every car by pi must change a good share of its pixels at the cpu_tiny input width
    (160 px) at 15-30 m, or the sign of the heading cannot be learned (the previous symmetric-box
    cars changed a median of 10 % of them there; these change about 35 %)."""
    from udga.data.synthetic.heading_cue import flip_pixel_change

    rig = load_rig("nusc").scaled(352, 198)
    rows = [r for i in range(3) for r in flip_pixel_change(sample_world(0, i, 8), rig, 3, 160)]
    mid = [r for r in rows if 15 <= r["distance"] < 30 and r["pixels"] >= 3]
    assert len(mid) >= 10
    frac = np.median([r["changed"] / r["pixels"] for r in mid])
    assert frac >= 0.25, frac
