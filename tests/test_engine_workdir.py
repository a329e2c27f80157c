"""Work dirs: default paths, refusing a used folder, overwrite, resume, the environment record."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from udga.engine.workdir import default_work_dir, prepare_work_dir, record_environment
from udga.utils.files import sha256_file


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
