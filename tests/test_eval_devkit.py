"""Agreement with the official nuScenes devkit (optional: skipped when it is not installed).

Install for CI with ``pip install --no-deps nuscenes-devkit==1.2.0`` (it needs pyquaternion,
numpy and cv2, already present; matplotlib is optional, see ``udga.evaluation.devkit``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.devkit import devkit_available, devkit_scores, load_devkit, to_eval_boxes
from udga.evaluation.metrics import EvalProtocol, evaluate
from udga.evaluation.results_io import export_results, import_results

if not devkit_available():
    pytest.skip("nuscenes-devkit not installed (pip install --no-deps nuscenes-devkit)", allow_module_level=True)

DK = load_devkit()
CLASSES = ("car", "pedestrian", "barrier", "traffic_cone")
METRICS = ("trans_err", "vel_err", "scale_err", "orient_err", "attr_err")


def _random_case(seed: int, n_frames: int = 25, boundary: bool = True):
    """GT and predictions with ties, duplicates, empty frames, 50 m boxes, yaw wrap, GT-less frames."""
    rng = np.random.default_rng(seed)
    gt, pred = {}, {}
    for f in range(n_frames):
        fid = f"tok{f:03d}"
        m = int(rng.integers(0, 7)) if f % 5 else 0  # every 5th frame has no GT
        xy = rng.uniform(-55, 55, (m, 2))
        if m >= 2 and f % 3 == 0:
            xy[1] = xy[0]  # duplicate GT: ties in distance
        if boundary and m >= 1 and f % 4 == 1:
            xy[0] = (50.0, 0.0) if f % 8 == 1 else (30.0, 40.0)  # exactly 50 m
        yaw = rng.uniform(-np.pi, np.pi, m)
        if m:
            yaw[0] = np.pi - 1e-3
        size = rng.uniform(0.5, 5, (m, 3))
        gb = np.c_[xy, rng.uniform(0, 2, m), size, yaw]
        names = rng.choice(CLASSES, m)
        vel = rng.normal(0, 3, (m, 2))
        vel[rng.random(m) < 0.3] = np.nan
        attrs = [str(a) for a in rng.choice(list(DK.ATTRIBUTE_NAMES) + [""] * 3, m)]
        gt[fid] = FrameBoxes(gb, names, None, rng.choice([-1, 0, 3, 20], m), vel, attrs)
        # predictions: noisy copies (some dropped), duplicates, false positives
        keep = rng.random(m) < 0.8
        pb = gb[keep].copy()
        pb[:, :2] += rng.normal(0, 0.8, (keep.sum(), 2))
        pb[:, 3:6] *= rng.uniform(0.7, 1.3, (keep.sum(), 3))
        pb[:, 6] += rng.normal(0, 0.3, keep.sum())
        if keep.sum() and keep[0]:
            pb[0, 6] = -np.pi + 1e-3  # yaw wrap-around against pi - 1e-3
        pn = list(names[keep])
        k = int(rng.integers(0, 5))
        fp = np.c_[rng.uniform(-55, 55, (k, 2)), np.ones(k), rng.uniform(0.5, 5, (k, 3)), rng.uniform(-3, 3, k)]
        pb = np.concatenate([pb, fp, pb[:1]])  # last one duplicates the first
        pn = pn + list(rng.choice(CLASSES, k)) + pn[:1]
        n = len(pb)
        scores = np.round(rng.random(n), 1)  # many ties
        pvel = rng.normal(0, 3, (n, 2))
        pattrs = [str(a) for a in rng.choice(list(DK.ATTRIBUTE_NAMES) + [""], n)]
        pred[fid] = FrameBoxes(pb, pn, scores, None, pvel, pattrs)
    order = list(pred)
    rng.shuffle(order)  # results order differs from the split order
    return gt, {fid: pred[fid] for fid in order}


def _devkit_metrics(gt, pred, max_dist=50.0):
    order = list(pred) + [f for f in gt if f not in pred]
    g, p = to_eval_boxes(DK, gt, order, False, max_dist), to_eval_boxes(DK, pred, order, True, max_dist)
    return devkit_scores(DK, g, p, CLASSES)


def _assert_agree(gt, pred):
    ours = evaluate(gt, pred, EvalProtocol(classes=CLASSES, range="radial"), return_curves=True)
    ref = _devkit_metrics(gt, pred)
    for name in CLASSES:
        for th in (0.5, 1.0, 2.0, 4.0):
            md, ap = ref[(name, th)]
            mine = ours["curves"][name][th]
            for key in ("recall", "precision", "confidence") + METRICS:
                np.testing.assert_allclose(getattr(mine, key), getattr(md, key), atol=1e-9, rtol=0, err_msg=f"{name} {th} {key}")
            assert abs(ours["per_class"][name]["ap"][str(th)] - ap) < 1e-9
        for m, v in ref[(name, "tp")].items():
            if m in ("attr_err", "vel_err", "orient_err") and name == "traffic_cone" or m in ("attr_err", "vel_err") and name == "barrier":
                assert np.isnan(ours["per_class"][name][m])  # the devkit's evaluate() sets NaN here
            else:
                assert abs(ours["per_class"][name][m] - v) < 1e-9, (name, m)
    return ours


@pytest.mark.parametrize("seed", range(6))
def test_random_cases_agree_with_devkit(seed):
    ours = _assert_agree(*_random_case(seed))
    assert ours["num_gt"] > 0 and ours["num_pred"] > 0


def test_dense_conflicting_matches_agree_with_devkit():
    """Many predictions competing for GT packed into 10 m x 10 m: the greedy order matters."""
    rng = np.random.default_rng(5)
    gt, pred = {}, {}
    for f in range(20):
        m, n = int(rng.integers(0, 25)), int(rng.integers(0, 45))
        g = np.c_[rng.uniform(-5, 5, (m, 2)), np.zeros(m), rng.uniform(1, 5, (m, 3)), rng.uniform(-4, 4, m)]
        p = np.c_[rng.uniform(-6, 6, (n, 2)), np.zeros(n), rng.uniform(1, 5, (n, 3)), rng.uniform(-4, 4, n)]
        gt[f"f{f}"] = FrameBoxes(g, ["car"] * m)
        pred[f"f{f}"] = FrameBoxes(p, ["car"] * n, np.round(rng.random(n), 2))
    _assert_agree(gt, pred)


def test_hand_made_ties_duplicates_and_boundaries_agree_with_devkit():
    car = [4.0, 2.0, 1.5]
    gt = {
        "a": FrameBoxes([[10, 0, 0, *car, 0], [10, 0, 0, *car, 0], [50, 0, 0, *car, 0], [30, 40, 0, *car, 0]], ["car"] * 4),
        "b": FrameBoxes(np.zeros((0, 7)), []),  # empty frame
        "c": FrameBoxes([[-20, 5, 0, *car, np.pi - 0.01]], ["car"]),
        "d": FrameBoxes([[20, 0, 0, *car, 0], [0, 20, 0, *car, 0], [-8, -8, 0, *car, 0]], ["car"] * 3),
        "e": FrameBoxes([[0, -10, 0, *car, 0], [0, -9, 0, 5, 3, 2, 1]], ["car"] * 2),  # equidistant GT pair
    }
    pred = {
        "c": FrameBoxes([[-20.2, 5, 0, *car, -np.pi + 0.01]], ["car"], [0.5]),
        "a": FrameBoxes([[10.1, 0, 0, *car, 0], [10.1, 0, 0, *car, 0], [10.1, 0, 0, *car, 0], [49.9, 0, 0, *car, 0]],
                        ["car"] * 4, [0.5, 0.5, 0.9, 0.5]),
        "b": FrameBoxes([[1, 1, 0, *car, 0], [2, 2, 0, *car, 0]], ["car"] * 2, [0.5, 0.95]),  # predictions, no GT
        # distances exactly 0.5 and 1.0 (not a match at that threshold), a prediction exactly 50 m away
        "d": FrameBoxes([[20.5, 0, 0, *car, 0], [0, 21, 0, *car, 0], [50, 0, 0, *car, 0], [-8, -6, 0, *car, 0]],
                        ["car"] * 4, [0.7, 0.6, 0.99, 0.1]),
        "e": FrameBoxes([[0, -9.5, 0, *car, 0]], ["car"], [0.8]),  # 0.5 m from both: takes the first
    }
    _assert_agree(gt, pred)


def _yaw_poses(frame_ids, seed):
    rng = np.random.default_rng(seed)
    poses = {}
    for fid in frame_ids:
        yaw = rng.uniform(-np.pi, np.pi)
        T = np.eye(4)
        T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        T[:3, 3] = rng.uniform(-500, 500, 3)
        poses[fid] = T
    return poses


def _devkit_from_json(dk_results: dict, poses: dict, order: list, max_dist: float = 50.0):
    """The devkit's load_prediction + add_center_dist + filter_eval_boxes on a results dict."""
    loaded = DK.EvalBoxes.deserialize(dk_results, DK.DetectionBox)
    out = DK.EvalBoxes()
    for fid in order:
        kept = []
        for b in loaded[fid]:
            b.ego_translation = tuple(float(v) for v in np.asarray(b.translation) - poses[fid][:3, 3])
            if b.ego_dist < max_dist and not b.num_pts == 0:
                kept.append(b)
        out.add_boxes(fid, kept)
    return out


def test_exported_results_load_in_devkit_and_score_the_same_in_the_global_frame(tmp_path):
    gt, pred = _random_case(7, n_frames=12, boundary=False)  # exact 50 m is not exact after a rotation
    poses = _yaw_poses(gt, seed=1)
    path = tmp_path / "results.json"
    export_results(pred, poses, path)
    data = json.loads(path.read_text())
    boxes = DK.EvalBoxes.deserialize(data["results"], DK.DetectionBox)  # what load_prediction does
    assert list(boxes.sample_tokens) == list(pred)
    for fid, fb in pred.items():
        assert len(boxes[fid]) == len(fb)
        T = poses[fid]
        for i, b in enumerate(boxes[fid]):
            np.testing.assert_allclose(b.translation, T[:3, :3] @ fb.boxes[i, :3] + T[:3, 3], atol=1e-9)
            assert b.detection_score == fb.scores[i] and b.detection_name == fb.names[i]
    # score in the global frame with the devkit, and in the ego frame after import with ours
    gt_json = export_results({f: FrameBoxes(g.boxes, g.names, np.zeros(len(g)), g.num_lidar_pts, g.velocities,
                                            g.attributes) for f, g in gt.items()}, poses)["results"]
    for fid, g in gt.items():
        for b, n in zip(gt_json[fid], g.num_lidar_pts):
            b["num_pts"] = int(n)
    order = list(pred)
    ref = devkit_scores(DK, _devkit_from_json(gt_json, poses, order), _devkit_from_json(data["results"], poses, order), CLASSES)
    back, _ = import_results(path, poses)
    ours = evaluate(gt, back, EvalProtocol(classes=CLASSES, range="radial"))
    for name in CLASSES:
        for th in (0.5, 1.0, 2.0, 4.0):
            assert abs(ours["per_class"][name]["ap"][str(th)] - ref[(name, th)][1]) < 1e-9
        for m in ("trans_err", "scale_err"):
            assert abs(ours["per_class"][name][m] - ref[(name, "tp")][m]) < 1e-9


def test_benchmark_reports_agreement_on_a_small_case():
    from udga.benchmarks.evaluation import benchmark_vs_devkit

    out = benchmark_vs_devkit(n_frames=20, n_gt=10, n_pred=15)
    assert out["n_pred"] == 20 * 15 and out["max_abs_diff"] < 1e-9 and out["devkit_s"] > 0
