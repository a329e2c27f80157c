"""Preemption and work-dir safety: SIGTERM / SIGUSR1 stop at a step boundary with a resumable checkpoint, one run
per work dir (an OS lock naming its holder, gone with it), and resume past a corrupt latest.pt."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys

import pytest

from test_engine_trainer import assert_resume_equals_the_uninterrupted_run, make_trainer, mse_terms
from udga.engine.checkpoint import load_checkpoint
from udga.engine.run import newest_loadable_checkpoint
from udga.engine.trainer import TrainingInterrupted
from udga.engine.workdir import _HELD, lock_work_dir


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGUSR1"])
def test_preemption_signal_saves_and_the_resumed_run_equals_the_uninterrupted_one(tmp_path, signame):
    signum = getattr(signal, signame)
    calls = {"n": 0}

    def preempted(model, batch):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signum)  # the cluster's notice arrives in the middle of step 3
        return mse_terms(model, batch)

    trainer = make_trainer(tmp_path / "a", loss_fn=preempted, max_iters=6)
    before = signal.getsignal(signum)
    with pytest.raises(TrainingInterrupted) as err:
        trainer.fit()
    assert err.value.signum == signum and signal.getsignal(signum) is before
    ckpt = load_checkpoint(err.value.checkpoint)
    assert ckpt["step"] == 3 and not ckpt["finished"]
    assert_resume_equals_the_uninterrupted_run(tmp_path, ckpt, max_iters=6)


def test_one_run_per_work_dir_and_no_stale_lock_after_kill_9(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from udga.engine.workdir import lock_work_dir; "
                               "lock_work_dir(sys.argv[1]); print('locked', flush=True); time.sleep(60)", str(tmp_path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FileExistsError, match=f"PID {holder.pid}"):
            lock_work_dir(tmp_path)
    finally:
        holder.kill()  # SIGKILL: the kernel drops its lock
        holder.wait()
    try:
        assert lock_work_dir(tmp_path).read_text().strip() == str(os.getpid())
        assert lock_work_dir(tmp_path) == tmp_path.resolve() / ".lock"  # held already: a no-op in this process
    finally:
        _HELD.pop(tmp_path.resolve()).close()


def test_resume_skips_a_truncated_latest_for_the_newest_checkpoint_that_loads(tmp_path, caplog):
    trainer = make_trainer(tmp_path, max_iters=6, checkpoint_interval=2, keep_checkpoints=3)
    trainer.fit()
    latest = tmp_path / "latest.pt"
    data = latest.read_bytes()
    latest.unlink()  # break a possible hard link to the iter copy before truncating
    latest.write_bytes(data[: len(data) // 3])
    with caplog.at_level(logging.WARNING):
        path, ckpt = newest_loadable_checkpoint(tmp_path)
    assert path.name.startswith("iter_") and ckpt["step"] == 6
    assert "latest.pt" in caplog.text
    for p in tmp_path.glob("iter_*.pt"):
        p.write_bytes(b"broken")
    with pytest.raises(Exception, match="latest.pt"):
        newest_loadable_checkpoint(tmp_path)
