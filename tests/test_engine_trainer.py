"""The training loop on a small real module: resume equals an uninterrupted run, NaN guard,
accumulation, schedules, atomic (folder fsynced) and incompatible checkpoints."""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import stat
import subprocess
import sys
import textwrap
import time

import pytest
import torch
from torch import nn

from udga.engine.checkpoint import (CheckpointError, fsync_folder, keep_copy, load_checkpoint, load_model_state,
                                   save_checkpoint)
from udga.engine.config import OptimConfig, TrainConfig
from udga.engine.distributed import DistContext, resolve_device
from udga.engine.optim import build_optimizer, lr_factor
from udga.engine.runlog import Throughput
from udga.engine.sampler import ResumableSampler
from udga.engine.trainer import NonFiniteLossError, Trainer


class Regression(torch.utils.data.Dataset):
    """y = w.x + noise, 24 frames; the sample index travels along to check the data order."""

    def __init__(self, n: int = 24) -> None:
        g = torch.Generator().manual_seed(1)
        self.x = torch.randn(n, 8, generator=g)
        self.y = self.x @ torch.linspace(-1, 1, 8) + 0.1 * torch.randn(n, generator=g)

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i: int) -> dict:
        return {"x": self.x[i], "y": self.y[i], "index": torch.tensor(i)}


class Net(nn.Module):
    def __init__(self, dropout: float = 0.2) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Linear(8, 16), nn.ReLU(), nn.Dropout(dropout), nn.Linear(16, 1))

    def forward(self, batch: dict) -> torch.Tensor:
        return self.body(batch["x"]).squeeze(-1)


def mse_terms(model: nn.Module, batch: dict) -> dict:
    pred = model(batch)
    return {"loss_mse": ((pred - batch["y"]) ** 2).mean(), "loss_l1": 0.1 * (pred - batch["y"]).abs().mean()}


def make_trainer(work_dir, loss_fn=mse_terms, batch_size=2, dropout=0.2, **train_kw) -> Trainer:
    torch.manual_seed(0)
    tcfg = TrainConfig(work_dir=str(work_dir), epochs=2, log_interval=1, progress="lines", **train_kw)
    ocfg = OptimConfig(lr=1e-2, warmup_iters=3, schedule="cosine")
    return Trainer(Net(dropout), loss_fn, Regression(), None, work_dir, tcfg, ocfg, DistContext(), batch_size=batch_size)


def assert_resume_equals_the_uninterrupted_run(tmp_path, ckpt: dict, max_iters: int) -> None:
    """Resuming ``ckpt`` to ``max_iters`` gives the weights of a run never stopped, to every bit."""
    resumed = make_trainer(tmp_path / "b", max_iters=max_iters)
    resumed.resume_from(ckpt)
    resumed.fit()
    full = make_trainer(tmp_path / "c", max_iters=max_iters)
    full.fit()
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def read_log(work_dir) -> list[dict]:
    return [json.loads(line) for line in (work_dir / "log.jsonl").read_text().splitlines()]


def test_resume_continues_step_count_and_reproduces_the_uninterrupted_run(tmp_path):
    full = make_trainer(tmp_path / "full", checkpoint_interval=100)
    full.fit()
    assert full.state.step == 24  # 2 epochs x 12 batches of 2
    first = make_trainer(tmp_path / "part", checkpoint_interval=5, max_iters=24)
    first.total_iters = 24
    first.fit()
    ckpt = load_checkpoint(tmp_path / "part" / "iter_0000015.pt")  # mid epoch 1
    assert (ckpt["step"], ckpt["epoch"], ckpt["batches_in_epoch"]) == (15, 1, 3)
    resumed = make_trainer(tmp_path / "resumed", checkpoint_interval=100)
    resumed.resume_from(ckpt)
    resumed.fit()
    assert resumed.state.step == 24
    steps = [r["step"] for r in read_log(tmp_path / "resumed")]
    assert steps == list(range(16, 25))
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)  # same data order, same dropout masks
    row = read_log(tmp_path / "full")[0]
    assert {"step", "epoch", "lr", "samples_per_s", "loss", "loss_mse", "loss_l1", "grad_norm"} <= set(row)
    assert load_checkpoint(tmp_path / "full" / "latest.pt")["finished"] is True


def test_gradient_accumulation_matches_the_large_batch(tmp_path):
    big = make_trainer(tmp_path / "big", batch_size=4, dropout=0.0, max_iters=4)
    big.fit()
    acc = make_trainer(tmp_path / "acc", batch_size=2, dropout=0.0, max_iters=4, accumulate_steps=2)
    acc.fit()
    for a, b in zip(big.model.state_dict().values(), acc.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def nan_at(step: int):
    calls = {"n": 0}

    def loss_fn(model, batch):
        calls["n"] += 1
        terms = mse_terms(model, batch)
        if calls["n"] == step:
            terms["loss_l1"] = terms["loss_l1"] * torch.log(torch.tensor(-1.0))  # a real NaN
        return terms
    return loss_fn


def test_nan_guard_names_term_and_step_and_keeps_last_good_checkpoint(tmp_path):
    trainer = make_trainer(tmp_path, loss_fn=nan_at(5), checkpoint_interval=2)
    with pytest.raises(NonFiniteLossError, match=r"loss_l1 = nan at step 5"):
        trainer.fit()
    assert load_checkpoint(tmp_path / "latest.pt")["step"] == 4


def test_nan_policy_skip_skips_one_step(tmp_path):
    trainer = make_trainer(tmp_path, loss_fn=nan_at(5), nan_policy="skip", max_iters=8)
    trainer.fit()
    assert trainer.state.step == 8 and trainer.skipped_steps == 1
    assert all(math.isfinite(p.sum().item()) for p in trainer.model.parameters())


def test_schedules_warmup_cosine_step():
    kw = dict(total=100, warmup_iters=10, warmup_ratio=0.1, min_lr_ratio=0.01, milestones=[0.5, 0.9], gamma=0.1)
    assert lr_factor(0, schedule="cosine", **kw) == pytest.approx(0.1)
    assert lr_factor(5, schedule="cosine", **kw) == pytest.approx(0.55)
    assert lr_factor(10, schedule="cosine", **kw) == pytest.approx(1.0)
    assert lr_factor(55, schedule="cosine", **kw) == pytest.approx(0.01 + 0.99 * 0.5)
    assert lr_factor(100, schedule="cosine", **kw) == pytest.approx(0.01)
    assert [lr_factor(i, schedule="step", **kw) for i in (20, 50, 89, 90)] == pytest.approx([1, 0.1, 0.1, 0.01])
    assert lr_factor(70, schedule="constant", **kw) == 1.0


def test_optimizer_holds_only_trainable_parameters():
    net = Net()
    net.body[0].requires_grad_(False)
    opt = build_optimizer(net, 1e-3, 0.01)
    held = {id(p) for g in opt.param_groups for p in g["params"]}
    assert held == {id(p) for p in net.body[3].parameters()}
    decay = {g["weight_decay"]: len(g["params"]) for g in opt.param_groups}
    assert decay == {0.01: 1, 0.0: 1}  # weight decays, bias does not


def test_sampler_shards_seeds_per_epoch_and_skips():
    a = ResumableSampler(10, 2, num_replicas=2, rank=0, seed=3)
    b = ResumableSampler(10, 2, num_replicas=2, rank=1, seed=3)
    a.set_epoch(0), b.set_epoch(0)
    assert sorted(i for _, i in list(a) + list(b)) == list(range(10))
    e0 = list(a)
    assert {e for e, _ in e0} == {0}
    a.set_epoch(1)
    assert [i for _, i in a] != [i for _, i in e0]
    a.set_epoch(0, skip_batches=1)
    assert list(a) == e0[2:]


def test_incompatible_checkpoint_lists_keys_and_shapes(tmp_path):
    net = Net()
    other = nn.Sequential(nn.Linear(8, 32), nn.ReLU(), nn.Dropout(0.2), nn.Linear(32, 1), nn.Linear(1, 1))
    save_checkpoint({"model": {f"body.{k}": v for k, v in other.state_dict().items()}}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError) as err:
        load_model_state(net, load_checkpoint(tmp_path / "x.pt"), "x.pt")
    text = str(err.value)
    assert "body.0.weight: checkpoint (32, 8) vs model (16, 8)" in text
    assert "not in model: body.4.weight" in text
    with pytest.raises(CheckpointError, match="checkpoint not found: .*missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")


def test_kill_during_checkpoint_write_never_corrupts_latest(tmp_path):
    script = textwrap.dedent(f"""
        import torch, sys
        from udga.engine.checkpoint import save_checkpoint
        i = 0
        while True:
            save_checkpoint({{"model": {{"w": torch.full((1_000_000,), float(i))}}, "step": i}}, r"{tmp_path}/latest.pt")
            i += 1
            print(i, flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    for _ in range(3):
        proc.stdout.readline()
    time.sleep(0.05)
    proc.kill()  # SIGKILL, most likely in the middle of a write
    proc.wait()
    ckpt = load_checkpoint(tmp_path / "latest.pt")
    assert ckpt["model"]["w"][0].item() == ckpt["step"] >= 2
    save_checkpoint({"step": -1}, tmp_path / "latest.pt")  # the next write removes a torn temporary file
    assert [p.name for p in tmp_path.iterdir()] == ["latest.pt"]



def _fsync_spy(monkeypatch, fail_on_folder: int = 0) -> list[tuple[int, bool]]:
    """os.fsync recorded as (inode, is a directory) per call, the real fsync run; with ``fail_on_folder`` an errno,
    a directory's fsync raises it instead (what a filesystem that cannot sync folders answers)."""
    real, calls = os.fsync, []

    def fsync(fd: int) -> None:
        st = os.fstat(fd)
        calls.append((st.st_ino, stat.S_ISDIR(st.st_mode)))
        if fail_on_folder and stat.S_ISDIR(st.st_mode):
            raise OSError(fail_on_folder, os.strerror(fail_on_folder))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return calls


@pytest.mark.skipif(os.name == "nt", reason="Windows cannot open a directory to fsync it")
def test_checkpoint_write_fsyncs_the_file_then_its_folder(tmp_path, monkeypatch):
    calls = _fsync_spy(monkeypatch)
    path = save_checkpoint({"step": 3}, tmp_path / "run" / "latest.pt")
    folder = os.stat(tmp_path / "run").st_ino
    assert calls == [(calls[0][0], False), (folder, True)]  # the temporary file's data, then the rename's folder
    assert calls[0][0] == os.stat(path).st_ino  # the file fsynced is the one renamed into place
    calls.clear()
    copy = keep_copy(path, 3, keep=2)  # the kept copy's rename is synced too
    assert copy.name == "iter_0000003.pt" and calls[-1] == (folder, True)


@pytest.mark.skipif(os.name == "nt", reason="Windows cannot open a directory to fsync it")
@pytest.mark.parametrize("code", [errno.EINVAL, errno.ENOTSUP, errno.EBADF])
def test_a_folder_that_cannot_be_fsynced_is_skipped_quietly(tmp_path, monkeypatch, caplog, code):
    _fsync_spy(monkeypatch, fail_on_folder=code)
    with caplog.at_level(logging.DEBUG):
        save_checkpoint({"step": 5}, tmp_path / "latest.pt")
    assert load_checkpoint(tmp_path / "latest.pt")["step"] == 5
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert [p.name for p in tmp_path.iterdir()] == ["latest.pt"]


@pytest.mark.skipif(os.name == "nt", reason="Windows cannot open a directory to fsync it")
def test_a_folder_fsync_io_error_is_raised(tmp_path, monkeypatch):
    _fsync_spy(monkeypatch, fail_on_folder=errno.EIO)
    with pytest.raises(OSError) as err:
        save_checkpoint({"step": 5}, tmp_path / "latest.pt")
    assert err.value.errno == errno.EIO


@pytest.mark.skipif(os.name == "nt", reason="Windows cannot open a directory to fsync it")
def test_fsync_folder_syncs_a_real_folder_and_names_a_missing_one(tmp_path):
    assert fsync_folder(tmp_path) is True  # this filesystem syncs directories
    with pytest.raises(FileNotFoundError):
        fsync_folder(tmp_path / "missing")


def test_cuda_without_cuda_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(ValueError, match="CUDA is not available"):
        resolve_device("cuda")


def test_ema_weights_are_evaluated_and_checkpointed(tmp_path):
    trainer = make_trainer(tmp_path, max_iters=4, ema_decay=0.5)
    trainer.fit()
    ema, live = trainer.eval_model(), trainer.model
    assert ema is not live
    assert not torch.equal(ema.body[0].weight, live.body[0].weight)
    ckpt = load_checkpoint(tmp_path / "latest.pt")
    assert ckpt["ema"]["updates"] == 4
    torch.testing.assert_close(ckpt["ema"]["module"]["body.0.weight"], ema.body[0].weight)


def test_benchmark_markdown_has_machine_and_rows():
    from udga.benchmarks.training import benchmark_markdown, machine_description

    text = benchmark_markdown([("train cpu_small", "samples_per_s", 1.23456)], machine_description(), "bench")
    assert text.startswith("## bench") and "cores" in text and "| train cpu_small | samples_per_s | 1.235 |" in text


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("amp", ["bf16", "fp16"])
def test_amp_on_cuda_trains_and_resumes_the_scaler(tmp_path, amp):
    torch.manual_seed(0)
    ctx = DistContext(device=torch.device("cuda:0"))
    tcfg = TrainConfig(work_dir=str(tmp_path), max_iters=6, amp=amp, progress="lines", checkpoint_interval=3)
    trainer = Trainer(Net(0.0).cuda(), mse_terms, Regression(), None, tmp_path, tcfg, OptimConfig(lr=1e-2, warmup_iters=0),
                      ctx, batch_size=4)
    assert trainer.amp_dtype is (torch.bfloat16 if amp == "bf16" else torch.float16)
    trainer.fit()
    rows = read_log(tmp_path)
    assert rows[-1]["loss"] < rows[0]["loss"] and all(math.isfinite(r["loss"]) for r in rows)
    ckpt = load_checkpoint(tmp_path / "latest.pt")
    assert ckpt["scaler"] == trainer.scaler.state_dict() or amp == "bf16"


def test_amp_fp16_request_on_cpu_is_ignored_with_a_warning(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="udga.engine.trainer"):
        trainer = make_trainer(tmp_path, max_iters=1, amp="fp16")
    assert trainer.amp_dtype is None
    assert "train.amp=fp16 ignored" in caplog.text


def test_amp_bf16_on_cpu_runs_the_step_under_bf16_autocast_close_to_fp32(tmp_path):
    seen = []

    def recording(model, batch):
        pred = model(batch)
        seen.append(pred.dtype)  # nn.Linear under CPU autocast gives bf16
        return {"loss_mse": ((pred.float() - batch["y"]) ** 2).mean()}

    runs = {}
    for amp in ("off", "bf16"):
        seen.clear()
        trainer = make_trainer(tmp_path / amp, loss_fn=recording, max_iters=24, amp=amp, dropout=0.0)
        assert trainer.amp_dtype is (torch.bfloat16 if amp == "bf16" else None) and not trainer.scaler.is_enabled()
        trainer.fit()
        assert set(seen) == {torch.bfloat16 if amp == "bf16" else torch.float32} and len(seen) == 24
        assert all(p.dtype is torch.float32 for p in trainer.model.parameters())  # master weights stay fp32
        runs[amp] = [r["loss"] for r in read_log(tmp_path / amp)]
    assert all(math.isfinite(v) for v in runs["bf16"])
    assert runs["bf16"] != runs["off"]  # autocast changed the arithmetic ...
    torch.testing.assert_close(torch.tensor(runs["bf16"]), torch.tensor(runs["off"]), rtol=0.05, atol=0.02)  # ... a little


def test_sigint_stops_at_the_step_boundary_with_a_consistent_checkpoint(tmp_path):
    import os
    import signal

    from udga.engine.trainer import TrainingInterrupted

    calls = {"n": 0}

    def interrupting(model, batch):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signal.SIGINT)  # arrives in the middle of step 3
        return mse_terms(model, batch)

    trainer = make_trainer(tmp_path / "a", loss_fn=interrupting, max_iters=6)
    before = signal.getsignal(signal.SIGINT)  # default_int_handler, or SIG_IGN in a background job
    with pytest.raises(TrainingInterrupted) as err:
        trainer.fit()
    ckpt = load_checkpoint(err.value.checkpoint)
    assert ckpt["step"] == 3 and ckpt["batches_in_epoch"] == 3 and not ckpt["finished"]
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored
    assert_resume_equals_the_uninterrupted_run(tmp_path, ckpt, max_iters=6)


class NoisyRegression(Regression):
    """Random augmentation from all three RNGs, as datasets do."""

    def __getitem__(self, i: int) -> dict:
        import random

        import numpy as np

        item = super().__getitem__(i)
        noise = torch.randn(8) * 0.1 + float(np.random.rand()) * 0.01 + random.random() * 0.01
        return {**item, "x": item["x"] + noise}


def test_augmentation_is_the_same_after_resume_whatever_the_worker_count(tmp_path):
    def trainer(name, workers, **kw):
        torch.manual_seed(0)
        tcfg = TrainConfig(work_dir=str(tmp_path / name), epochs=2, log_interval=1, progress="lines", **kw)
        return Trainer(Net(0.0), mse_terms, NoisyRegression(), None, tmp_path / name, tcfg,
                       OptimConfig(lr=1e-2, warmup_iters=3), DistContext(), batch_size=4, num_workers=workers)

    full = trainer("full", 0)
    full.fit()
    part = trainer("part", 2, checkpoint_interval=4)
    part.fit()
    resumed = trainer("resumed", 2)
    resumed.resume_from(load_checkpoint(tmp_path / "part" / "iter_0000008.pt"))  # mid epoch 1 (6 steps/epoch)
    resumed.fit()
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)


def test_progress_bar_shows_loss_and_eta(tmp_path, monkeypatch):
    import io

    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)  # the bar writes to stderr (a TTY in a terminal)
    torch.manual_seed(0)
    tcfg = TrainConfig(work_dir=str(tmp_path), max_iters=6, log_interval=2, progress="bar")
    Trainer(Net(), mse_terms, Regression(), None, tmp_path, tcfg, OptimConfig(lr=1e-2, warmup_iters=0),
            DistContext(), batch_size=2).fit()
    last = err.getvalue().replace("\r", "\n").strip().splitlines()[-1]
    assert "train" in last and "6/6" in last and "loss=" in last, last
    loss = float(last.split("loss=")[1].split()[0].rstrip(",]"))
    assert loss == pytest.approx(read_log(tmp_path)[-1]["loss"], abs=1e-4)
    assert "<" in last and "00:00" in last.split("<")[1], last  # elapsed<remaining (the ETA)
    assert [r["step"] for r in read_log(tmp_path)] == [2, 4, 6]


def test_lr_scale_multiplies_the_optimizer_lr_only(tmp_path):
    torch.manual_seed(0)
    tcfg = TrainConfig(work_dir=str(tmp_path), max_iters=2, log_interval=1, progress="lines")
    ocfg = OptimConfig(lr=1e-2, warmup_iters=0, schedule="constant")
    trainer = Trainer(Net(), mse_terms, Regression(), None, tmp_path, tcfg, ocfg, DistContext(), batch_size=2,
                      lr_scale=3.0)
    assert trainer.lr_effective == pytest.approx(3e-2) and ocfg.lr == 1e-2
    trainer.fit()
    assert [r["lr"] for r in read_log(tmp_path)] == pytest.approx([3e-2, 3e-2])


def _two_terms(model: nn.Module, batch: dict) -> dict:
    pred = model(batch)
    return {"loss_mse": ((pred - batch["y"]) ** 2).mean(), "loss_depth": 3.0 * pred.abs().mean(),
            "depth_entropy_frac": torch.tensor(0.95)}


def test_grad_shares_split_the_module_gradient_by_term(tmp_path):
    from udga.engine.losses import grad_shares

    torch.manual_seed(0)
    net = Net(0.0)
    batch = Regression()[0] | {"x": Regression().x[:4], "y": Regression().y[:4]}
    terms = {k: v for k, v in _two_terms(net, batch).items() if k.startswith("loss")}
    out = grad_shares(terms, net.body[0])
    norms = {}
    for key, name in (("det", "loss_mse"), ("d", "loss_depth")):
        g = torch.autograd.grad(terms[name], list(net.body[0].parameters()), retain_graph=True)
        norms[key] = math.sqrt(sum(float((x ** 2).sum()) for x in g))
    assert out["grad_norm_det"] == pytest.approx(norms["det"], rel=1e-5) and out["grad_norm_d"] == pytest.approx(norms["d"], rel=1e-5)
    assert out["grad_share_det"] == pytest.approx(norms["det"] / (norms["det"] + norms["d"]), rel=1e-5)
    assert out["grad_share_det"] + out["grad_share_d"] == pytest.approx(1.0)
    trainer = make_trainer(tmp_path / "run", loss_fn=_two_terms, grad_share_module="body.0", max_iters=4)
    trainer.fit()
    rows = [r for r in read_log(tmp_path / "run") if "eval" not in r]
    assert all({"grad_share_det", "grad_share_d", "grad_norm_det"} <= set(r) for r in rows)
    # the extra backward passes leave the update alone: the same run without them ends with the same weights
    a = make_trainer(tmp_path / "with", loss_fn=_two_terms, grad_share_module="body.0", max_iters=3, dropout=0.0)
    b = make_trainer(tmp_path / "without", loss_fn=_two_terms, grad_share_module="", max_iters=3, dropout=0.0)
    a.fit(), b.fit()
    for x, y in zip(a.model.parameters(), b.model.parameters()):
        assert torch.equal(x, y)


@pytest.mark.parametrize("entropy, warned", [(0.95, True), (0.5, False)])
def test_depth_collapse_warns_at_the_epoch_end(tmp_path, caplog, entropy, warned):
    def terms(model, batch):
        return {**mse_terms(model, batch), "depth_entropy_frac": torch.tensor(entropy)}

    with caplog.at_level("WARNING"):
        make_trainer(tmp_path, loss_fn=terms, max_iters=13, grad_share_module="").fit()  # one epoch is 12 steps
    assert ("depth collapse: in epoch 0" in caplog.text) == warned


class FakeClock:
    """A clock the data and the loss advance by known amounts (seconds)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_samples_per_s_is_the_logging_window_with_its_data_waits(tmp_path):
    clock = FakeClock()

    class SlowData(Regression):
        def __getitem__(self, i: int) -> dict:
            clock.now += 0.25  # each sample costs 0.25 s to load (num_workers=0: in this process)
            return super().__getitem__(i)

    def slow_loss(model: nn.Module, batch: dict) -> dict:
        clock.now += 0.5  # each step's compute
        return mse_terms(model, batch)

    torch.manual_seed(0)
    tcfg = TrainConfig(work_dir=str(tmp_path), max_iters=6, log_interval=3, progress="lines", checkpoint_interval=100)
    trainer = Trainer(Net(), slow_loss, SlowData(), None, tmp_path, tcfg, OptimConfig(warmup_iters=1), DistContext(),
                      batch_size=2)
    trainer.throughput = Throughput(clock=clock)
    trainer.fit()
    rows = [r for r in read_log(tmp_path) if "samples_per_s" in r]
    assert [r["step"] for r in rows] == [3, 6]
    # a window of 3 steps: 3 x 0.5 s compute + the 2 batch fetches after its first step (2 x 2 x 0.25 s) = 2.5 s
    # for 6 samples; one step alone would read 2 / 0.5 = 4 samples/s
    assert [r["samples_per_s"] for r in rows] == pytest.approx([6 / 2.5, 6 / 2.5])
