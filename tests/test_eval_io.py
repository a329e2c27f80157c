"""Results files (export/import), bad input and the results-mode CLI on a tiny nuScenes root."""

from __future__ import annotations

import importlib.util
import json
import logging
from pathlib import Path

import numpy as np
import pytest

from fixtures.nusc_tiny import write_nusc_tiny
from udga.evaluation.boxes import FrameBoxes
from udga.evaluation.metrics import EvalProtocol, evaluate
from udga.evaluation.results_io import export_results, import_results
from udga.evaluation.runner import load_ground_truth

CAR = [4.0, 2.0, 1.5]
ROOT = Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("udga_tool_eval", ROOT / "tools" / "eval.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _yaw_pose(yaw: float, t) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:3, 3] = t
    return T


def _preds(n_frames=3, seed=0):
    rng = np.random.default_rng(seed)
    preds, poses = {}, {}
    for f in range(n_frames):
        m = 4
        boxes = np.c_[rng.uniform(-40, 40, (m, 3)), rng.uniform(0.5, 5, (m, 3)), rng.uniform(-np.pi, np.pi, m)]
        preds[f"s{f}"] = FrameBoxes(boxes, ["car", "pedestrian", "car", "truck"], rng.random(m), None,
                                    rng.normal(0, 2, (m, 2)), ["vehicle.moving", "", "vehicle.parked", ""])
        poses[f"s{f}"] = _yaw_pose(rng.uniform(-np.pi, np.pi), rng.uniform(-900, 900, 3))
    return preds, poses


def test_export_import_round_trip(tmp_path):
    preds, poses = _preds()
    path = tmp_path / "r.json"
    data = export_results(preds, poses, path)
    assert set(data) == {"meta", "results"} and data["meta"]["use_camera"] is True
    box = data["results"]["s0"][0]
    assert set(box) == {"sample_token", "translation", "size", "rotation", "velocity", "detection_name",
                        "detection_score", "attribute_name"}
    assert box["size"] == [preds["s0"].boxes[0, 4], preds["s0"].boxes[0, 3], preds["s0"].boxes[0, 5]]  # w, l, h
    back, meta = import_results(path, poses)
    assert meta == data["meta"] and list(back) == list(preds)
    for fid, fb in preds.items():
        np.testing.assert_allclose(back[fid].boxes[:, :6], fb.boxes[:, :6], atol=1e-9)
        dyaw = (back[fid].boxes[:, 6] - fb.boxes[:, 6] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(dyaw, 0, atol=1e-9)
        np.testing.assert_allclose(back[fid].velocities, fb.velocities, atol=1e-9)
        assert list(back[fid].names) == list(fb.names) and list(back[fid].attributes) == list(fb.attributes)
        np.testing.assert_array_equal(back[fid].scores, fb.scores)
    gt = {fid: FrameBoxes(fb.boxes, fb.names) for fid, fb in preds.items()}
    m = evaluate(gt, back, EvalProtocol(classes=("car", "pedestrian", "truck")))
    assert m["nds_star"] == pytest.approx(1.0, abs=1e-9)


def test_global_translation_and_rotation_follow_the_pose(tmp_path):
    fb = FrameBoxes([[10.0, 0.0, 1.0, *CAR, 0.0]], ["car"], [0.5], None, [[1.0, 0.0]])
    T = _yaw_pose(np.pi / 2, [100.0, 200.0, 3.0])
    box = export_results({"a": fb}, {"a": T})["results"]["a"][0]
    np.testing.assert_allclose(box["translation"], [100.0, 210.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(box["rotation"], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(box["velocity"], [0.0, 1.0], atol=1e-12)


def _write(path: Path, results: dict) -> Path:
    path.write_text(json.dumps({"meta": {}, "results": results}))
    return path


def _box(**over):
    box = {"sample_token": "a", "translation": [1.0, 2.0, 0.0], "size": [2.0, 4.0, 1.5], "rotation": [1.0, 0, 0, 0],
           "velocity": [0.0, 0.0], "detection_name": "car", "detection_score": 0.5, "attribute_name": ""}
    box.update(over)
    return box


def test_bad_results_files_are_named_errors(tmp_path, caplog):
    poses = {"a": np.eye(4)}
    bad = tmp_path / "bad.json"
    bad.write_text('{"meta": {}, "results": {"a": [}')
    with pytest.raises(ValueError, match=r"bad\.json: malformed JSON at line 1 column 32 \(char 31\)"):
        import_results(bad, poses)
    with pytest.raises(ValueError, match="frame a: .*NaN, infinite or negative score"):
        import_results(_write(tmp_path / "nan.json", {"a": [_box(detection_score=float("nan"))]}), poses)
    with pytest.raises(ValueError, match="frame a: .*negative score"):
        import_results(_write(tmp_path / "neg.json", {"a": [_box(detection_score=-0.1)]}), poses)
    with pytest.raises(ValueError, match="frame a: 1 prediction.* size <= 0"):
        import_results(_write(tmp_path / "size.json", {"a": [_box(size=[2.0, 0.0, 1.5])]}), poses)
    with pytest.raises(ValueError, match="frame a: result box #0 has no 'rotation'"):
        b = _box()
        del b["rotation"]
        import_results(_write(tmp_path / "key.json", {"a": [b]}), poses)
    with pytest.raises(ValueError, match="frame a: 'translation' of some result box is not 3 numbers"):
        import_results(_write(tmp_path / "num.json", {"a": [_box(translation=[1.0, "x", 0.0])]}), poses)
    preds, _ = import_results(_write(tmp_path / "vel.json", {"a": [_box(velocity=None), _box(velocity=[None, 1.0])]}), poses)
    assert np.isnan(preds["a"].velocities[0]).all() and np.isnan(preds["a"].velocities[1, 0])
    with pytest.raises(ValueError, match=r"1 sample token\(s\) are not in the evaluated split, e.g. \['zz'\]"):
        import_results(_write(tmp_path / "extra.json", {"a": [], "zz": []}), poses)
    with pytest.raises(FileNotFoundError, match="results file not found"):
        import_results(tmp_path / "nope.json", poses)
    with caplog.at_level(logging.WARNING):
        preds, _ = import_results(_write(tmp_path / "cls.json", {"a": [_box(), _box(detection_name="ufo"), _box(detection_name="ufo")]}), poses)
    assert len(preds["a"]) == 1 and "ignored 2 box(es) with unknown detection_name: {'ufo': 2}" in caplog.text


def test_missing_frames_error_with_count_and_examples():
    gt = {f"t{i}": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"]) for i in range(5)}
    preds = {"t0": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"], [0.9])}
    with pytest.raises(ValueError, match=r"results miss 4 of 5 frames of the split, e.g. \['t1', 't2', 't3'\]"):
        evaluate(gt, preds, EvalProtocol())
    m = evaluate(gt, preds, EvalProtocol(), allow_missing=True)
    assert m["num_gt"] == 5 and m["num_frames"] == 5
    with pytest.raises(ValueError, match="frame t0: .*negative score"):
        evaluate(gt, {**preds, "t0": FrameBoxes([[0, 0, 0, *CAR, 0]], ["car"], [-1.0])}, EvalProtocol(), allow_missing=True)


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nusc_eval")
    write_nusc_tiny(str(root), splits={"val": ["scene-0001", "scene-0002"], "train": []}, empty_sample=(1, 2))
    return root


def test_cli_results_mode_scores_exported_gt_and_closed_gap(tiny_root, tmp_path, capsys):
    gt, poses, _ = load_ground_truth("nuscenes", str(tiny_root), "v1.0-trainval", "val")
    assert len(gt) == 6 and sum(len(g) for g in gt.values()) == 10
    assert set(np.concatenate([g.names for g in gt.values()])) == {"car", "pedestrian"}
    perfect = {f: FrameBoxes(g.boxes, g.names, np.linspace(0.9, 0.5, len(g)), None, g.velocities, g.attributes)
               for f, g in gt.items()}
    res = export_results(perfect, poses, tmp_path / "perfect.json")
    tool = _load_tool()
    out = tmp_path / "m.json"
    args = ["--results", str(tmp_path / "perfect.json"), "--data-root", str(tiny_root), "--split", "val",
            "--classes", "car,pedestrian", "--out", str(out)]
    assert tool.main(args) == 0
    metrics = json.loads(out.read_text())
    assert metrics["nds_star"] == pytest.approx(1.0, abs=1e-9)
    assert metrics["num_gt"] == metrics["num_pred"] == 6  # scene-0002 boxes lie > 50 m from the ego
    assert metrics["protocol"]["range"] == "square" and metrics["protocol"]["classes"] == ["car", "pedestrian"]
    assert set(metrics) >= {"nds_star", "mAP", "mATE", "mASE", "mAOE", "ap", "num_gt", "num_pred", "protocol", "per_class"}
    assert metrics["bootstrap"]["num_scenes"] == 2 and metrics["bootstrap"]["draws"] == 1000  # resampled by scene
    assert metrics["bootstrap"]["intervals"]["nds_star"] == pytest.approx([1.0, 1.0])  # perfect in every draw
    assert "NDS* 1.0000 [1.0000, 1.0000]" in capsys.readouterr().out
    # closed gap: DT 0.2, Oracle 0.6 -> (1.0 - 0.2) / 0.4 = 200 %
    (tmp_path / "dt.json").write_text(json.dumps({"nds_star": 0.2}))
    (tmp_path / "or.json").write_text(json.dumps({"nds_star": 0.6}))
    assert tool.main(args + ["--dt", str(tmp_path / "dt.json"), "--oracle", str(tmp_path / "or.json")]) == 0
    assert json.loads(out.read_text())["closed_gap"] == pytest.approx(200.0)
    # references scored under another protocol: an error, unless --allow-protocol-mismatch
    other = {**metrics["protocol"], "range": "radial"}
    for name, nds in (("dt_r.json", 0.2), ("or_r.json", 0.6)):
        (tmp_path / name).write_text(json.dumps({"nds_star": nds, "protocol": other}))
    refs = ["--dt", str(tmp_path / "dt_r.json"), "--oracle", str(tmp_path / "or_r.json")]
    with pytest.raises(ValueError, match="protocol"):
        tool.main(args + refs)
    assert tool.main(args + refs + ["--allow-protocol-mismatch"]) == 0
    assert json.loads(out.read_text())["closed_gap"] == pytest.approx(200.0)
    # a missing frame is an error unless --allow-missing
    first = next(iter(res["results"]))
    del res["results"][first]
    (tmp_path / "partial.json").write_text(json.dumps(res))
    args[1] = str(tmp_path / "partial.json")
    with pytest.raises(ValueError, match=f"results miss 1 of 6 frames of the split, e.g. \\['{first}'\\]"):
        tool.main(args)
    assert tool.main(args + ["--allow-missing", "--range", "radial"]) == 0
    metrics = json.loads(out.read_text())
    assert metrics["protocol"]["range"] == "radial" and metrics["mAP"] < 1.0


def test_cli_reports_bad_input_without_traceback(tiny_root, tmp_path, capsys):
    from udga.engine.cli import run_cli

    bad = tmp_path / "bad.json"
    bad.write_text("{\n  \"results\": oops\n}")
    tool = _load_tool()
    with pytest.raises(SystemExit) as exc:
        run_cli(tool.main, ["--results", str(bad), "--data-root", str(tiny_root), "--split", "val"])
    assert exc.value.code == 2
    assert f"results file {bad}: malformed JSON at line 2 column 14" in capsys.readouterr().err


def test_frame_boxes_from_model_outputs_and_records(tiny_root):
    import torch

    fb = FrameBoxes.from_labels(torch.tensor([[1.0, 2, 0, *CAR, 0.1]], dtype=torch.float16), torch.tensor([1]),
                                torch.tensor([0.7]), ["car", "truck"])
    assert list(fb.names) == ["truck"] and fb.boxes.dtype == np.float64 and fb.scores[0] == pytest.approx(0.7)
    with pytest.raises(ValueError, match="labels must index classes"):
        FrameBoxes.from_labels(np.zeros((1, 7)), [2], [0.5], ["car", "truck"])
    with pytest.raises(ValueError, match="2 names for 1 boxes"):
        FrameBoxes([[0, 0, 0, *CAR, 0]], ["car", "car"])
    with pytest.raises(ValueError, match=r"boxes must be \[M, 7\]"):
        FrameBoxes(np.zeros((2, 6)), ["car", "car"])
    gt, poses, _ = load_ground_truth("nuscenes", str(tiny_root), "v1.0-trainval", "val", class_map={"vehicle.car": "car"})
    assert set(np.concatenate([g.names for g in gt.values()])) == {"car"}  # unmapped categories are dropped
    assert all(p.shape == (4, 4) for p in poses.values())


def test_protocol_rejects_inconsistent_settings():
    with pytest.raises(ValueError, match="dist_th_tp 3.0 must be one of dist_ths"):
        EvalProtocol(dist_th_tp=3.0)
    with pytest.raises(ValueError, match="unknown range 'disc'"):
        EvalProtocol(range="disc")


def test_cli_modes_are_exclusive_and_model_mode_names_a_missing_checkpoint(tmp_path, capsys):
    from udga.engine.cli import run_cli

    tool = _load_tool()
    with pytest.raises(SystemExit):
        tool.main(["--config", "c.yaml"])  # model mode needs --checkpoint too
    assert "needs both a config (CONFIG or --config) and --checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tool.main(["--checkpoint", "p.pt", "eval.range=radial"])  # and a checkpoint needs a config
    assert "needs both a config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tool.main(["--results", "r.json", "--data-root", "d", "eval.range=radial"])
    assert "need model mode" in capsys.readouterr().err
    args = tool.build_parser().parse_args(["--classes", "car,truck", "--range", "radial", "--no-filter-empty-gt"])
    assert tool.protocol_overrides(args) == ["eval.classes=[car,truck]", "eval.range=radial", "eval.filter_empty_gt=false"]
    cfg = ROOT / "configs" / "synthetic" / "lyft2nusc_dg.yaml"
    assert cfg.is_file(), f"config {cfg} is missing"
    with pytest.raises(SystemExit) as exc:
        run_cli(tool.main, ["--config", str(cfg), "--checkpoint", str(tmp_path / "nope.pt")])
    assert exc.value.code == 2 and "nope.pt" in capsys.readouterr().err
