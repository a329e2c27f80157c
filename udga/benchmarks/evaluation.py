"""Speed of ``evaluate`` against the official devkit's scoring on the same synthetic input.

The issue's target: 6,000 frames x ~30 GT x ~50 predictions, car class, at least 20x
faster than the devkit's ``accumulate`` (4 thresholds) + ``calc_ap`` + ``calc_tp``. Our
time includes everything ``evaluate`` does (checks, range filter, flattening); the devkit
time excludes building its ``EvalBoxes`` (reported separately).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from udga.evaluation.bootstrap import bootstrap_table, scene_draws
from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.depth import depth_frame_sums
from udga.evaluation.devkit import devkit_available, devkit_scores, load_devkit, to_eval_boxes
from udga.evaluation.metrics import EvalProtocol, evaluate, match_table

__all__ = ["make_benchmark_case", "benchmark_vs_devkit", "benchmark_intervals"]


def make_benchmark_case(*, n_frames: int = 6000, n_gt: int = 30, n_pred: int = 50, seed: int = 0):
    """GT cars and predictions (noisy copies of ~80 % of the GT plus false positives), ego frame."""
    rng = np.random.default_rng(seed)
    gt, preds = {}, {}
    size = np.array([4.5, 1.9, 1.6])
    for f in range(n_frames):
        g = np.c_[rng.uniform(-55, 55, (n_gt, 2)), np.zeros(n_gt), size * rng.uniform(0.8, 1.2, (n_gt, 3)),
                  rng.uniform(-np.pi, np.pi, n_gt)]
        hit = g[rng.random(n_gt) < 0.8]
        p = hit.copy()
        p[:, :2] += rng.normal(0, 0.7, (len(p), 2))
        p[:, 3:6] *= rng.uniform(0.8, 1.2, (len(p), 3))
        p[:, 6] += rng.normal(0, 0.2, len(p))
        k = max(n_pred - len(p), 0)
        fp = np.c_[rng.uniform(-55, 55, (k, 2)), np.zeros(k), size * rng.uniform(0.8, 1.2, (k, 3)), rng.uniform(-3, 3, k)]
        p = np.concatenate([p, fp])
        fid = f"bench{f:05d}"
        gt[fid] = FrameBoxes(g, ["car"] * n_gt, None, rng.integers(0, 50, n_gt), rng.normal(0, 3, (n_gt, 2)))
        preds[fid] = FrameBoxes(p, ["car"] * len(p), np.round(rng.random(len(p)), 3), None, rng.normal(0, 3, (len(p), 2)))
    return gt, preds


def benchmark_vs_devkit(n_frames: int = 6000, n_gt: int = 30, n_pred: int = 50, seed: int = 0,
                        run_devkit: bool = True) -> dict[str, Any]:
    """Time ``evaluate`` and (when installed and asked) the devkit on one synthetic case.

    Returns seconds (``ours_s``, ``devkit_s``, ``devkit_build_s``), ``speedup`` and the
    largest absolute difference of any AP or TP error between the two (``max_abs_diff``).
    """
    gt, preds = make_benchmark_case(n_frames=n_frames, n_gt=n_gt, n_pred=n_pred, seed=seed)
    protocol = EvalProtocol(classes=("car",), range="radial")  # the devkit's range, so both score the same boxes
    t0 = time.perf_counter()
    ours = evaluate(gt, preds, protocol)
    out: dict[str, Any] = {
        "n_frames": n_frames, "n_gt": sum(len(g) for g in gt.values()), "n_pred": sum(len(p) for p in preds.values()),
        "ours_s": time.perf_counter() - t0, "nds_star": ours["nds_star"],
    }

    if not (run_devkit and devkit_available()):
        out["devkit_s"] = None
        return out
    dk = load_devkit()
    t0 = time.perf_counter()
    order = list(preds)
    g, p = to_eval_boxes(dk, gt, order, False, 50.0), to_eval_boxes(dk, preds, order, True, 50.0)
    out["devkit_build_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = devkit_scores(dk, g, p, ("car",), protocol.dist_ths, protocol.dist_th_tp)
    out["devkit_s"] = time.perf_counter() - t0
    out["speedup"] = out["devkit_s"] / out["ours_s"]
    diffs = [abs(ours["per_class"]["car"]["ap"][str(t)] - ref[("car", t)][1]) for t in protocol.dist_ths]
    diffs += [abs(ours["per_class"]["car"][m] - v) for m, v in ref[("car", "tp")].items()]
    out["max_abs_diff"] = float(max(diffs))
    return out


def benchmark_intervals(n_frames: int = 144, frames_per_scene: int = 8, draws: int = 1000, cameras: int = 6,
                        depth_cells: tuple[int, int, int] = (56, 8, 20), seed: int = 0) -> dict[str, Any]:
    """Time the additions to an evaluation: the depth sums of one frame (``cameras`` x D x h x w,
    the cpu_tiny map by default) and ``draws`` scene-bootstrap resamples of an ``n_frames`` split.

    Returns ``depth_ms_per_frame``, ``score_s`` (one ``evaluate``), ``bootstrap_s`` (all draws, NDS*
    and mAP) and the number of scenes.
    """
    rng = np.random.default_rng(seed)
    D, h, w = depth_cells
    logits = rng.normal(0, 1, (cameras, D, h, w))
    probs = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    expected = (probs * (np.arange(D) + 2.5)[None, :, None, None]).sum(1)
    lidar = np.where(rng.random((cameras, h, w)) < 0.3, rng.uniform(2, 60, (cameras, h, w)), 0.0)
    t0 = time.perf_counter()
    reps = 50
    for _ in range(reps):
        depth_frame_sums(expected, probs, lidar, (2.0, 58.0))
    depth_ms = (time.perf_counter() - t0) / reps * 1e3
    gt, preds = make_benchmark_case(n_frames=n_frames, n_gt=12, n_pred=40, seed=seed)
    scene_of = {f: f"scene-{i // frames_per_scene}" for i, f in enumerate(gt)}
    t0 = time.perf_counter()
    evaluate(gt, preds, EvalProtocol())
    score_s = time.perf_counter() - t0
    table = match_table(gt, preds, EvalProtocol())
    t0 = time.perf_counter()
    bootstrap_table(table, scene_draws(table.frames, scene_of, draws, 0))
    return {"depth_ms_per_frame": depth_ms, "score_s": score_s, "bootstrap_s": time.perf_counter() - t0,
            "draws": draws, "n_frames": n_frames, "scenes": len(set(scene_of.values()))}
