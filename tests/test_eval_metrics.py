"""Hand-checked NDS*, AP, TP errors, protocol switches and Closed Gap."""

from __future__ import annotations

import json
import logging
import math
import re

import numpy as np
import pytest

from udga.evaluation.algo import MetricCurves, calc_ap, calc_tp, cummean, yaw_diff
from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.config import EvalConfig
from udga.evaluation.metrics import EvalProtocol, add_closed_gap, build_protocol, closed_gap, evaluate, format_table
from udga.evaluation.runner import score

CAR = [4.0, 2.0, 1.5]


def _scene(n_frames: int = 8, per_frame: int = 5, seed: int = 0):
    """GT cars on a grid (>= 5 m apart, inside 50 m) and perfect predictions with distinct scores."""
    rng = np.random.default_rng(seed)
    gt, pred = {}, {}
    k = 0
    for f in range(n_frames):
        xy = np.stack(np.meshgrid(np.arange(per_frame) * 6.0 - 12, [f * 2.0 - 8]), -1).reshape(-1, 2)
        boxes = np.c_[xy, np.zeros(per_frame), np.tile(CAR, (per_frame, 1)), rng.uniform(-3, 3, per_frame)]
        gt[f"f{f}"] = FrameBoxes(boxes, ["car"] * per_frame)
        scores = 1.0 - (k + np.arange(per_frame)) / 1000.0
        k += per_frame
        pred[f"f{f}"] = FrameBoxes(boxes.copy(), ["car"] * per_frame, scores)
    return gt, pred


def _shifted(pred, dx=0.0, dyaw=0.0):
    out = {}
    for fid, fb in pred.items():
        b = fb.boxes.copy()
        b[:, 0] += dx
        b[:, 6] += dyaw
        out[fid] = FrameBoxes(b, fb.names, fb.scores)
    return out


def test_perfect_predictions_give_nds_star_one():
    gt, pred = _scene()
    m = evaluate(gt, pred, EvalProtocol())
    assert m["nds_star"] == pytest.approx(1.0, abs=1e-12)
    assert m["mAP"] == pytest.approx(1.0, abs=1e-12)
    assert m["mATE"] == m["mASE"] == m["mAOE"] == 0.0
    assert m["num_gt"] == m["num_pred"] == 40
    assert "nds" not in m  # no GT velocities / attributes -> no full NDS


def test_shift_of_075_m_misses_only_the_half_metre_threshold():
    gt, pred = _scene()
    m = evaluate(gt, _shifted(pred, dx=0.75), EvalProtocol())
    assert m["ap"]["0.5"] == 0.0
    for t in ("1.0", "2.0", "4.0"):
        assert m["ap"][t] == pytest.approx(1.0, abs=1e-12)
    assert m["mAP"] == pytest.approx(0.75, abs=1e-12)
    assert m["mATE"] == pytest.approx(0.75, abs=1e-12)
    assert m["nds_star"] == pytest.approx((3 * 0.75 + 0.25 + 1 + 1) / 6, abs=1e-12)


def test_yaw_off_by_pi_gives_maoe_pi_capped_in_nds_star():
    gt, pred = _scene()
    m = evaluate(gt, _shifted(pred, dyaw=np.pi), EvalProtocol())
    assert m["mAOE"] == pytest.approx(np.pi, abs=1e-9)
    assert m["nds_star"] == pytest.approx((3 * 1.0 + 1 + 1 + 0) / 6, abs=1e-12)


def test_single_false_positive_above_every_tp_lowers_ap_by_hand_computed_amount():
    # one GT, found: AP = 1. Add an FP scored above it: tp = [0, 1], prec = [0, 1/2], rec = [0, 1],
    # so prec(r) = r / 2 on the grid and AP = mean_{i=11..100} max(0, i/200 - 0.1) / 0.9
    #   = (sum_{i=21..100} (i/200 - 0.1)) / 90 / 0.9 = 16.2 / 81 = 0.2
    gt = {"a": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"])}
    tp = FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"], [0.8])
    assert evaluate(gt, {"a": tp}, EvalProtocol())["mAP"] == pytest.approx(1.0, abs=1e-12)
    with_fp = {"a": FrameBoxes([[0, 0, 0, *CAR, 0], [30, 0, 0, *CAR, 0]], ["car"] * 2, [0.8, 0.9])}
    m = evaluate(gt, with_fp, EvalProtocol())
    assert m["mAP"] == pytest.approx(0.2, abs=1e-12)
    assert m["mATE"] == 0.0  # the TP errors are unaffected by the FP
    # two GT, both found after the FP: prec = r on [0, 1/2], 1/2 + (r - 1/2) / 3 on [1/2, 1]
    #   sum_{i=11..50} (i - 10) / 100 = 8.2, sum_{j=1..50} (0.4 + j / 300) = 24.25 -> AP = 32.45 / 81
    gt2 = {"a": FrameBoxes([[0, 0, 0, *CAR, 0], [10, 0, 0, *CAR, 0]], ["car"] * 2)}
    pred2 = {"a": FrameBoxes([[30, 0, 0, *CAR, 0], [0, 0, 0, *CAR, 0], [10, 0, 0, *CAR, 0]], ["car"] * 3, [0.9, 0.8, 0.7])}
    assert evaluate(gt2, pred2, EvalProtocol())["mAP"] == pytest.approx(32.45 / 81, abs=1e-12)


def test_no_gt_or_no_match_gives_ap_zero_and_errors_one():
    gt = {"a": FrameBoxes(np.zeros((0, 7)), [])}
    pred = {"a": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"], [0.5])}
    m = evaluate(gt, pred, EvalProtocol())
    assert m["mAP"] == 0.0 and m["mATE"] == m["mASE"] == m["mAOE"] == 1.0 and m["nds_star"] == 0.0
    gt = {"a": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"])}
    m = evaluate(gt, {"a": FrameBoxes([[10, 0, 0, *CAR, 0]], ["car"], [0.5])}, EvalProtocol())
    assert m["mAP"] == 0.0 and m["mATE"] == 1.0 and m["nds_star"] == 0.0


def test_low_max_recall_gives_error_one():
    # 1 match out of 10 GT: max recall 0.1 < 0.11 -> TP errors are 1
    gt = {"a": FrameBoxes([[i * 5.0, 0, 0, *CAR, 0] for i in range(10)], ["car"] * 10)}
    m = evaluate(gt, {"a": FrameBoxes([[0.1, 0, 0, *CAR, 0]], ["car"], [0.5])}, EvalProtocol())
    assert m["mATE"] == 1.0 and m["mAP"] == 0.0


def test_ap_and_tp_helpers_match_their_definitions():
    c = MetricCurves.no_predictions()
    c.precision = np.linspace(1, 0, 101)
    assert calc_ap(c, 0.1, 0.1) == pytest.approx(np.mean(np.clip(np.linspace(1, 0, 101)[11:] - 0.1, 0, None)) / 0.9)
    c.confidence = np.r_[np.linspace(1, 0.5, 51), np.zeros(50)]
    c.trans_err = np.arange(101.0)
    assert c.max_recall_ind == 50
    assert calc_tp(c, 0.1, "trans_err") == pytest.approx(np.mean(np.arange(11.0, 51.0)))
    np.testing.assert_allclose(cummean(np.array([np.nan, 1.0, 3.0])), [0.0, 1.0, 2.0])
    np.testing.assert_allclose(cummean(np.array([np.nan, np.nan])), [1.0, 1.0])
    np.testing.assert_allclose(yaw_diff(np.array([np.pi - 0.1, 0.0]), np.array([-np.pi + 0.1, np.pi])), [0.2, np.pi])
    np.testing.assert_allclose(yaw_diff(np.array([0.0]), np.array([np.pi]), period=np.pi), [0.0], atol=1e-12)


def test_square_and_radial_ranges_and_the_50_m_boundary():
    gt = {"a": FrameBoxes([[50, 50, 0, *CAR, 0], [50, 0, 0, *CAR, 0], [49, 0, 0, *CAR, 0], [50.01, 0, 0, *CAR, 0]], ["car"] * 4)}
    pred = {"a": FrameBoxes(gt["a"].boxes, ["car"] * 4, [0.9, 0.8, 0.7, 0.6])}
    sq = evaluate(gt, pred, EvalProtocol(range="square"))
    rad = evaluate(gt, pred, EvalProtocol(range="radial"))
    assert (sq["num_gt"], sq["num_pred"]) == (3, 3)  # |x|, |y| <= 50 keeps the corner and the 50 m box
    assert (rad["num_gt"], rad["num_pred"]) == (1, 1)  # ego distance < 50 keeps only 49 m
    assert sq["protocol"]["range"] == "square" and rad["protocol"]["range"] == "radial"
    per_class = evaluate(gt, pred, EvalProtocol(range="square", class_max_dist={"car": 49.5}))
    assert per_class["num_gt"] == 1


def test_empty_gt_filter_keeps_unknown_counts_and_fps_in_gt_less_frames_count():
    boxes = [[0, 0, 0, *CAR, 0], [10, 0, 0, *CAR, 0], [20, 0, 0, *CAR, 0]]
    gt = {"a": FrameBoxes(boxes, ["car"] * 3, None, [0, -1, 5]), "b": FrameBoxes(np.zeros((0, 7)), [])}
    pred = {"a": FrameBoxes(boxes[1:], ["car"] * 2, [0.5, 0.4]), "b": FrameBoxes([[5, 5, 0, *CAR, 0]], ["car"], [0.9])}
    m = evaluate(gt, pred, EvalProtocol())
    assert m["num_gt"] == 2 and m["num_pred"] == 3
    assert m["mAP"] < 1.0  # the FP in the GT-less frame ranks first
    m_no_fp = evaluate(gt, {"a": pred["a"], "b": FrameBoxes(np.zeros((0, 7)), [], [])}, EvalProtocol())
    assert m_no_fp["mAP"] == pytest.approx(1.0)
    assert evaluate(gt, pred, EvalProtocol(filter_empty_gt=False))["num_gt"] == 3


def test_prediction_cap_keeps_highest_scores_and_warns(caplog):
    gt = {"a": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"])}
    boxes = np.array([[0, 0, 0, *CAR, 0]] + [[30, 30, 0, *CAR, 0]] * 9)
    scores = np.r_[0.05, np.linspace(0.1, 0.9, 9)]  # the TP has the lowest score
    with caplog.at_level(logging.WARNING):
        m = evaluate(gt, {"a": FrameBoxes(boxes, ["car"] * 10, scores)}, EvalProtocol(max_boxes_per_frame=5))
    assert m["num_pred"] == 5 and m["mAP"] == 0.0
    assert "more than 5 predictions" in caplog.text


def test_full_nds_when_velocities_and_attributes_exist():
    gt, pred = _scene(n_frames=2)
    vel = {f: np.ones((len(fb), 2)) for f, fb in gt.items()}
    gt = {f: FrameBoxes(fb.boxes, fb.names, None, None, vel[f], ["vehicle.moving"] * len(fb)) for f, fb in gt.items()}
    pred = {f: FrameBoxes(fb.boxes, fb.names, fb.scores, None, vel[f] + [0.3, 0.4], ["vehicle.moving"] * len(fb))
            for f, fb in pred.items()}
    m = evaluate(gt, pred, EvalProtocol())
    assert m["mAVE"] == pytest.approx(0.5) and m["mAAE"] == 0.0
    assert m["nds"] == pytest.approx((5 + 0.5 + 4) / 10)


def test_multi_class_mean_and_devkit_nan_rules():
    gt, pred = _scene(n_frames=2)
    cone = {f: FrameBoxes([[0, 30, 0, 0.4, 0.4, 1.0, 0]], ["traffic_cone"]) for f in gt}
    gt2 = {f: FrameBoxes(np.r_[gt[f].boxes, cone[f].boxes], list(gt[f].names) + ["traffic_cone"]) for f in gt}
    m = evaluate(gt2, pred, EvalProtocol(classes=("car", "traffic_cone")))
    assert m["per_class"]["traffic_cone"]["mean_ap"] == 0.0 and math.isnan(m["per_class"]["traffic_cone"]["orient_err"])
    assert m["mAP"] == pytest.approx(0.5)
    assert m["mAOE"] == pytest.approx(0.0)  # nanmean over classes ignores the cone's NaN
    assert m["mATE"] == pytest.approx(0.5)  # (0 + 1) / 2
    assert "traffic_cone" in format_table(m)


def test_closed_gap_and_protocol_from_config():
    assert closed_gap(0.4, 0.3, 0.5) == pytest.approx(50.0)
    with pytest.raises(ValueError, match="undefined"):
        closed_gap(0.4, 0.3, 0.3)
    p = build_protocol(EvalConfig(range="radial", classes=["car", "truck"]))
    assert p.range == "radial" and p.classes == ("car", "truck") and p.dist_ths == (0.5, 1.0, 2.0, 4.0)


def test_ties_go_to_the_later_prediction():
    # two predictions with equal scores compete for one GT: the later one in input order wins
    gt = {"a": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"])}
    pred = {"a": FrameBoxes([[0.3, 0, 0, *CAR, 0], [0.1, 0, 0, *CAR, 0]], ["car"] * 2, [0.5, 0.5])}
    m = evaluate(gt, pred, EvalProtocol())
    assert m["mATE"] == pytest.approx(0.1)
    pred_swapped = {"a": FrameBoxes(pred["a"].boxes[::-1], ["car"] * 2, [0.5, 0.5])}
    assert evaluate(gt, pred_swapped, EvalProtocol())["mATE"] == pytest.approx(0.3)


def test_class_names_are_checked_against_devkit_names_and_gt():
    with pytest.raises(ValueError, match=r"class_max_dist names \['truck'\].*not in eval.classes \['car'\]"):
        build_protocol(EvalConfig(classes=["car"], class_max_dist={"car": 40.0, "truck": 50.0}))
    with pytest.raises(ValueError, match=r"eval.classes \['kar'\] are neither nuScenes detection names.*GT class mapping \['car'\]"):
        build_protocol(EvalConfig(classes=["car", "kar"]), class_map={"vehicle.car": "car"})
    assert build_protocol(EvalConfig(classes=["vehicle"]), class_map={"TYPE_VEHICLE": "vehicle"}).classes == ("vehicle",)
    gt, pred = _scene(2, 2)
    with pytest.raises(ValueError, match=r"eval.classes \['kar'\].*GT boxes of the evaluated frames \['car'\]"):
        evaluate(gt, pred, EvalProtocol(classes=("car", "kar")))
    # a custom class the GT carries, and a devkit class absent from this GT, are fine
    gt_v = {f: FrameBoxes(g.boxes, ["vehicle"] * len(g)) for f, g in gt.items()}
    pred_v = {f: FrameBoxes(p.boxes, ["vehicle"] * len(p), p.scores) for f, p in pred.items()}
    assert evaluate(gt_v, pred_v, EvalProtocol(classes=("vehicle", "truck")))["per_class"]["vehicle"]["mean_ap"] == pytest.approx(1.0)


def test_closed_gap_refuses_references_scored_under_another_protocol(tmp_path, caplog):
    gt, pred = _scene(2, 2)
    m = evaluate(gt, pred, EvalProtocol())
    other = evaluate(gt, pred, EvalProtocol(range="radial"))
    dt, oracle = {"nds_star": 0.2, "protocol": other["protocol"]}, {"nds_star": 0.6, "protocol": m["protocol"]}
    with pytest.raises(ValueError, match=r"Direct Transfer \(dt.json\) metrics were scored under a different protocol "
                                         r"\(range: this run 'square', Direct Transfer \(dt.json\) 'radial'\)"):
        add_closed_gap(dict(m), dt, oracle, sources=("dt.json", "or.json"))
    got = add_closed_gap(dict(m), dt, oracle, allow_protocol_mismatch=True)
    assert got["closed_gap"] == pytest.approx((m["nds_star"] - 0.2) / 0.4 * 100)
    same = add_closed_gap(dict(m), {"nds_star": 0.2, "protocol": json.loads(json.dumps(m["protocol"]))}, oracle)
    assert same["closed_gap"] == pytest.approx(got["closed_gap"])  # a JSON round trip is the same protocol
    paths = []
    for name, ref in (("dt", dt), ("or", oracle)):
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps(ref))
    with pytest.raises(ValueError, match=f"Direct Transfer \\({re.escape(str(paths[0]))}\\).*radial"):
        score(pred, gt, EvalProtocol(), dt=paths[0], oracle=paths[1])
    assert score(pred, gt, EvalProtocol(), dt=paths[0], oracle=paths[1], allow_protocol_mismatch=True)["closed_gap"] == \
        pytest.approx(got["closed_gap"])
