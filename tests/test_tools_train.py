"""tools/train.py, tools/adapt.py and model-mode evaluation end to end on the tiny synthetic world (CPU)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
SMALL = ["data.input_size=[64,128]", "data.batch_size=1", "data.num_workers=0",
         "model.bev_range=25.6", "model.context_channels=16", "optim.warmup_iters=2", "train.log_interval=1"]
LOSS_TERMS = {"loss_heatmap", "loss_bbox", "loss_depth", "loss_ov", "loss_p"}


def run_tool(tool: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / tool), *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(f"{tool} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


def derive(run_config: Path, out: Path, changes: dict) -> Path:
    """Write ``out``: the shipped ``run_config`` with ``changes`` merged in. Inheritance is one level deep, so the
    derived file names the run config's bases (made absolute) and repeats its own keys; it cannot name the run config."""
    def merge(dst: dict, src: dict) -> dict:
        for key, value in src.items():
            dst[key] = merge(dict(dst.get(key) or {}), value) if isinstance(value, dict) else value
        return dst

    tree = yaml.safe_load(run_config.read_text(encoding="utf-8"))
    bases = tree.pop("base")
    tree = {"base": [str(run_config.parent / b) for b in ([bases] if isinstance(bases, str) else bases)], **merge(tree, changes)}
    out.write_text(yaml.safe_dump(tree, sort_keys=False), encoding="utf-8")
    return out


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("syn")
    from udga.data.synthetic import generate

    generate(str(out), ["lyft", "nusc"], scenes=2, frames=3, seed=0, width=192, height=108)  # tiny preset: 1 train + 1 val scene of 3 frames
    data = {"source": {"format": "nuscenes", "root": f"{out}/lyft", "version": "v1.0-trainval", "train_split": "train",
                       "val_split": "val"},
            "target": {"format": "nuscenes", "root": f"{out}/nusc", "version": "v1.0-trainval", "train_split": "train",
                       "val_split": "val"}}
    derive(ROOT / "configs/synthetic/lyft2nusc_dg.yaml", out / "dg.yaml", {"data": data, "loss": {"depth_weight": 3.0}})
    derive(ROOT / "configs/synthetic/lyft2nusc_udga.yaml", out / "udga.yaml", {"data": data})
    return out


@pytest.fixture(scope="module")
def base_run(world) -> Path:
    work = world / "dg_run"
    run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={work}", "train.max_iters=10",
             "train.checkpoint_interval=4", "train.keep_checkpoints=2", "train.tb_image_interval=5")
    return work


def test_train_writes_every_artefact(base_run):
    for name in ("config.yaml", "env.json", "log.jsonl", "metrics.json", "metrics_source.json",
                 "metrics_target.json", "latest.pt", "status.json"):
        assert (base_run / name).is_file(), name
    assert sorted(p.name for p in base_run.glob("iter_*.pt")) == ["iter_0000008.pt", "iter_0000010.pt"]
    all_rows = [json.loads(line) for line in (base_run / "log.jsonl").read_text().splitlines()]
    rows = [r for r in all_rows if "eval" not in r]
    evals = [r for r in all_rows if "eval" in r]
    assert [r["step"] for r in rows] == list(range(1, 11))
    assert evals and evals[-1]["step"] == 10  # the final evaluation, with the depth metrics per domain
    for domain in ("source", "target"):
        assert {"nds_star", "mAP", "depth_abs_rel", "depth_rmse", "depth_delta1", "depth_entropy"} <= set(evals[-1]["eval"][domain])
    for row in rows:
        assert {"step", "epoch", "lr", "samples_per_s", "loss"} | LOSS_TERMS <= set(row), set(row)
    assert rows[-1]["epoch"] == 3  # 3 training frames per epoch at batch 1
    env = json.loads((base_run / "env.json").read_text())
    assert env["packages"]["torch"] == torch.__version__.split("+")[0] or env["packages"]["torch"]
    assert "git_commit" in env and env["world_size"] == 1
    metrics = json.loads((base_run / "metrics.json").read_text())
    assert metrics["step"] == 10 and {"source", "target"} <= set(metrics)
    ckpt = torch.load(base_run / "latest.pt", weights_only=True)
    assert {"model", "optimizer", "scheduler", "scaler", "step", "epoch", "rng", "config"} <= set(ckpt)
    assert ckpt["step"] == 10 and ckpt["finished"] and ckpt["config"]["train"]["max_iters"] == 10
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(base_run / "tb"))
    acc.Reload()
    assert {"train/loss_ov", "train/loss_p", "train/loss_depth", "eval_target/nds_star"} <= set(acc.Tags()["scalars"])
    assert any(t.startswith("vis/") for t in acc.Tags()["images"])


def test_finished_work_dir_is_refused(base_run, world):
    proc = run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={base_run}", check=False)
    assert proc.returncode == 2 and "already holds a finished run (step 10)" in proc.stderr


NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")


@NO_CUDA
def test_device_cuda_without_cuda_is_refused(world, tmp_path):
    proc = run_tool("train.py", str(world / "dg.yaml"), "--device", "cuda", f"train.work_dir={tmp_path}", check=False)
    assert proc.returncode == 2 and "CUDA is not available" in proc.stderr


def _wait_for_step(log: Path, step: int, proc: subprocess.Popen, timeout: float = 240) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if log.is_file() and any(json.loads(r)["step"] >= step for r in log.read_text().splitlines() if r.strip()):
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended early: {proc.stderr.read()[-2000:]}")
        time.sleep(0.2)
    raise AssertionError("timed out waiting for the run")


@pytest.mark.slow
def test_kill9_then_resume_continues_the_step_count(world, tmp_path):
    work = tmp_path / "run"
    args = [str(world / "dg.yaml"), *SMALL, f"train.work_dir={work}", "train.max_iters=9",
            "train.checkpoint_interval=3", "train.eval_domains=[]"]
    proc = subprocess.Popen([sys.executable, str(ROOT / "tools/train.py"), *args], cwd=ROOT, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for_step(work / "log.jsonl", 5, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = max(json.loads(r)["step"] for r in (work / "log.jsonl").read_text().splitlines())
    saved = torch.load(work / "latest.pt", weights_only=True)["step"]
    assert saved >= 3 and done - saved <= 3  # lost at most one checkpoint interval
    run_tool("train.py", *args, "--resume")
    steps = [json.loads(r)["step"] for r in (work / "log.jsonl").read_text().splitlines()]
    assert steps[done:] == list(range(saved + 1, 10))  # the resumed run continues the count
    assert torch.load(work / "latest.pt", weights_only=True)["finished"]


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_and_exits_cleanly(world, tmp_path):
    work = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(ROOT / "tools/train.py"), str(world / "dg.yaml"), *SMALL,
                             f"train.work_dir={work}", "train.max_iters=50", "train.checkpoint_interval=100",
                             "train.eval_domains=[]"], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    _wait_for_step(work / "log.jsonl", 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "checkpoint saved" in err
    ckpt = torch.load(work / "latest.pt", weights_only=True)
    assert ckpt["step"] >= 2 and not ckpt["finished"]


@pytest.mark.slow
def test_multirun_sweeps_a_2x2_grid_and_writes_one_source_val_table(world, tmp_path):
    work = tmp_path / "sweep"
    proc = run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={work}", "train.max_iters=2",
                    "train.eval_domains=[source]", "eval.bootstrap_draws=0", "-m", "loss.overlap_weight=1,5", "optim.lr=1e-3,2e-3")
    points = ["loss.overlap_weight=1_optim.lr=0.001", "loss.overlap_weight=1_optim.lr=0.002",
              "loss.overlap_weight=5_optim.lr=0.001", "loss.overlap_weight=5_optim.lr=0.002"]
    assert sorted(p.name for p in work.iterdir() if p.is_dir()) == points
    for name in points:  # each point trained with its own values
        cfg = yaml.safe_load((work / name / "config.yaml").read_text())
        assert (cfg["loss"]["overlap_weight"], cfg["optim"]["lr"]) == (float(name[20]), float(name.split("=")[-1]))
        assert json.loads((work / name / "status.json").read_text())["step"] == 2
    table = json.loads((work / "sweep.json").read_text())
    assert table["kind"] == "selection" and len(table["rows"]) == 4
    assert [r["row"] for r in table["rows"]] == [p.replace("_optim", " optim") for p in points]
    for row in table["rows"]:
        assert "target" not in row and 0.0 <= row["source"]["nds_star"] <= 1.0
        metrics = json.loads((Path(row["work_dir"]) / "metrics_source.json").read_text())
        assert row["source"]["nds_star"] == pytest.approx(metrics["nds_star"])
    assert "loss.overlap_weight=5 optim.lr=0.002" in proc.stdout and "Source NDS*" in proc.stdout
    assert "Source NDS*" in (work / "sweep.md").read_text()


def test_a_sweep_without_multirun_and_a_sweep_without_source_eval_are_refused(world, tmp_path):
    proc = run_tool("train.py", str(world / "dg.yaml"), f"train.work_dir={tmp_path / 'a'}", "optim.lr=1e-3,2e-3",
                    check=False)
    assert proc.returncode == 2 and "-m" in proc.stderr and "optim.lr=1e-3,2e-3" in proc.stderr
    proc = run_tool("train.py", str(world / "dg.yaml"), f"train.work_dir={tmp_path / 'b'}", "train.eval_domains=[target]",
                    "-m", "optim.lr=1e-3,2e-3", check=False)
    assert proc.returncode == 2 and "source val" in proc.stderr and not (tmp_path / "b").exists()


def test_torchrun_gloo_ddp_runs_and_its_checkpoint_loads(world, tmp_path):
    work = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29731",
           str(ROOT / "tools/train.py"), str(world / "dg.yaml"), *SMALL, f"train.work_dir={work}",
           "train.max_iters=2", "train.eval_domains=[target]", "train.device=cpu"]
    proc = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(work / "latest.pt", weights_only=True)
    assert ckpt["world_size"] == 2 and ckpt["step"] == 2
    assert json.loads((work / "metrics_target.json").read_text())["num_frames"] == 3  # gathered from both ranks
    rows = [json.loads(r) for r in (work / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "eval" not in r] == [1, 2] and len(rows) == 3  # rank 0 alone logs (+ its eval row)
    from udga.engine.checkpoint import load_model_state
    from udga.engine.build import build_model
    from udga.engine.schema import config_from_dict

    cfg = config_from_dict(ckpt["config"])
    load_model_state(build_model(cfg, torch.device("cpu"), init=False), ckpt, "latest.pt")


@pytest.fixture(scope="module")
def adapt_run(world, base_run) -> Path:
    """A 2-step LEDA adaptation of ``base_run`` on the 5pct target split (its work dir)."""
    before = hashlib.sha256((base_run / "latest.pt").read_bytes()).hexdigest()
    run_tool("adapt.py", "--config", str(world / "udga.yaml"), "--split", "5pct", "--base", str(base_run / "latest.pt"),
             *SMALL, f"train.work_dir={world / 'ad_5pct'}", "train.max_iters=2", "train.eval_domains=[]")
    assert hashlib.sha256((base_run / "latest.pt").read_bytes()).hexdigest() == before
    return world / "ad_5pct"


def test_adapt_writes_adapter_only_checkpoint_and_keeps_the_base(world, base_run, adapt_run, tmp_path):
    base = base_run / "latest.pt"
    before = hashlib.sha256(base.read_bytes()).hexdigest()
    work = adapt_run
    adapter = torch.load(work / "adapter.pt", weights_only=True)
    assert adapter["format"].startswith("udga-adapters") and adapter["base_sha256"] == before
    assert "model" not in adapter and all("adapter" in k or "ssf" in k for k in adapter["tensors"])
    assert hashlib.sha256(base.read_bytes()).hexdigest() == before
    env = json.loads((work / "env.json").read_text())
    assert env["splits"] and env["few_label_split"] == "5pct"  # the split is --split, recorded here, not in config.yaml
    assert [p.name for p in (work / "splits").glob("*.json")] == ["few_label_5pct_frame_seed0.json"]
    assert "few_label" in yaml.safe_load((work / "config.yaml").read_text())["data"]
    assert "fraction" not in (work / "config.yaml").read_text()
    from udga.engine.evaluate import evaluate_checkpoint

    small = [*SMALL, f"train.init_checkpoint={base}"]
    frozen = evaluate_checkpoint(str(world / "udga.yaml"), str(work / "adapter.pt"), small, domains=["source"],
                                 out_dir=str(tmp_path / "e1"), no_adapters=True)["source"]
    dg = evaluate_checkpoint(str(world / "dg.yaml"), str(base), SMALL, domains=["source"], out_dir=str(tmp_path / "e2"))
    assert frozen["nds_star"] == dg["source"]["nds_star"] and frozen["num_pred"] == dg["source"]["num_pred"]
    adapted = evaluate_checkpoint(str(world / "udga.yaml"), str(work / "latest.pt"), SMALL, domains=["source"],
                                  out_dir=str(tmp_path / "e3"))["source"]  # base found in the run's config
    assert adapted["adapters"] and adapted["base"] == str(base)
    missing = run_tool("adapt.py", "--config", str(world / "udga.yaml"), "--split", "5pct", "--base",
                       str(tmp_path / "nope.pt"), f"train.work_dir={tmp_path / 'ad2'}", check=False)
    assert missing.returncode == 2 and "nope.pt" in missing.stderr and "tools/train.py" in missing.stderr


def test_eval_tool_model_mode_writes_metrics_json(world, base_run, tmp_path):
    proc = run_tool("eval.py", "--config", str(world / "dg.yaml"), "--checkpoint", str(base_run / "latest.pt"),
                    "--domains", "target", "--out-dir", str(tmp_path), *SMALL)
    summary = json.loads((tmp_path / "metrics.json").read_text())
    assert summary["split"] == "val" and summary["adapters"] is False and set(summary) & {"source"} == set()
    assert {"nds_star", "mAP", "mATE", "mASE", "mAOE", "num_frames"} <= set(summary["target"])
    assert summary["target"]["num_frames"] == 3 and "NDS" in proc.stdout
    assert (tmp_path / "results_target.json").is_file() and (tmp_path / "metrics_target.json").is_file()
    full = json.loads((tmp_path / "metrics_target.json").read_text())
    assert full["depth_num_cells"] > 0 and 0 < full["depth_abs_rel"] < 10 and 0 <= full["depth_delta1"] <= 1
    assert 0 < full["depth_entropy"] <= full["depth_entropy_uniform"] + 1e-6 and set(full["depth_buckets"]) == {"0-15", "15-30", "30-60"}
    assert full["bootstrap"]["num_scenes"] == 1 and len(full["bootstrap"]["samples"]["depth_abs_rel"]) == 1000
    lo, hi = full["bootstrap"]["intervals"]["nds_star"]
    assert lo == pytest.approx(full["nds_star"]) and hi == pytest.approx(full["nds_star"])  # one val scene: every draw is it
    assert f"NDS* {full['nds_star']:.4f} [" in proc.stdout and "depth AbsRel" in proc.stdout and "mAOE mod pi" in proc.stdout
    assert {"depth_abs_rel", "depth_entropy", "mAOE_pi"} <= set(summary["target"])


def test_eval_writes_under_the_work_dir_and_a_corrupt_image_is_one_line_and_exit_2(world, base_run, tmp_path):
    ckpt_dir = tmp_path / "shipped"
    ckpt_dir.mkdir()
    shutil.copyfile(base_run / "latest.pt", ckpt_dir / "model.pt")  # a checkpoint outside any run
    work = tmp_path / "work"
    run_tool("eval.py", "--config", str(world / "dg.yaml"), "--checkpoint", str(ckpt_dir / "model.pt"), *SMALL,
             f"train.work_dir={work}", "eval.bootstrap_draws=0", "--domains", "target")
    assert (work / "eval_val" / "metrics_target.json").is_file() and sorted(p.name for p in ckpt_dir.iterdir()) == ["model.pt"]
    bad = tmp_path / "nusc_corrupt"
    shutil.copytree(world / "nusc", bad)
    val_image = sorted((bad / "samples" / "CAM_FRONT").glob("scene-0001*"))[0]
    val_image.write_bytes(val_image.read_bytes()[:200])  # a truncated JPEG
    args = ["--config", str(world / "dg.yaml"), "--checkpoint", str(ckpt_dir / "model.pt"), *SMALL,
            f"data.target.root={bad}", f"train.work_dir={tmp_path / 'w2'}", "data.num_workers=1", "--domains", "target"]
    proc = run_tool("eval.py", *args, check=False)
    err = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert len(err) == 1 and "corrupt or unreadable image" in err[0] and str(val_image) in err[0] and "frame " in err[0]
    debug = run_tool("eval.py", *args, "--debug", check=False)
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "DataFileError" in debug.stderr


def test_adapters_on_a_different_base_need_ignore_base_mismatch(world, adapt_run, base_run, tmp_path):
    ckpt = torch.load(base_run / "latest.pt", weights_only=True)
    name = next(k for k, v in ckpt["model"].items() if v.is_floating_point() and v.numel() > 1)
    ckpt["model"][name] = ckpt["model"][name] + 0.5  # another base: other file hash, other weights fingerprint
    other = tmp_path / "other_base.pt"
    torch.save(ckpt, other)
    args = ["--config", str(world / "udga.yaml"), "--domains", "target", "--checkpoint", str(adapt_run / "adapter.pt"),
            "--base", str(other), *SMALL]
    refused = run_tool("eval.py", *args, "--out-dir", str(tmp_path / "e1"), check=False)
    assert refused.returncode == 2 and "different base model" in refused.stderr
    assert "--ignore-base-mismatch" in refused.stderr and not (tmp_path / "e1" / "metrics.json").exists()
    forced = run_tool("eval.py", *args, "--out-dir", str(tmp_path / "e2"), "--ignore-base-mismatch")
    assert "loading anyway" in forced.stderr
    summary = json.loads((tmp_path / "e2" / "metrics.json").read_text())
    assert summary["adapters"] and summary["base"] == str(other) and summary["target"]["num_frames"] == 3


def test_adapt_resume_on_a_changed_base_needs_ignore_base_mismatch(world, adapt_run, base_run, tmp_path):
    import shutil

    shutil.copytree(adapt_run, tmp_path / "ad_5pct")  # the fixture's run stays as it is
    ckpt = torch.load(base_run / "latest.pt", weights_only=True)
    name = next(k for k, v in ckpt["model"].items() if v.is_floating_point() and v.numel() > 1)
    ckpt["model"][name] = ckpt["model"][name] + 0.5
    torch.save(ckpt, tmp_path / "other_base.pt")
    args = ["--config", str(world / "udga.yaml"), "--split", "5pct", "--base", str(tmp_path / "other_base.pt"), *SMALL,
            f"train.work_dir={tmp_path / 'ad_5pct'}", "train.max_iters=2", "train.eval_domains=[]", "--resume"]
    refused = run_tool("adapt.py", *args, check=False)
    assert refused.returncode == 2 and "different base model" in refused.stderr and "--ignore-base-mismatch" in refused.stderr
    forced = run_tool("adapt.py", *args, "--ignore-base-mismatch")
    assert "loading anyway" in forced.stderr and (tmp_path / "ad_5pct" / "adapter.pt").is_file()


def test_adapt_lr_scaling_is_applied_once_and_the_resolved_config_stays_unscaled(world, base_run, tmp_path):
    run_tool("adapt.py", "--config", str(world / "udga.yaml"), "--split", "5pct", "--base", str(base_run / "latest.pt"),
             *SMALL, f"train.work_dir={tmp_path / 'ad_5pct'}", "train.max_iters=2", "train.eval_domains=[]",
             "optim.lr=1e-3", "optim.warmup_iters=0", "optim.schedule=constant", "adapters.lr_scaling=inverse_sqrt")
    work = tmp_path / "ad_5pct"
    env = json.loads((work / "env.json").read_text())
    trainable = env["parameters"]["trainable"]
    scale = (8.8e6 / trainable) ** 0.5
    assert env["lr_config"] == pytest.approx(1e-3) and env["lr_scale"] == pytest.approx(scale)
    assert env["lr_effective"] == pytest.approx(1e-3 * scale)
    from udga.engine.schema import load_config

    assert load_config(work / "config.yaml").optim.lr == pytest.approx(1e-3)  # a rerun from it scales once
    assert torch.load(work / "latest.pt", weights_only=True)["config"]["optim"]["lr"] == pytest.approx(1e-3)
    rows = [json.loads(line) for line in (work / "log.jsonl").read_text().splitlines()]
    assert rows and all(r["lr"] == pytest.approx(1e-3 * scale) for r in rows)


def test_model_mode_eval_matches_results_mode(world, base_run, tmp_path):
    from udga.engine.evaluate import evaluate_checkpoint
    from udga.engine.schema import load_config
    from udga.evaluation.metrics import build_protocol
    from udga.evaluation.runner import load_ground_truth, score_results_file

    out = tmp_path / "eval"
    results = evaluate_checkpoint(str(world / "dg.yaml"), str(base_run / "latest.pt"), SMALL, out_dir=str(out))
    summary = json.loads((out / "metrics.json").read_text())
    assert {"source", "target"} <= set(summary)
    cfg = load_config(world / "dg.yaml", SMALL)
    gt, poses, _ = load_ground_truth("nuscenes", str(world / "nusc"), "v1.0-trainval", "val", dict(cfg.data.class_map))
    again = score_results_file(out / "results_target.json", gt, poses, build_protocol(cfg.eval))
    for key in ("nds_star", "mAP", "mATE", "mASE", "mAOE", "num_pred"):
        assert again[key] == pytest.approx(results["target"][key], abs=1e-9), key
    assert results["target"]["num_pred"] > 0


def test_incompatible_checkpoint_lists_keys_and_shapes(world, base_run):
    from udga.engine.checkpoint import CheckpointError
    from udga.engine.evaluate import evaluate_checkpoint

    with pytest.raises(CheckpointError, match=r"checkpoint \(16,.*\) vs model \(24,"):
        evaluate_checkpoint(str(world / "dg.yaml"), str(base_run / "latest.pt"), [*SMALL, "model.context_channels=24"])


def test_resume_of_a_finished_run_is_a_no_op(world, base_run):
    before = (base_run / "latest.pt").stat().st_mtime_ns
    run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={base_run}", "--resume")
    run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={base_run}", "--auto-resume")
    assert (base_run / "latest.pt").stat().st_mtime_ns == before


def test_visualize_writes_pngs_and_glb(world, base_run, tmp_path):
    import cv2
    import trimesh

    run_tool("visualize.py", "--config", str(world / "dg.yaml"), "--checkpoint", str(base_run / "latest.pt"),
             "--out", str(tmp_path), *SMALL)
    for name in ("multiview", "bev", "depth"):
        img = cv2.imread(str(tmp_path / f"{name}.png"))
        assert img is not None and img.size > 0
    scene = trimesh.load(tmp_path / "frame.glb", file_type="glb")
    assert {"lidar", "gt_boxes", "camera_0"} <= set(scene.geometry)


def test_benchmark_functions_measure_the_real_pipeline(world):
    from udga.benchmarks.training import benchmark_data_loading, benchmark_training
    from udga.engine.schema import load_config

    cfg = load_config(world / "dg.yaml", SMALL)
    train = benchmark_training(cfg, "cpu", steps=1, warmup=0)
    assert train["samples_per_s"] > 0 and train["peak_mem_mib"] > 0 and train["params_m"] > 1
    loading = benchmark_data_loading(cfg, workers=(0, 1), batches=4)  # 3 training frames: wraps the epoch
    assert loading["workers_0"] > 0 and loading["workers_1"] > 0


@NO_CUDA
def test_benchmark_tool_refuses_cuda_without_cuda():
    proc = run_tool("benchmark.py", "--device", "cuda", "--no-append", check=False)
    assert proc.returncode == 2 and "CUDA is not available" in proc.stderr


def test_dg_overhead_times_the_same_step_with_the_dg_losses_on_and_off(world):
    from dataclasses import replace

    from udga.benchmarks.training import benchmark_dg_overhead
    from udga.engine.schema import load_config

    cfg = load_config(world / "dg.yaml", SMALL)
    assert cfg.loss.overlap_weight > 0 and cfg.loss.photometric_weight > 0
    r = benchmark_dg_overhead(cfg, "cpu", repeats=2, warmup=0)
    assert r["step_ms_dg_on"] > 0 and r["step_ms_dg_off"] > 0 and r["repeats"] == 2
    assert r["dg_overhead_frac"] == pytest.approx(r["step_ms_dg_on"] / r["step_ms_dg_off"] - 1)
    assert r["meets_target"] == (r["dg_overhead_frac"] <= r["target_frac"] == 0.25)
    with pytest.raises(ValueError, match="overlap_weight and loss.photometric_weight are both 0"):
        benchmark_dg_overhead(replace(cfg, loss=replace(cfg.loss, overlap_weight=0.0, photometric_weight=0.0)))


def test_training_benchmark_peak_memory_is_the_presets_own(world):
    import numpy as np

    from udga.benchmarks.training import _peak_memory_mib, benchmark_training_isolated

    big = np.ones(2**30 // 8)  # 1 GiB touched here: the process-lifetime peak of this process grows past it
    here = _peak_memory_mib(torch.device("cpu"))
    del big
    r = benchmark_training_isolated(world / "dg.yaml", SMALL, device="cpu", steps=1, warmup=0)
    assert 0 < r["baseline_mem_mib"] <= r["peak_mem_mib"] < here - 512


def test_adapter_parameter_counts_per_location_on_the_meta_device(world):
    from udga.benchmarks.training import adapter_parameter_counts
    from udga.engine.schema import load_config

    cfg = load_config(world / "dg.yaml", SMALL)
    counts = adapter_parameter_counts(cfg)
    assert set(counts) == {"adapter/udga/r4", "adapter/udga/r8", "ssf/udga/r4"}
    r4, r8, ssf = (counts[k]["all"] for k in ("adapter/udga/r4", "adapter/udga/r8", "ssf/udga/r4"))
    assert 0 < r8["trainable"] < r4["trainable"] < r4["total"] and 0 < ssf["trainable"] < r8["trainable"]
    assert r4["trainable"] == r4["adapter"] == sum(counts["adapter/udga/r4"][loc]["trainable"]
                                                   for loc in ("backbone", "depthnet", "bev_encoder", "head", "other"))


def test_dry_run_resolves_and_writes_the_config_only(world, tmp_path):
    roots = [f"data.source.root={world}/lyft", f"data.target.root={world}/nusc"]
    run_tool("train.py", str(ROOT / "configs/lyft2nusc_dg.yaml"), "--dry-run", f"train.work_dir={tmp_path}",
             "optim.lr=1e-3", *roots)
    assert [p.name for p in tmp_path.iterdir()] == ["config.yaml"]
    from udga.engine.schema import load_config

    assert load_config(tmp_path / "config.yaml").optim.lr == pytest.approx(1e-3)


def test_adapt_default_config_resolves_against_the_repository_from_any_directory(tmp_path):
    def adapt(*args):
        return subprocess.run([sys.executable, str(ROOT / "tools/adapt.py"), "--split", "5pct", *args], cwd=tmp_path,
                              env=ENV, capture_output=True, text=True, timeout=120)
    proc = adapt("--base", str(tmp_path / "nope.pt"))  # the default config is found; the missing base is the error
    assert proc.returncode == 2 and "config not found" not in proc.stderr and "nope.pt" in proc.stderr
    proc = adapt("--config", "configs/none.yaml")
    assert proc.returncode == 2 and str(tmp_path / "configs/none.yaml") in proc.stderr
    assert str(ROOT / "configs/none.yaml") in proc.stderr


def test_dry_run_names_a_missing_dataset_root(world, tmp_path):
    missing = tmp_path / "no_lyft"
    proc = run_tool("train.py", str(ROOT / "configs/lyft2nusc_dg.yaml"), "--dry-run", f"train.work_dir={tmp_path / 'wd'}",
                    f"data.source.root={missing}", f"data.target.root={world}/nusc", check=False)
    assert proc.returncode == 2 and f"data.source.root = {missing}" in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "wd").exists()  # refused before the work dir is made


def test_recalibration_tool_and_adaptation_option(world, base_run, tmp_path):
    """tools/recalibrate.py writes target BatchNorm statistics that eval.py applies to the base ("DT + recal");
    --no-adapters is the base; adapters.recalibrate_frames stores them in adapter.pt."""
    base = base_run / "latest.pt"
    out = tmp_path / "recal.pt"
    run_tool("recalibrate.py", "--config", str(world / "dg.yaml"), "--base", str(base), "--frames", "2", "--out", str(out), *SMALL)
    stats = torch.load(out, weights_only=True)
    assert stats["format"] == "udga-bnstats-v1" and stats["frames"] == 2 and stats["statistics"]
    from udga.engine.evaluate import evaluate_checkpoint

    plain = evaluate_checkpoint(str(world / "dg.yaml"), str(base), SMALL, domains=["target"], out_dir=str(tmp_path / "p"))
    recal = evaluate_checkpoint(str(world / "dg.yaml"), str(out), SMALL, domains=["target"], out_dir=str(tmp_path / "r"),
                                base=str(base))
    removed = evaluate_checkpoint(str(world / "dg.yaml"), str(out), SMALL, domains=["target"], out_dir=str(tmp_path / "n"),
                                  base=str(base), no_adapters=True)
    assert removed["target"]["nds_star"] == plain["target"]["nds_star"]
    assert removed["target"]["depth_abs_rel"] == plain["target"]["depth_abs_rel"]
    assert recal["target"]["depth_abs_rel"] != plain["target"]["depth_abs_rel"]  # other statistics, other depth
    missing = run_tool("recalibrate.py", "--config", str(world / "dg.yaml"), "--base", str(tmp_path / "nope.pt"),
                       "--out", str(tmp_path / "x.pt"), *SMALL, check=False)
    assert missing.returncode == 2 and "nope.pt" in missing.stderr
    run_tool("adapt.py", "--config", str(world / "udga.yaml"), "--split", "5pct", "--base", str(base), *SMALL,
             f"train.work_dir={tmp_path / 'ar_5pct'}", "train.max_iters=1", "train.eval_domains=[]", "adapters.recalibrate_frames=2")
    adapter = torch.load(tmp_path / "ar_5pct" / "adapter.pt", weights_only=True)
    assert set(adapter["bn_statistics"]) == set(stats["statistics"])


def test_profile_step_reports_the_phases_of_real_training_steps(world, tmp_path):
    out = tmp_path / "profile.json"
    proc = run_tool("profile_step.py", str(world / "dg.yaml"), *SMALL, "--steps", "2", "--warmup", "1", "--top", "5",
                    "--out", str(out))
    report = json.loads(out.read_text())
    assert report["steps"] == 2 and len(report["top_ops"]) == 5
    phases = report["phases_ms"]
    assert {"udga.data", "udga.forward_loss", "udga.dg_losses", "udga.backward", "udga.optimizer"} <= set(phases)
    assert phases["udga.dg_losses"] <= phases["udga.forward_loss"] <= report["ms_per_step"]  # nested inside the step
    assert {"model.image_encoder", "model.depthnet", "model.head"} <= set(report["forward_ms"])
    assert "ms per step" in proc.stdout and "udga.backward" in proc.stdout


def test_the_planned_steps_of_a_recorded_command_are_the_trainers(world, adapt_run, tmp_path):
    """A results record's steps, recomputed from its command (udga.results.steps), equal the steps the trainer ran:
    a 2-epoch run with one yaw copy (each frame twice per epoch), and the 2-step adaptation."""
    from udga.results.steps import command_steps

    work = tmp_path / "epochs"
    run_tool("train.py", str(world / "dg.yaml"), *SMALL, f"train.work_dir={work}", "train.epochs=2",
             "data.augment.yaw_copies=1", "train.eval_domains=[]")
    argv = json.loads((work / "env.json").read_text())["argv"]
    total = json.loads((work / "status.json").read_text())["total_iters"]
    without = [a for a in argv if a != "data.augment.yaw_copies=1"]
    assert command_steps(argv) == total == 2 * command_steps(without) > 0
    adapt_argv = json.loads((adapt_run / "env.json").read_text())["argv"]
    assert command_steps(adapt_argv) == json.loads((adapt_run / "status.json").read_text())["total_iters"] == 2
