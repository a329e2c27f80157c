"""scripts/gpu_check.sh on a machine without a GPU (its arguments, the no-CUDA exit) and its report
(udga.benchmarks.gpu_check through tools/gpu_check.py) from the files the steps leave behind."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from udga.benchmarks import gpu_check

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "gpu_check.sh"
# CUDA hidden: the no-GPU path on any machine
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": "", "PYTHON": sys.executable}


def run_script(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), *args], cwd=cwd, env=env or ENV, capture_output=True, text=True, timeout=300)


def test_without_cuda_it_prints_one_line_and_exits_2(tmp_path):
    proc = run_script("--out", str(tmp_path / "out"), cwd=tmp_path, env={**ENV, "OUT": str(tmp_path / "env_out")})
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "no CUDA device" in lines[0], lines
    assert not any(p.exists() for p in (tmp_path / "out", tmp_path / "env_out", tmp_path / "gpu_check.json"))


def test_help_and_bad_arguments_are_handled_before_the_cuda_check(tmp_path):
    helped = run_script("--help", cwd=tmp_path)
    assert helped.returncode == 0 and "--out DIR" in helped.stdout and "gpu_check.json" in helped.stdout
    assert "nothing was run" not in helped.stdout + helped.stderr and not helped.stdout.startswith("#!")
    for args, message in ((["--frobnicate"], "unknown argument '--frobnicate'"), (["--out"], "--out needs a folder")):
        proc = run_script(*args, cwd=tmp_path)
        assert proc.returncode == 64 and message in proc.stderr, (args, proc.stderr)


PASSED = '<testcase classname="tests.test_voxel_pool" name="test_cuda_matches[float32]" time="0.2"/>'
SKIPPED = ('<testcase classname="tests.test_cuda" name="test_resume" time="0"><skipped message="needs pyarrow"/>'
           '</testcase>')
FAILED = ('<testcase classname="tests.test_cuda" name="test_amp_step[fp16]" time="1.0"><failure message="assert">'
          'trace</failure></testcase>')


def fake_work(tmp_path: Path, failed_test: bool = False, nccl: bool = True, benchmark_rc: int = 0) -> Path:
    """The files a run of the script leaves in its work folder (hand-written, as the steps write them)."""
    work = tmp_path / "work"
    (work / "torchrun").mkdir(parents=True)
    (work / "env.json").write_text(json.dumps({"torch": "2.9.0", "cuda": "12.8", "cudnn": 91002,
                                               "gpu": "NVIDIA H100 80GB HBM3", "gpu_memory_gib": 79.2}))
    for name, rc, seconds in (("pytest", 1 if failed_test else 0, 61), ("synthetic", 0, 9),
                              ("benchmark", benchmark_rc, 200 if benchmark_rc else 152), ("torchrun", 0, 44)):
        (work / f"{name}.rc").write_text(f"{rc}\n")
        (work / f"{name}.seconds").write_text(f"{seconds}\n")
        (work / f"{name}.log").write_text(f"{name} output\n")
    cases = PASSED * 2 + SKIPPED + (FAILED if failed_test else "")
    (work / "pytest.xml").write_text(f'<?xml version="1.0"?><testsuites><testsuite name="pytest">{cases}</testsuite></testsuites>')
    goal = "bevdepth_r50 step goal (one H100; paper: ~10.4 on an A100)"
    rows = [["lever fp32 (amp off) (bevdepth_r50 256x704, 6 cams, batch 8, Eq. 8 step)", "samples_per_s", 20.5],
            ["lever + amp bf16 (bevdepth_r50 256x704, 6 cams, batch 8, Eq. 8 step)", "samples_per_s", 41.0],
            ["lever + amp bf16 (bevdepth_r50 256x704, 6 cams, batch 8, Eq. 8 step)", "speedup_vs_previous", 2.0],
            [goal, "target_samples_per_s", 50.0], [goal, "best_samples_per_s", 41.0],
            [goal, "best_row", "lever + amp bf16 (...)"], [goal, "meets_target", False],
            ["voxel_pool vs QuickCumsum (BEVDepth size)", "speedup", 9.3]]
    (work / "benchmark.json").write_text(json.dumps({"title": "t", "machine": {"gpu": "H100"}, "rows": rows}))
    (work / "torchrun" / "log.jsonl").write_text("".join(
        json.dumps({"step": i, "loss": 30.0 - i, "samples_per_s": 10.0 + i}) + "\n" for i in range(1, 21))
        + json.dumps({"step": 20, "eval": {"source": {"nds_star": 0.0}}}) + "\n")
    (work / "torchrun" / "status.json").write_text(json.dumps({"step": 20, "total_iters": 20, "finished": True}))
    line = "rank 0/1 joined the nccl process group on cuda:0" if nccl else "one process"
    (work / "torchrun.log").write_text(f"INFO udga.engine.distributed: {line}\n")
    return work


def report_cli(work: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tools" / "gpu_check.py"), "report", "--work", str(work),
                           "--out", str(out)], env=ENV, capture_output=True, text=True, timeout=60)


def test_the_report_of_a_passing_check_is_one_table_and_the_json(tmp_path):
    proc = report_cli(fake_work(tmp_path), tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "out" / "gpu_check.json").read_text())
    assert report["schema"] == gpu_check.SCHEMA and report["ok"] and list(report["steps"]) == list(gpu_check.STEPS)
    pytest_step, torchrun = report["steps"]["pytest"], report["steps"]["torchrun"]
    assert (pytest_step["passed"], pytest_step["failed"], pytest_step["skipped"]) == (2, 0, 1)
    assert pytest_step["skipped_tests"] == ["tests.test_cuda::test_resume: needs pyarrow"]
    assert torchrun["steps_logged"] == 20 and torchrun["nccl"] and torchrun["final_loss"] == 10.0
    assert torchrun["samples_per_s_median_2nd_half"] == 26.0  # steps 11..20 -> 21..30, median (upper) 26
    assert report["environment"]["gpu"] == "NVIDIA H100 80GB HBM3"
    table = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert table[0].startswith("## GPU check") and table[0].endswith("OK")
    assert all(ln.startswith("|") for ln in table[1:])  # one table: nothing between its rows
    assert "| pytest | ok (61 s) | 2 passed, 0 failed, 0 errors, 1 skipped |" in table
    assert any("best 41 samples/s (lever + amp bf16 (...)) vs goal 50: not met" in ln for ln in table)
    assert "| lever + amp bf16 (bevdepth_r50 256x704, 6 cams, batch 8, Eq. 8 step) | 41 | samples_per_s |" in table
    assert any(ln.startswith("| torchrun | ok (44 s) | 20/20 steps") and "NCCL group joined" in ln for ln in table)


def test_a_failed_test_or_a_run_without_nccl_fails_the_check(tmp_path):
    work = fake_work(tmp_path, failed_test=True, nccl=False)
    report = gpu_check.build_report(work)
    assert not report["ok"] and not report["steps"]["pytest"]["ok"] and not report["steps"]["torchrun"]["ok"]
    assert report["steps"]["pytest"]["failed_tests"] == ["tests.test_cuda::test_amp_step[fp16]"]
    assert report["steps"]["pytest"]["log_tail"] == "pytest output\n"  # a failed step keeps its log tail
    assert report["steps"]["benchmark"]["ok"] and "log_tail" not in report["steps"]["benchmark"]
    table = gpu_check.render_table(report)
    assert table.splitlines()[0].endswith("FAILED") and "NCCL group NOT joined" in table
    assert "failed: tests.test_cuda::test_amp_step[fp16]" in table
    assert report_cli(work, tmp_path / "out").returncode == 1


def test_timed_out_and_missing_steps_are_named(tmp_path):
    work = fake_work(tmp_path, benchmark_rc=124)
    for name in ("torchrun.rc", "torchrun.seconds", "torchrun.log"):
        (work / name).unlink()
    (work / "torchrun" / "status.json").unlink()
    (work / "benchmark.json").unlink()
    report = gpu_check.build_report(work)
    bench, run = report["steps"]["benchmark"], report["steps"]["torchrun"]
    assert bench["status"] == "timeout" and bench["rc"] == 124 and "no benchmark JSON" in bench["error"]
    assert run["status"] == "not run" and not run["ok"] and not run["finished"]
    rows = gpu_check.render_table(report).splitlines()
    assert any(r.startswith("| benchmark | timeout (200 s) | no benchmark JSON at") for r in rows)
    assert any(r.startswith("| torchrun | not run |") for r in rows)


def test_render_and_write_a_report_dict(tmp_path):
    report = {"schema": gpu_check.SCHEMA, "date": "2026-12-16 10:00 UTC", "ok": False, "command": "bash scripts/gpu_check.sh",
              "environment": {"torch": "2.9.0", "cuda": "12.8", "cudnn": 91002},
              "steps": {"synthetic": {"status": "failed", "rc": 1, "seconds": 3, "ok": False}}}
    table = gpu_check.render_table(report)
    assert table == ("## GPU check (2026-12-16 10:00 UTC): FAILED\n\n| check | result | detail |\n|---|---|---|\n"
                     "| environment | - | torch 2.9.0, CUDA 12.8, cuDNN 91002, no GPU |\n| synthetic | failed (3 s) |  |\n")
    path = gpu_check.write_report(report, tmp_path / "new" / "dir")
    assert path == tmp_path / "new" / "dir" / "gpu_check.json" and json.loads(path.read_text()) == report


def test_the_environment_names_torch_and_the_device():
    import torch

    env = gpu_check.environment()
    assert env["torch"] == torch.__version__ and env["cuda_available"] == torch.cuda.is_available()
    assert ("gpu" in env) == torch.cuda.is_available() and json.loads(json.dumps(env)) == env


@pytest.mark.parametrize("group, message", [("gpu", "need --device cuda"), ("nope", "unknown benchmark group")])
def test_benchmark_groups_are_checked_before_anything_runs(group, message):
    from udga.benchmarks.rows import BenchOptions, selected_groups

    with pytest.raises(ValueError, match=message):
        selected_groups(BenchOptions(device="cpu", only=(group,)))
    assert selected_groups(BenchOptions(device="cuda", only=("gpu", "voxel_pool"))) == [  # what scripts/gpu_check.sh runs
        "voxel_pool", "memory", "gpu_steps", "gpu_data", "gpu_compile", "gpu_goal", "gpu_latency"]
    cpu_default = selected_groups(BenchOptions(device="cpu"))
    assert "gpu_steps" not in cpu_default and "latency" not in cpu_default and "memory" not in cpu_default  # opt-in


def test_the_lever_rows_on_the_cpu_time_each_lever_and_its_speedup():
    """The real path of the gpu group on cpu_tiny (eager levers; AMP is off on the CPU), one step each."""
    from udga.benchmarks import gpu as bg
    from udga.benchmarks.rows import DG

    levers = [bg.LEVERS[0], ("+ channels_last", ["train.channels_last=true"]),
              ("+ fused AdamW", ["train.channels_last=true", "optim.fused=true"])]
    rows, results = bg.lever_rows(ROOT / "configs/model/cpu_tiny.yaml", DG, "cpu", levers, batch=1, steps=1, warmup=0)
    assert set(results) == {name for name, _ in levers} and all("samples_per_s" in r for r in results.values())
    metrics = {(b.split(" (")[0], m) for b, m, _ in rows}
    assert ("lever fp32", "samples_per_s") in metrics and ("lever fp32", "speedup_vs_previous") not in metrics
    assert {("lever + fused AdamW", "speedup_vs_previous"), ("lever + fused AdamW", "speedup_vs_fp32")} <= metrics
    by = {(b, m): v for b, m, v in rows}
    fused = bg.lever_label("+ fused AdamW", 1)
    assert by[(fused, "speedup_vs_fp32")] == pytest.approx(by[(fused, "samples_per_s")] / results["fp32 (amp off)"]["samples_per_s"])
    goal = {m: v for _, m, v in bg.goal_rows(rows)}
    assert goal["best_samples_per_s"] == max(r["samples_per_s"] for r in results.values())
    assert goal["target_samples_per_s"] == 50.0 and goal["meets_target"] is (goal["best_samples_per_s"] >= 50.0)
    assert bg.goal_rows([]) == [(bg.goal_rows([])[0][0], "error", "no step was measured")]


def test_the_jpeg_decode_benchmark_decodes_on_the_cpu(tmp_path):
    import cv2
    import numpy as np

    from udga.benchmarks import gpu as bg

    rng = np.random.default_rng(0)
    for cam in ("CAM_FRONT", "CAM_BACK"):
        (tmp_path / "samples" / cam).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "samples" / cam / "a.jpg"), rng.integers(0, 255, (90, 160, 3), dtype=np.uint8))
    rows = bg.decode_rows(tmp_path, "cpu", repeats=1)
    assert rows[0][0] == "JPEG decode (160x90, 2 images, " + rows[0][0].split(", ")[2]
    assert {m for _, m, _ in rows} == {"cpu_opencv_images_per_s", "cpu_torchvision_images_per_s"}  # no GPU rows on the CPU
    assert all(v > 0 for _, _, v in rows)
    assert bg.decode_rows(tmp_path / "nothing", "cpu")[0][1] == "error"
