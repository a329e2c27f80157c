"""A non-editable install carries what the package reads: the synthetic world's rig files (package data)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# pip's messages when it cannot build here (no network for build dependencies, no setuptools backend)
OFFLINE = ("Could not find a version that satisfies", "No matching distribution", "BackendUnavailable",
           "No module named 'setuptools'", "Failed to establish a new connection")

CHECK = """
import sys
from pathlib import Path
import udga
from udga.data.synthetic.rigs import RIGS_DIR, available_rigs, load_rig
site = Path(sys.argv[1]).resolve()
assert Path(udga.__file__).resolve().is_relative_to(site), udga.__file__
assert RIGS_DIR.resolve().is_relative_to(site), RIGS_DIR
names = available_rigs()
assert {"nusc", "lyft", "waymo", "nusc_pitch"} <= set(names), names
print(" ".join(f"{n}:{len(load_rig(n).cameras)}" for n in names))
"""


def test_a_non_editable_install_loads_the_rigs(tmp_path):
    """``pip install --target`` (offline, the installed setuptools) of a copy of the sources, then every rig
    loads from another folder with only the installed copy on the path (no repository ``configs/``)."""
    if importlib.util.find_spec("setuptools") is None:
        pytest.skip("setuptools is not installed: pip cannot build the package offline (--no-build-isolation)")
    src, site = tmp_path / "src", tmp_path / "site"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "udga", src / "udga", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    env = {**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1", "PIP_NO_INPUT": "1"}
    res = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                          "--no-index", "--no-cache-dir", "--target", str(site), str(src)],
                         capture_output=True, text=True, env=env, timeout=300)
    if res.returncode != 0 and any(m in res.stdout + res.stderr for m in OFFLINE):
        pytest.skip(f"pip cannot build the package offline here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stdout + res.stderr
    assert not (site / "configs").exists()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([sys.executable, "-c", CHECK, str(site)], cwd=tmp_path, capture_output=True, text=True,
                         env={**env, "PYTHONPATH": str(site)}, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "nusc:6" in res.stdout.split()
