"""The quickstart's install line (scripts/quickstart.sh step 1) in a fresh venv: one line on success, no pip
output and no error text (pip's own lines go to the install log), and pip's output on the console when it fails."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _install(python: Path, log_dir: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHON=str(python), PIP_NO_INDEX="1", QUICKSTART_INSTALL_LOG=str(log_dir / "install.log"))
    return subprocess.run(["bash", "scripts/quickstart.sh", "--install-only"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_install_line_in_a_fresh_venv_prints_one_line_and_no_error(tmp_path: Path) -> None:
    # a fresh venv that sees this interpreter's packages (the tests run offline: torch & co. cannot be downloaded)
    # (its own old setuptools removed, so that this interpreter's builds offline: the --no-build-isolation branch)
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(tmp_path / "venv")
    python = tmp_path / "venv" / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "uninstall", "-y", "-q", "setuptools"], capture_output=True, check=True)
    proc = _install(python, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout == ""  # the console's lines go to stderr (stdout: the table alone)
    (line,) = proc.stderr.splitlines()
    assert line.startswith("[quickstart] 1/6 installing udga into") and str(tmp_path / "install.log") in line
    assert "error" not in proc.stderr.lower()
    assert "Successfully installed udga" in (tmp_path / "install.log").read_text()
    where = subprocess.run([str(python), "-c", "import udga, sys; print(udga.__file__, sys.prefix)"], cwd=tmp_path,
                           capture_output=True, text=True, check=True).stdout.split()
    assert Path(where[0]).is_relative_to(ROOT) and Path(where[1]) == tmp_path / "venv"  # the editable install, in the venv


def test_install_failure_prints_pip_output(tmp_path: Path) -> None:
    fake = tmp_path / "python"  # an interpreter whose pip always fails
    fake.write_text(f"#!/bin/sh\nif [ \"$2\" = pip ]; then echo 'ERROR: no pip here' >&2; exit 1; fi\nexec {sys.executable} \"$@\"\n")
    fake.chmod(0o755)
    proc = _install(fake, tmp_path)
    assert proc.returncode != 0
    assert "failed both ways" in proc.stderr and proc.stderr.count("ERROR: no pip here") == 2
