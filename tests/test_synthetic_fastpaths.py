"""The synthetic world's fast paths agree with their plain definitions (LiDAR slab split, mip-atlas lookups)."""

import numpy as np

from udga.data.synthetic import sample_world
from udga.benchmarks.generation import benchmark_stages
from udga.data.synthetic.lidar import cast_lidar
from udga.data.synthetic.render import scene_primitives
from udga.data.synthetic.rigs import lidar_to_ego
from udga.data.synthetic.textures import mip_atlas, noise_mips, sample_atlas, wrap_period
from udga.geometry import rpy_to_rotmat


def test_level_lidar_fast_path_matches_the_general_slab_test():
    world = sample_world(3, 1, 6)
    prims = scene_primitives(world, 1.0)
    level = world.ego_pose(1.0) @ lidar_to_ego()
    tilted = level.copy()  # a 1e-9 rad roll takes the general [rays x 3] slab path
    tilted[:3, :3] = level[:3, :3] @ rpy_to_rotmat(np.float64(1e-9), np.float64(0.0), np.float64(0.0))
    a, b = cast_lidar(world, prims, level), cast_lidar(world, prims, tilted)
    assert a["points"].shape == b["points"].shape and (a["owner"] >= 0).sum() > 50
    np.testing.assert_allclose(a["points"], b["points"], atol=1e-4)
    np.testing.assert_array_equal(a["visible"], b["visible"])
    np.testing.assert_array_equal(a["reachable"], b["reachable"])


def test_wrap_period_stays_in_range_and_keeps_the_phase():
    x = np.array([-1e-7, -0.5, 0.0, 3.2, 255.9, 256.0, 9000.25], dtype=np.float32)
    w = wrap_period(x, 256.0)
    assert (w >= 0).all() and (w <= 256.0).all()
    gap = np.abs(w - np.mod(x.astype(np.float64), 256.0))
    assert np.minimum(gap, 256.0 - gap).max() < 2e-3  # the same point of the circle


def test_atlas_lookup_is_bilinear_periodic_and_reads_the_requested_mip_level():
    mips = noise_mips(256, 1.5, 21)
    atlas = mip_atlas(256, 1.5, 21)
    rng = np.random.default_rng(0)
    iu, iv = rng.integers(0, 256, 200), rng.integers(0, 256, 200)
    u, v = iu.astype(np.float32), iv.astype(np.float32)
    np.testing.assert_allclose(sample_atlas(atlas, 256, u, v), mips[0][iv, iu], atol=1e-5)  # texel centres
    np.testing.assert_allclose(sample_atlas(atlas, 256, u + 256 * 3, v - 256 * 2), mips[0][iv, iu], atol=1e-4)  # periodic
    mid = sample_atlas(atlas, 256, u + 0.5, v)  # halfway between two texels of a row, across the wrap too
    np.testing.assert_allclose(mid, (mips[0][iv, iu] + mips[0][iv, (iu + 1) % 256]) / 2, atol=1e-4)
    for level, tpp in ((1, 2.0), (2, 5.0), (3, 100.0)):
        got = sample_atlas(atlas, 256, u, v, np.full(len(u), tpp, np.float32))
        np.testing.assert_allclose(got, mips[level][iv, iu], atol=1e-4)


def test_stage_benchmark_reports_each_stage_and_their_sum():
    out = benchmark_stages(width=64, height=36, scenes=1, frames=1)
    assert out["frames"] == 1 and out["cameras"] == 6 and (out["width"], out["height"]) == (64, 36)
    stages = [out["render_s"], out["jpeg_s"], out["lidar_s"]]
    assert all(s >= 0 for s in stages) and out["render_s"] > 0
    assert abs(out["cpu_s_per_frame"] - sum(stages)) < 1e-12
