"""What git tracks: no generated data or runs, and no large file unless it is a shipped checkpoint of the manifest."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_BYTES = 10 * 1024 * 1024
MANIFEST = ROOT / "results/synthetic/checkpoints/manifest.json"


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [p for p in out.decode().split("\0") if p]


def test_no_generated_data_or_runs_are_tracked():
    bad = [p for p in _tracked() if p.startswith(("data/", "work_dirs/"))]
    assert not bad, f"{len(bad)} tracked files under data/ or work_dirs/ (generated; .gitignore them), e.g. {bad[:3]}"


def test_large_tracked_files_are_shipped_checkpoints():
    shipped = {f"results/synthetic/checkpoints/{f['file']}" for f in json.loads(MANIFEST.read_text())["files"].values()}
    big = [p for p in _tracked() if (ROOT / p).is_file() and (ROOT / p).stat().st_size > MAX_BYTES and p not in shipped]
    assert not big, f"tracked files over {MAX_BYTES >> 20} MB that are not shipped checkpoints: {big}"
