"""End to end: scripts/quickstart.sh at the `tiny` preset (2 iterations per run) prints the full
table (DT, Oracle, DG (released recipe), DG (paper text), DG (ours), UDGA 5 % on ours) with finite
numbers after one console line per stage (the tools' output in quickstart.log), a rerun reuses every
stage, and the runs released with `make_results.py ship` give the same DT / Oracle / DG numbers in the
default (shipped-checkpoint) mode, which refuses a corrupted file."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from udga.experiments.quickstart import SCRATCH_STEPS
from udga.results.store import read_results_file

ROOT = Path(__file__).resolve().parents[1]
ROWS = ("Direct Transfer", "Oracle", "DG (released recipe)", "DG (paper text)", "DG (ours)", "UDGA 5%")
RUNS = ("dt", "oracle", "dg_official", "dg", "dg_ours")


def _run(tmp_path: Path, *args: str, work: str = "work", releases: str = "releases") -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHON=sys.executable, PRESET="tiny", DATA=str(tmp_path / "data"), WORK=str(tmp_path / work),
               RELEASES=str(tmp_path / releases), EXTRA="train.max_iters=2 data.batch_size=1 data.num_workers=0",
               OMP_NUM_THREADS="2")
    return subprocess.run(["bash", "scripts/quickstart.sh", "--no-install", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1200)


def _ship(tmp_path: Path, name: str) -> None:
    subprocess.run([sys.executable, "tools/make_results.py", "ship", "--run", str(tmp_path / "work" / name),
                    "--name", f"lyft2nusc_{name}", "--command", "test", "--out", str(tmp_path / "releases")],
                   cwd=ROOT, check=True, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One from-scratch quickstart at the tiny preset (no shipped checkpoints in RELEASES)."""
    tmp_path = tmp_path_factory.mktemp("quickstart")
    return tmp_path, _run(tmp_path)


@pytest.mark.slow
def test_quickstart_tiny_prints_every_row(scratch) -> None:
    tmp_path, proc = scratch  # no shipped checkpoints in RELEASES: it says so and trains from scratch
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "training from scratch" in proc.stderr and "trained from scratch" in proc.stdout  # progress on stderr, the table on stdout
    _assert_a_readable_console(tmp_path / "work", proc)
    table = read_results_file(tmp_path / "work" / "table_lyft2nusc.json")
    by_row = {r["row"]: r for r in table["rows"]}
    assert set(by_row) == set(ROWS)
    for name in ROWS:
        for domain in ("source", "target"):
            for key in ("nds_star", "mAP", "mATE", "mASE", "mAOE"):
                assert math.isfinite(by_row[name][domain][key]), (name, domain, key)
        assert by_row[name]["params"]["trainable"] > 0
        assert by_row[name]["seed"] == 0
    assert math.isfinite(by_row["UDGA 5%"]["source_no_adapters"]["nds_star"])
    # adapters train a fraction of the model; pre-training trains all of it
    assert by_row["UDGA 5%"]["params"]["trainable"] < by_row["DG (released recipe)"]["params"]["trainable"]
    udga = json.loads((tmp_path / "work" / "udga_5pct" / "env.json").read_text())["argv"]  # on the source val's choice
    assert str(tmp_path / "work" / "dg_ours" / "latest.pt") in udga and "model.depth_normalization=focal" in udga
    assert "model.depthnet.geometry_maps=[ground_depth,inverse_focal,plucker]" in udga
    lines = proc.stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Method"))
    for name in ROWS:
        assert any(line.startswith(name) for line in lines[start:]), name
    _assert_own_rig_inference(tmp_path / "work", proc)
    rerun = _run(tmp_path, "--wide")
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert "Target mAP" in rerun.stdout and "adapters removed" in rerun.stdout  # --wide: every column
    assert rerun.stderr.count("reusing") >= 9  # 2 worlds, 5 trainings, the adaptation (and its evaluation), the inference
    assert "trained (python tools/train.py" not in rerun.stderr and "6/6 reusing the inference" in rerun.stderr


def _assert_a_readable_console(work: Path, proc: subprocess.CompletedProcess) -> None:
    """One line per stage on stderr, no per-step line, no repeated or "retired" line; everything in quickstart.log."""
    lines = proc.stderr.splitlines()
    assert len(lines) <= 20, proc.stderr
    assert not [line for line in lines if "step 1/" in line or "retired" in line or "map to no class" in line]
    assert len(set(lines)) == len(lines)
    trained = [line for line in lines if "3/6" in line and "trained (python tools/train.py" in line]
    assert len(trained) == 5 and all(f"train.max_iters={SCRATCH_STEPS}" in line and "target NDS*" in line for line in trained)
    assert any("lyft2nusc_dg_official.yaml loss.overlap_weight=1" in line for line in trained)
    assert any("lyft2nusc_dg_ours.yaml train.max_iters" in line for line in trained)
    log = (work / "quickstart.log").read_text()
    assert "step 2/2" in log and "$ " in log and "tools/adapt.py" in log  # the tools' lines, in the log
    table = proc.stdout.splitlines()
    head = next(line for line in table if line.startswith("Method"))
    assert "Closed Gap [95% CI]" in head and "Target mAP" not in head and len(head) < 120  # the compact table


def _assert_own_rig_inference(work: Path, proc: subprocess.CompletedProcess) -> None:
    """Step 6: tools/infer.py on one converted val scene with the bank of the UDGA 5 % adapter; pictures, video."""
    import cv2

    record = json.loads((work / "infer" / "infer.json").read_text())
    assert record["bank"] == str(work / "bank") and (work / "bank" / "nusc" / "adapter.pt").is_file()
    (root,) = record["roots"].values()
    assert root["models"] == {"nusc": 3}  # the tiny preset's val scene, every frame run by the bank's adapter
    (video,) = sorted((work / "infer" / "nusc" / "videos").glob("*.mp4"))
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    cap.release()
    pictures = sorted((work / "infer" / "nusc" / "pictures").glob("*.png"))
    assert len(pictures) == 6 and all(cv2.imread(str(p)) is not None for p in pictures)  # multi-view + BEV per frame
    own = next(line for line in proc.stdout.splitlines() if line.startswith("your own rig"))
    assert str(work / "infer" / "nusc" / "pictures") in own and str(video) in own
    overview = cv2.imread(str(work / "infer" / "overview.png"))  # the README's picture: views and BEV side by side
    assert str(work / "infer" / "overview.png") in own and overview.shape[0] == 2 * cv2.imread(str(pictures[1])).shape[0]


@pytest.mark.slow
def test_shipped_checkpoints_give_the_same_rows_and_are_verified(scratch) -> None:
    tmp_path, proc = scratch
    assert proc.returncode == 0, proc.stderr[-3000:]
    by_row = {r["row"]: r for r in read_results_file(tmp_path / "work" / "table_lyft2nusc.json")["rows"]}
    for name in RUNS:
        _ship(tmp_path, name)
    shipped = _run(tmp_path, work="work_shipped")
    assert shipped.returncode == 0, shipped.stdout[-3000:] + shipped.stderr[-3000:]
    assert "the shipped lyft2nusc_dg_ours.pt" in shipped.stderr and "trained (python" not in shipped.stderr
    assert "shipped DT / Oracle / DG checkpoints" in shipped.stdout
    again = read_results_file(tmp_path / "work_shipped" / "table_lyft2nusc.json")
    again_rows = {r["row"]: r for r in again["rows"]}
    for name in ROWS[:5]:  # the same weights on the same frames: the same numbers
        assert again_rows[name]["target"] == by_row[name]["target"], name
        assert again_rows[name]["commit"] == by_row[name]["commit"]
    assert math.isfinite(again_rows["UDGA 5%"]["target"]["nds_star"])
    _assert_own_rig_inference(tmp_path / "work_shipped", shipped)
    dt = tmp_path / "releases" / "lyft2nusc_dt.pt"
    data = bytearray(dt.read_bytes())
    data[-100] ^= 0xFF
    dt.write_bytes(bytes(data))
    bad = _run(tmp_path, work="work_bad")
    assert bad.returncode != 0 and "SHA-256" in bad.stderr and "lyft2nusc_dt.pt" in bad.stderr
