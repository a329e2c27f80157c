"""Released checkpoints: only finished runs, the evaluated (EMA) weights, no optimizer state, a
manifest with the SHA-256 that every reader checks, and a run directory rebuilt from the file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from udga.engine.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from udga.results.release import export_release, read_manifest, unpack_release, verify_release
from udga.engine.schema import load_config
from udga.utils.files import sha256_file

ROOT = Path(__file__).resolve().parents[1]


def _run_dir(tmp_path: Path, finished: bool = True, ema: bool = False) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    model = {"w": torch.arange(6.0).reshape(2, 3), "b": torch.ones(2)}
    cfg = load_config(ROOT / "configs/synthetic/lyft2nusc_dg.yaml", ["train.seed=7"])
    from udga.config import config_to_dict

    state = {"model": model, "optimizer": {"state": {0: {"exp_avg": torch.zeros(2, 3)}}}, "step": 12,
             "config": config_to_dict(cfg), "finished": finished,
             "ema": {"module": {k: v + 100 for k, v in model.items()}, "updates": 12, "decay": 0.9} if ema else None}
    save_checkpoint(state, run / "latest.pt")
    (run / "status.json").write_text(json.dumps({"finished": finished, "step": 12}))
    (run / "env.json").write_text(json.dumps({"git_commit": "abc123", "git_dirty": False, "argv": ["tools/train.py", "x.yaml"],
                                              "parameters": {"total": 8, "trainable": 8}}))
    return run


def test_export_verify_unpack_round_trip(tmp_path: Path) -> None:
    run = _run_dir(tmp_path)
    entry = export_release(run, tmp_path / "rel", "task_dg", "python tools/train.py x.yaml")
    path = tmp_path / "rel" / "task_dg.pt"
    assert entry["sha256"] == sha256_file(path) and entry["bytes"] == path.stat().st_size
    assert entry["step"] == 12 and entry["seed"] == 7 and entry["commit"] == "abc123"
    assert read_manifest(tmp_path / "rel")["files"]["task_dg"] == entry
    ckpt = load_checkpoint(path)
    assert set(ckpt) == {"model", "config", "env", "release"}  # no optimizer / RNG state
    torch.testing.assert_close(ckpt["model"]["w"], torch.arange(6.0).reshape(2, 3))
    out = unpack_release(path, tmp_path / "described")
    env = json.loads((out / "env.json").read_text())
    assert env["git_commit"] == "abc123" and env["released_from"]["sha256"] == entry["sha256"]
    assert load_config(out / "config.yaml").train.seed == 7


def test_export_takes_the_ema_weights_and_refuses_unfinished_runs(tmp_path: Path) -> None:
    run = _run_dir(tmp_path, ema=True)
    export_release(run, tmp_path / "rel", "ema", "cmd")
    torch.testing.assert_close(load_checkpoint(tmp_path / "rel" / "ema.pt")["model"]["b"], torch.full((2,), 101.0))
    (run / "status.json").write_text(json.dumps({"finished": False, "step": 3}))
    with pytest.raises(CheckpointError, match="no finished run"):
        export_release(run, tmp_path / "rel", "ema", "cmd")


def test_verify_refuses_changed_and_unlisted_files(tmp_path: Path) -> None:
    export_release(_run_dir(tmp_path), tmp_path / "rel", "task_dt", "cmd")
    path = tmp_path / "rel" / "task_dt.pt"
    assert verify_release(path)["file"] == "task_dt.pt"
    path.write_bytes(b"version https://git-lfs.github.com/spec/v1\noid sha256:00\nsize 5\n")  # an LFS pointer
    with pytest.raises(CheckpointError, match=r"task_dt.pt: SHA-256 .* Git LFS pointer"):
        verify_release(path)
    other = tmp_path / "rel" / "other.pt"
    other.write_bytes(b"x")
    with pytest.raises(FileNotFoundError, match="other.pt is not listed in"):
        unpack_release(other, tmp_path / "d")
    with pytest.raises(FileNotFoundError, match="released checkpoint not found"):
        verify_release(tmp_path / "rel" / "missing.pt")
