"""Work dirs: default paths, refusing a used folder, overwrite, resume, the environment record."""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from udga.engine import workdir
from udga.engine.workdir import default_work_dir, lock_work_dir, pid_alive, prepare_work_dir, record_environment
from udga.utils.files import sha256_file

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def test_default_work_dir_keeps_the_configs_subfolder():
    assert default_work_dir("configs/lyft2nusc_dg.yaml") == Path("work_dirs/lyft2nusc_dg")
    assert default_work_dir("configs/synthetic/lyft2nusc_dg.yaml") == Path("work_dirs/synthetic/lyft2nusc_dg")
    assert default_work_dir("/elsewhere/my_run.yaml") == Path("work_dirs/my_run")


def test_used_work_dir_is_refused_unless_resume_or_overwrite(tmp_path):
    work = prepare_work_dir(tmp_path / "run", resume=False, overwrite=False)  # fresh: made
    assert work.is_dir()
    (work / "latest.pt").write_bytes(b"x")
    (work / "iter_0000002.pt").write_bytes(b"x")
    (work / "status.json").write_text(json.dumps({"step": 7, "finished": True}))
    (work / "tb").mkdir()
    with pytest.raises(FileExistsError, match=r"already holds a finished run \(step 7\).*--resume.*train.overwrite=true"):
        prepare_work_dir(work, resume=False, overwrite=False)
    assert prepare_work_dir(work, resume=True, overwrite=False) == work
    prepare_work_dir(work, resume=False, overwrite=True)
    assert not any(work.iterdir())  # the old run's artefacts are gone
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        prepare_work_dir(work, resume=True, overwrite=False)


def test_environment_record_names_commit_versions_and_split_files(tmp_path):
    split = tmp_path / "few.json"
    split.write_text('["a", "b"]')
    path = record_environment(tmp_path / "run", ["tools/train.py", "c.yaml"], world_size=2, split_files={"few": str(split)},
                              extra={"parameters": {"total": 10, "trainable": 2}})
    env = json.loads(path.read_text())
    assert env["world_size"] == 2 and env["argv"] == ["tools/train.py", "c.yaml"] and "torch" in env["packages"]
    assert env["git_commit"] is None or len(env["git_commit"]) == 40
    assert env["splits"]["few"]["sha256"] == sha256_file(split) and (tmp_path / "run/splits/few.json").is_file()
    assert env["parameters"]["trainable"] == 2


def _hold_lock(work: Path) -> subprocess.Popen:
    """A process that holds ``work``'s lock until killed (it prints ``locked`` once it does)."""
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from udga.engine.workdir import lock_work_dir; "
                               "lock_work_dir(sys.argv[1]); print('locked', flush=True); time.sleep(120)", str(work)],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)
    assert holder.stdout.readline().strip() == "locked"
    return holder


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.mark.parametrize("code", [errno.ENOLCK, errno.ENOSYS, errno.EOPNOTSUPP, errno.EINVAL])
def test_a_filesystem_that_cannot_lock_warns_once_and_goes_on(tmp_path, monkeypatch, caplog, code):
    def flock(fd: int, op: int) -> None:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(fcntl, "flock", flock)
    monkeypatch.setattr(workdir, "_NO_LOCK_WARNED", set())
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / ".lock").write_text(f"{_dead_pid()}\n")  # a stale lock file of a dead run
    with caplog.at_level(logging.WARNING, logger="udga.engine.workdir"):
        assert lock_work_dir(tmp_path / "a") == (tmp_path / "a").resolve() / ".lock"
        lock_work_dir(tmp_path / "b")  # same filesystem: no second warning
    warnings = [r.getMessage() for r in caplog.records if "cannot lock" in r.getMessage()]
    assert len(warnings) == 1 and os.strerror(code) in warnings[0]
    assert (tmp_path / "a").resolve() not in workdir._HELD


@pytest.mark.parametrize("code", [errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES])
def test_held_errnos_refuse_and_name_no_dead_pid(tmp_path, monkeypatch, code):
    def flock(fd: int, op: int) -> None:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(fcntl, "flock", flock)
    dead = _dead_pid()
    (tmp_path / ".lock").write_text(f"{dead}\n")
    with pytest.raises(FileExistsError, match="in use by another run;") as err:
        lock_work_dir(tmp_path)
    assert str(dead) not in str(err.value)
    (tmp_path / ".lock").write_text(f"{os.getpid()}\n")  # a live process is named
    with pytest.raises(FileExistsError, match=rf"in use by another run \(PID {os.getpid()}\)"):
        lock_work_dir(tmp_path)


def test_pid_alive():
    assert pid_alive(os.getpid()) and not pid_alive(_dead_pid()) and not pid_alive(0)


def test_a_second_train_on_the_same_work_dir_is_refused_by_the_tool(tmp_path):
    work = tmp_path / "run"
    holder = _hold_lock(work)
    try:
        proc = subprocess.run([sys.executable, str(ROOT / "tools/train.py"), str(ROOT / "configs/synthetic/lyft2nusc_dg.yaml"),
                               f"train.work_dir={work}", "train.max_iters=1"], cwd=ROOT, env=ENV, capture_output=True,
                              text=True, timeout=120)
    finally:
        holder.kill()
        holder.wait()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"in use by another run (PID {holder.pid})" in proc.stderr
    assert not (work / "config.yaml").exists()  # refused before it wrote anything
