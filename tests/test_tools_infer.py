"""tools/infer.py on a rig_log root converted from a tiny synthetic world, with the shipped DG checkpoint:
the lines hold what the evaluation path predicts, the results file reads back, pictures and videos, bad input."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from udga.data.formats.rig_log_write import convert_to_rig_log
from udga.data.synthetic import generate
from udga.engine.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "synthetic" / "lyft2nusc_dg.yaml")
CKPT = str(ROOT / "results" / "synthetic" / "checkpoints" / "lyft2nusc_dg.pt")
OFFSET = 0.25  # rig.yaml's ego_z_offset: the lines are in rig.yaml's ego frame, the records 0.25 m higher
FAST = ["data.num_workers=0", "data.batch_size=2"]


def _tool():
    spec = importlib.util.spec_from_file_location("tools_infer", ROOT / "tools" / "infer.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """A rig_log root ``rl`` (2 logs of 2 frames, labels, ego poses) and a copy ``unposed`` without poses."""
    out = tmp_path_factory.mktemp("infer")
    root = generate(str(out / "s"), ["nusc"], scenes=2, frames=2, seed=0, width=192, height=108, val_scenes=1)["roots"]["nusc"]
    convert_to_rig_log("nuscenes", root, "v1.0-trainval", ["train", "val"], str(out / "rl"), ego_z_offset=OFFSET)
    (out / "unposed").mkdir()
    shutil.copy(out / "rl" / "rig.yaml", out / "unposed" / "rig.yaml")
    rows = [json.loads(line) for line in (out / "rl" / "frames.jsonl").read_text().splitlines()]
    (out / "unposed" / "frames.jsonl").write_text("".join(
        json.dumps({k: v for k, v in r.items() if k != "ego_pose"}) + "\n" for r in rows))
    return out


@pytest.fixture(scope="module")
def inferred(world) -> tuple[Path, object]:
    from udga.deploy.infer import infer

    out = world / "out"
    summary = infer(CONFIG, [str(world / "rl")], out, CKPT, FAST, split="val", pictures=True, video=True,
                    progress=False)
    return out, summary


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_lines_hold_what_the_evaluation_path_predicts(world, inferred):
    """Same frames, same transform: model mode's dataset (build_eval_sets) and predict_dataset."""
    import torch

    from udga.data.dataset import collate
    from udga.engine.build import build_model
    from udga.engine.checkpoint import load_checkpoint
    from udga.engine.distributed import DistContext
    from udga.engine.evaluate import build_eval_sets, load_for_eval, predict_dataset
    from udga.engine.schema import load_config

    out, summary = inferred
    cfg = load_config(CONFIG, [*FAST, "data.target.format=rig_log", f"data.target.root={world / 'rl'}"])
    (es,) = build_eval_sets(cfg, ["target"], "val")
    model = build_model(cfg, torch.device("cpu"), init=False)
    load_for_eval(model, load_checkpoint(CKPT), CKPT, None, False)
    want = predict_dataset(model, es.dataset, collate, DistContext(), cfg.data.classes, cfg.data.batch_size).boxes
    lines = _lines(out / "rl" / "detections.jsonl")
    assert [r["frame"] for r in lines] == [fr.frame_id for fr in es.dataset.frames] and len(lines) == 2
    for r in lines:
        fb = want[r["frame"]]
        got = np.asarray(r["boxes"]).reshape(-1, 7)
        got[:, 2] += OFFSET
        np.testing.assert_allclose(got, fb.boxes, atol=1e-6)
        np.testing.assert_allclose(r["scores"], fb.scores, atol=1e-7)
        assert r["classes"] == list(fb.names) and r["labels"] == [0] * len(got) and r["model"] == "checkpoint"
    assert summary.frames == 2 and summary.boxes == sum(len(r["boxes"]) for r in lines) > 0
    assert summary.models == {"checkpoint": 2} and "2 frames" in summary.line()


def test_results_file_reads_back_in_the_ego_frame(world, inferred):
    from udga.evaluation.results_io import import_results
    from udga.evaluation.runner import load_ground_truth

    out, _ = inferred
    _, poses, _ = load_ground_truth("rig_log", str(world / "rl"), "unused", "val")
    boxes, meta = import_results(out / "rl" / "results_nusc.json", poses)
    lines = {r["frame"]: r for r in _lines(out / "rl" / "detections.jsonl")}
    assert set(boxes) == set(lines) and meta["use_camera"]
    for fid, fb in boxes.items():
        want = np.asarray(lines[fid]["boxes"]).reshape(-1, 7)
        want[:, 2] += OFFSET  # threshold 0: the lines hold every box
        np.testing.assert_allclose(fb.boxes[:, :6], want[:, :6], atol=1e-4)
        np.testing.assert_allclose(np.cos(fb.boxes[:, 6] - want[:, 6]), 1.0, atol=1e-6)


def test_pictures_video_and_the_record(world, inferred):
    out, summary = inferred
    lines = _lines(out / "rl" / "detections.jsonl")
    for r in lines:
        for name in ("multiview", "bev"):
            assert cv2.imread(str(out / "rl" / "pictures" / f"{r['frame']}_{name}.png")) is not None
    (video,) = sorted((out / "rl" / "videos").glob("*.mp4"))
    assert video.stem == lines[0]["log"]
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(lines) and cap.read()[0]
    cap.release()
    record = json.loads((out / "infer.json").read_text())
    assert record["frames"] == 2 and set(map(Path, summary.files)) == {Path(f) for f in record["roots"][str(world / "rl")]["files"]}


def test_cli_threshold_and_a_log_without_poses(world, capsys):
    """The tool's default score threshold filters the lines; logs without poses (and no labels, no splits.yaml:
    every log) write no results file."""
    rc = run_cli(_tool().main, [CONFIG, "--checkpoint", CKPT, "--root", str(world / "unposed"),
                                "--out", str(world / "cli"), "--no-progress", *FAST])
    assert rc == 0
    assert capsys.readouterr().out.startswith("infer: 4 frames,")
    lines = _lines(world / "cli" / "unposed" / "detections.jsonl")
    assert len(lines) == 4 and all(s >= 0.3 for r in lines for s in r["scores"])
    assert not (world / "cli" / "unposed" / "results_nusc.json").exists()


@pytest.mark.parametrize("case", ["checkpoint", "root", "no_checkpoint"])
def test_bad_input_is_one_line_and_exit_2(world, tmp_path, capsys, case):
    args = {"checkpoint": ["--checkpoint", str(tmp_path / "missing.pt"), "--root", str(world / "rl")],
            "root": ["--checkpoint", CKPT, "--root", str(tmp_path / "no_such_root")],
            "no_checkpoint": ["--root", str(world / "rl")]}[case]
    with pytest.raises(SystemExit) as err:
        run_cli(_tool().main, [CONFIG, *args, "--out", str(tmp_path / "o"), "--no-progress"])
    assert err.value.code == 2
    message = capsys.readouterr().err.strip()
    if case != "no_checkpoint":  # argparse's own errors come after its usage lines
        assert len(message.splitlines()) == 1
    message = message.splitlines()[-1]
    assert message.startswith("error:") or ": error: " in message
    assert {"checkpoint": "missing.pt", "root": "no_such_root", "no_checkpoint": "--checkpoint"}[case] in message
