"""Depth metrics against hand-computed values, the scene bootstrap, paired Closed Gap and mAOE mod pi."""

from __future__ import annotations

import math

import numpy as np
import pytest

from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.metrics import EvalProtocol, evaluate, format_table
from udga.evaluation.bootstrap import (bootstrap_record, bootstrap_table, paired_closed_gap, percentile_interval,
                                       scene_draws, seed_mean_interval)
from udga.evaluation.depth import depth_abs_rel_draws, depth_frame_sums, summarize_depth
from udga.evaluation.metrics import match_table, table_summary
from udga.evaluation.runner import BootstrapSettings, score

CAR = [4.0, 2.0, 1.5]


# ----------------------------------------------------------------------------- depth metrics
def _onehot(depth_map: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """[N, h, w] depths -> [N, D, h, w] one-hot distributions on the nearest bin centre."""
    idx = np.abs(depth_map[..., None] - centres).argmin(-1)  # [N, h, w]
    return np.moveaxis(np.eye(len(centres))[idx], -1, 1)


def test_depth_metrics_equal_hand_computed_values():
    centres = np.arange(2.0, 58.0, 1.0) + 0.5  # the cpu_tiny bins, D = 56
    # one camera, 2 x 3 cells: expected depth vs LiDAR (0 = no LiDAR, 70 = beyond dmax: not compared)
    expected = np.array([[[10.0, 20.0, 30.0], [44.0, 5.0, 12.0]]])
    lidar = np.array([[[8.0, 20.0, 40.0], [0.0, 70.0, 16.0]]])
    probs = _onehot(expected, centres)
    probs[0, :, 1, 2] = 1.0 / 56  # one uniform cell: entropy log 56
    s = depth_frame_sums(expected, probs, lidar, (2.0, 58.0))
    m = summarize_depth({"f0": s}, num_bins=56)
    # compared cells: (10 vs 8), (20 vs 20), (30 vs 40), (12 vs 16)
    rel = [2 / 8, 0.0, 10 / 40, 4 / 16]
    sq = [4.0, 0.0, 100.0, 16.0]
    ratio = [10 / 8, 1.0, 40 / 30, 16 / 12]
    assert m["depth_num_cells"] == 4
    assert m["depth_abs_rel"] == pytest.approx(np.mean(rel))
    assert m["depth_rmse"] == pytest.approx(math.sqrt(np.mean(sq)))
    assert m["depth_delta1"] == pytest.approx(np.mean([r < 1.25 for r in ratio]))  # 10/8 = 1.25 is not < 1.25
    assert m["depth_entropy"] == pytest.approx(math.log(56) / 6, abs=1e-9)  # five one-hot cells (0) + one uniform
    assert m["depth_entropy_uniform"] == pytest.approx(math.log(56))
    b = m["depth_buckets"]
    assert b["0-15"]["depth_num_cells"] == 1 and b["0-15"]["depth_abs_rel"] == pytest.approx(0.25)  # LiDAR 8
    assert b["15-30"]["depth_num_cells"] == 2 and b["15-30"]["depth_abs_rel"] == pytest.approx((0.0 + 0.25) / 2)
    assert b["30-60"]["depth_num_cells"] == 1 and b["30-60"]["depth_rmse"] == pytest.approx(10.0)


def test_depth_metrics_pool_cells_over_frames_and_handle_empty_frames():
    centres = np.arange(2.0, 58.0, 1.0) + 0.5
    e1, l1 = np.full((1, 1, 2), 10.0), np.array([[[5.0, 10.0]]])  # abs rel 1.0 and 0.0
    e2, l2 = np.full((1, 1, 2), 10.0), np.zeros((1, 1, 2))  # no LiDAR at all
    frames = {"a": depth_frame_sums(e1, _onehot(e1, centres), l1, (2.0, 58.0)),
              "b": depth_frame_sums(e2, _onehot(e2, centres), l2, (2.0, 58.0))}
    m = summarize_depth(frames, 56)
    assert m["depth_num_cells"] == 2 and m["depth_abs_rel"] == pytest.approx(0.5)
    assert math.isnan(summarize_depth({"b": frames["b"]}, 56)["depth_abs_rel"])
    # the bootstrap's ratio of sums: frame a twice and b once is still 0.5; b alone is NaN
    draws = depth_abs_rel_draws(["a", "b"], frames, np.array([[2, 1], [0, 3]]))
    assert draws[0] == pytest.approx(0.5) and math.isnan(draws[1])


def test_median_depth_ratio_per_camera_pools_frames():
    """Camera 0 metric, camera 1 at half the depth, camera 2 without LiDAR: medians 1, 0.5 and None, pooled over two
    frames whose middle cell decides (camera 0: ratios 0.9, 1.0, 1.0, 1.0, 1.3 over both frames)."""
    g = np.full((3, 1, 3), 10.0)
    d1 = np.stack([np.array([[9.0, 10.0, 13.0]]), np.full((1, 3), 5.0), np.full((1, 3), 10.0)])
    d2 = np.stack([np.array([[10.0, 10.0, 0.0]]), np.full((1, 3), 5.0), np.full((1, 3), 10.0)])
    l2 = g.copy(); l2[0, 0, 2] = 0.0  # noqa: E702  (one camera-0 cell without LiDAR)
    probs = np.full((3, 2, 1, 3), 0.5)
    lidar1 = g.copy(); lidar1[2] = 0.0  # noqa: E702
    l2[2] = 0.0
    out = summarize_depth({"a": depth_frame_sums(d1, probs, lidar1, (1, 60)), "b": depth_frame_sums(d2, probs, l2, (1, 60))}, 2)
    med = out["depth_median_ratio"]
    assert med[0] == pytest.approx(1.0, rel=2e-3) and med[1] == pytest.approx(0.5, rel=2e-3) and med[2] is None


def test_depth_metrics_name_shape_mismatches():
    with pytest.raises(ValueError, match="LiDAR depth"):
        depth_frame_sums(np.zeros((1, 2, 3)), np.zeros((1, 4, 2, 3)), np.zeros((1, 3, 2)), (2.0, 58.0))
    with pytest.raises(ValueError, match="probabilities"):
        depth_frame_sums(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), (2.0, 58.0))


# ----------------------------------------------------------------------------- bootstrap
def _scenes(n_scenes: int, frames_per_scene: int, seed: int, miss: float = 0.3):
    """GT cars and noisy predictions; each scene's frames share a scene id."""
    rng = np.random.default_rng(seed)
    gt, pred, scene_of = {}, {}, {}
    for s in range(n_scenes):
        quality = rng.uniform(0, 1)  # scenes differ: the bootstrap must see it
        for f in range(frames_per_scene):
            fid = f"s{s}f{f}"
            n = 4
            xy = np.c_[np.arange(n) * 7.0 - 10, np.full(n, f * 3.0 - 5)]
            boxes = np.c_[xy, np.zeros(n), np.tile(CAR, (n, 1)), rng.uniform(-3, 3, n)]
            gt[fid] = FrameBoxes(boxes, ["car"] * n)
            keep = rng.random(n) > miss * quality
            pb = boxes[keep].copy()
            pb[:, :2] += rng.normal(0, 0.6 * quality, (len(pb), 2))
            pred[fid] = FrameBoxes(pb, ["car"] * len(pb), rng.uniform(0.2, 1.0, len(pb)))
            scene_of[fid] = f"scene-{s}"
    return gt, pred, scene_of


def test_identity_resample_equals_evaluate():
    gt, pred, _ = _scenes(5, 3, 0)
    table = match_table(gt, pred, EvalProtocol())
    full = evaluate(gt, pred, EvalProtocol())
    once = table_summary(table, np.ones(len(table.frames), dtype=np.int64))
    for k in ("nds_star", "mAP", "mATE", "mASE", "mAOE"):
        assert once[k] == pytest.approx(full[k], abs=1e-12), k


def test_duplicating_every_frame_keeps_the_metrics():
    """A frame taken twice adds its GT and predictions twice: the PR curve has the same corners (only
    the 101-point recall interpolation sees the extra steps between them), the TP errors are equal."""
    gt, pred, _ = _scenes(4, 3, 1)
    table = match_table(gt, pred, EvalProtocol())
    once, twice = table_summary(table), table_summary(table, np.full(len(table.frames), 2))
    assert twice["mAP"] == pytest.approx(once["mAP"], abs=1e-3)
    assert twice["mATE"] == pytest.approx(once["mATE"], abs=1e-3)
    half = table_summary(table, np.r_[np.ones(6, dtype=np.int64), np.zeros(len(table.frames) - 6, dtype=np.int64)])
    assert half["mAP"] != pytest.approx(once["mAP"], abs=1e-3)  # another subset does change the score


def test_scene_draws_are_deterministic_and_resample_whole_scenes():
    gt, pred, scene_of = _scenes(6, 4, 2)
    frames = list(gt)
    a, b = scene_draws(frames, scene_of, 50, seed=3), scene_draws(frames, scene_of, 50, seed=3)
    assert np.array_equal(a.counts, b.counts) and a.fingerprint == b.fingerprint
    c = scene_draws(frames, scene_of, 50, seed=4)
    assert not np.array_equal(a.counts, c.counts) and a.fingerprint != c.fingerprint
    assert a.counts.shape == (50, 24) and a.num_scenes == 6
    per_scene = a.counts.reshape(50, 6, 4)
    assert (per_scene == per_scene[..., :1]).all()  # the frames of a scene are taken together
    assert (per_scene[..., 0].sum(1) == 6).all()  # as many scenes as the split has
    # the same split and seed give the same draws whatever order the frames come in
    assert scene_draws(frames[::-1], scene_of, 50, seed=3).fingerprint == a.fingerprint
    table = match_table(gt, pred, EvalProtocol())
    draws = scene_draws(table.frames, scene_of, 40, seed=0)
    x, y = bootstrap_table(table, draws), bootstrap_table(table, draws)
    assert np.array_equal(x["nds_star"], y["nds_star"]) and x["nds_star"].std() > 0
    with pytest.raises(ValueError, match="no scene id"):
        scene_draws(frames, {k: v for k, v in scene_of.items() if k != frames[0]}, 10)


def test_scene_bootstrap_interval_covers_the_true_mean_at_about_the_nominal_rate():
    """Simulation: scenes with a per-scene mean (random effect) and correlated frames; the interval
    of the mean over frames covers the population mean in about 95 % of the experiments."""
    rng = np.random.default_rng(0)
    n_exp, hits = 300, 0
    for _ in range(n_exp):
        n_scenes, per = 25, 6
        scene_mean = rng.normal(0.5, 0.1, n_scenes)
        values = (scene_mean[:, None] + rng.normal(0, 0.05, (n_scenes, per))).ravel()  # [F]
        frames = [f"{s}-{k}" for s in range(n_scenes) for k in range(per)]
        scene_of = {f: f.split("-")[0] for f in frames}
        draws = scene_draws(frames, scene_of, 400, seed=int(rng.integers(1 << 30)))
        means = draws.counts @ values / draws.counts.sum(1)
        lo, hi = percentile_interval(means)
        hits += lo <= 0.5 <= hi
    rate = hits / n_exp
    assert 0.88 <= rate <= 0.99, rate  # percentile intervals run slightly short with 25 clusters


def test_paired_closed_gap_interval_by_hand():
    """Three draws by hand: per draw (m - dt) / (oracle - dt)."""
    def record(values, fp="abc"):
        return {"nds_star": values[0], "bootstrap": {"fingerprint": fp, "samples": {"nds_star": list(values)}}}

    dt = record([0.20, 0.10, 0.30, 0.20])
    oracle = record([0.40, 0.30, 0.40, 0.20])  # the last draw ties DT: dropped
    model = record([0.30, 0.25, 0.33, 0.90])
    gaps = [50.0, 75.0, 30.0]
    lo, hi = paired_closed_gap(model, dt, oracle)
    assert lo == pytest.approx(np.quantile(gaps, 0.025)) and hi == pytest.approx(np.quantile(gaps, 0.975))
    # pairing matters: the unpaired ratio of intervals would be much wider
    with pytest.raises(ValueError, match="fingerprints"):
        paired_closed_gap(model, dt, record([0.4, 0.3, 0.4, 0.2], fp="other"))
    with pytest.raises(ValueError, match="no bootstrap draws"):
        paired_closed_gap({"nds_star": 0.3}, dt, oracle)


def test_seed_mean_interval_averages_draws_per_draw():
    runs = [{"bootstrap": {"fingerprint": "x", "samples": {"nds_star": [0.1, 0.2, 0.3]}}},
            {"bootstrap": {"fingerprint": "x", "samples": {"nds_star": [0.3, 0.4, 0.5]}}}]
    lo, hi = seed_mean_interval(runs, "nds_star")
    assert lo == pytest.approx(np.quantile([0.2, 0.3, 0.4], 0.025)) and hi == pytest.approx(np.quantile([0.2, 0.3, 0.4], 0.975))
    runs[1]["bootstrap"]["fingerprint"] = "y"
    assert seed_mean_interval(runs, "nds_star") is None


def test_score_adds_intervals_depth_and_paired_closed_gap(tmp_path):
    gt, pred, scene_of = _scenes(6, 3, 5)
    boot = BootstrapSettings(draws=200, seed=0)
    refs = {}
    for name, miss in (("dt", 0.9), ("oracle", 0.0)):
        g, p, _ = _scenes(6, 3, 5, miss=miss)
        refs[name] = tmp_path / f"{name}.json"
        score(p, g, EvalProtocol(), out=refs[name], scenes=scene_of, bootstrap=boot)
    m = score(pred, gt, EvalProtocol(), dt=refs["dt"], oracle=refs["oracle"], scenes=scene_of, bootstrap=boot)
    iv = m["bootstrap"]["intervals"]
    assert iv["nds_star"][0] <= m["nds_star"] <= iv["nds_star"][1]
    assert iv["closed_gap"][0] <= m["closed_gap"] <= iv["closed_gap"][1]
    assert len(m["bootstrap"]["samples"]["nds_star"]) == 200 and m["bootstrap"]["num_scenes"] == 6
    text = format_table(m)
    assert f"NDS* {m['nds_star']:.4f} [{iv['nds_star'][0]:.4f}, {iv['nds_star'][1]:.4f}]" in text
    with pytest.raises(ValueError, match="scene ids"):
        score(pred, gt, EvalProtocol(), bootstrap=boot)
    assert "bootstrap" not in score(pred, gt, EvalProtocol(), bootstrap=BootstrapSettings(draws=0))


def test_bootstrap_record_is_json_ready():
    rec = bootstrap_record({"nds_star": np.array([0.1, np.nan, 0.3])}, scene_draws(["a"], {"a": "s"}, 3))
    assert rec["samples"]["nds_star"] == [0.1, None, 0.3] and rec["intervals"]["nds_star"][0] == pytest.approx(0.105)  # NaN draws are left out


# ----------------------------------------------------------------------------- pi-periodic AOE
def test_aoe_mod_pi_ignores_the_heading_sign_only():
    gt, pred, _ = _scenes(3, 3, 7, miss=0.0)
    flipped = {f: FrameBoxes(np.c_[b.boxes[:, :6], b.boxes[:, 6] + math.pi], b.names, b.scores) for f, b in pred.items()}
    m = evaluate(gt, flipped, EvalProtocol())
    assert m["mAOE"] == pytest.approx(math.pi, abs=1e-9) and m["mAOE_pi"] == pytest.approx(0.0, abs=1e-9)
    quarter = {f: FrameBoxes(np.c_[b.boxes[:, :6], b.boxes[:, 6] + math.pi / 2], b.names, b.scores) for f, b in pred.items()}
    q = evaluate(gt, quarter, EvalProtocol())
    assert q["mAOE"] == pytest.approx(math.pi / 2, abs=1e-9) and q["mAOE_pi"] == pytest.approx(math.pi / 2, abs=1e-9)
    assert m["nds_star"] == pytest.approx((3 * m["mAP"] + (1 - min(1, m["mATE"])) + (1 - m["mASE"]) + 0) / 6)
