"""The report of ``scripts/gpu_check.sh``: one table on stdout and ``gpu_check.json``.

The script runs each step into a work folder; this module reads what they left there:

| file | written by |
| --- | --- |
| ``env.json`` | ``tools/gpu_check.py env`` (:func:`environment`) |
| ``<step>.rc``, ``<step>.seconds``, ``<step>.log`` | the script, for each of :data:`STEPS` |
| ``pytest.xml`` | ``pytest -m gpu --junitxml`` |
| ``benchmark.json`` | ``tools/benchmark.py --device cuda --only gpu,voxel_pool --json`` |
| ``torchrun/`` | the work dir of the one-GPU ``torchrun --nproc_per_node 1`` training run |

:func:`build_report` turns them into one dict, :func:`render_table` into the table and
:func:`write_report` into the JSON file. Standard library only, except :func:`environment`.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Optional

from udga.utils.markdown import markdown_table

__all__ = ["STEPS", "SCHEMA", "environment", "read_step", "pytest_summary", "benchmark_summary", "torchrun_summary",
           "build_report", "render_table", "write_report"]

SCHEMA = "udga-gpu-check/1"
STEPS = ("pytest", "synthetic", "benchmark", "torchrun")  # in the order the script runs them
TIMEOUT_RCS = (124, 137)  # timeout(1): limit reached / killed after the grace period
NCCL_LINE = "joined the nccl process group"  # udga.engine.distributed's log line
_TAIL = 3000  # characters of a failed step's log kept in the JSON


def environment() -> dict[str, Any]:
    """torch, CUDA, cuDNN, torchvision, the GPU (name, memory, capability), Python, CPU cores, git commit."""
    import torch

    env: dict[str, Any] = {"torch": torch.__version__, "cuda": torch.version.cuda,
                           "cudnn": torch.backends.cudnn.version() if torch.backends.cudnn.is_available() else None,
                           "python": platform.python_version(), "cpu_cores": os.cpu_count(),
                           "cuda_available": torch.cuda.is_available(), "gpu_count": torch.cuda.device_count()}
    try:
        import torchvision

        env["torchvision"] = torchvision.__version__
    except ImportError:
        env["torchvision"] = None
    if torch.cuda.is_available():
        props = torch.cuda.get_device_properties(0)
        env.update(gpu=props.name, gpu_memory_gib=round(props.total_memory / 2**30, 1),
                   gpu_capability=f"{props.major}.{props.minor}", bf16_supported=torch.cuda.is_bf16_supported())
    try:
        env["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                                           cwd=Path(__file__).resolve().parents[2]).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        env["git_commit"] = None
    return env


def _read_int(path: Path) -> Optional[int]:
    try:
        return int(path.read_text(encoding="utf-8").strip())
    except (OSError, ValueError):
        return None


def read_step(work: Path, name: str) -> dict[str, Any]:
    """``rc``, ``seconds`` and ``status`` (ok, failed, timeout, not run) of one step; a failed step's log tail."""
    rc, seconds = _read_int(work / f"{name}.rc"), _read_int(work / f"{name}.seconds")
    status = "not run" if rc is None else "ok" if rc == 0 else "timeout" if rc in TIMEOUT_RCS else "failed"
    out: dict[str, Any] = {"status": status, "rc": rc, "seconds": seconds}
    log = work / f"{name}.log"
    if status != "ok" and log.is_file():
        out["log_tail"] = log.read_text(encoding="utf-8", errors="replace")[-_TAIL:]
    return out


def pytest_summary(xml_path: Path) -> dict[str, Any]:
    """Counts of a pytest JUnit XML (passed, failed, errors, skipped) and the failed / skipped test ids."""
    if not xml_path.is_file():
        return {"error": f"no JUnit XML at {xml_path}"}
    try:
        root = ET.parse(xml_path).getroot()
    except ET.ParseError as err:
        return {"error": f"unreadable JUnit XML {xml_path}: {err}"}
    counts = {"passed": 0, "failed": 0, "errors": 0, "skipped": 0}
    failed, skipped = [], []
    for case in root.iter("testcase"):
        test_id = f"{case.get('classname', '')}::{case.get('name', '')}"
        kinds = {child.tag for child in case}
        if "failure" in kinds:
            counts["failed"] += 1
            failed.append(test_id)
        elif "error" in kinds:
            counts["errors"] += 1
            failed.append(test_id)
        elif "skipped" in kinds:
            counts["skipped"] += 1
            skipped.append(f"{test_id}: {next(c.get('message', '') for c in case if c.tag == 'skipped')}")
        else:
            counts["passed"] += 1
    return {**counts, "failed_tests": failed, "skipped_tests": skipped}


def benchmark_summary(json_path: Path) -> dict[str, Any]:
    """The rows of ``tools/benchmark.py --json`` and the goal (``best_samples_per_s`` against the target)."""
    if not json_path.is_file():
        return {"error": f"no benchmark JSON at {json_path}"}
    data = json.loads(json_path.read_text(encoding="utf-8"))
    rows = [tuple(r) for r in data.get("rows", [])]
    goal = {metric: value for bench, metric, value in rows if bench.startswith("bevdepth_r50 step goal")}
    errors = [f"{bench}: {value}" for bench, metric, value in rows if metric == "error"]
    return {"rows": [list(r) for r in rows], "goal": goal, "errors": errors, "machine": data.get("machine", {})}


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def torchrun_summary(run_dir: Path, log_path: Path) -> dict[str, Any]:
    """The one-GPU torchrun run: steps logged, whether it finished, loss finite, samples/s, NCCL joined."""
    rows = []
    log_file = run_dir / "log.jsonl"
    if log_file.is_file():
        rows = [json.loads(line) for line in log_file.read_text(encoding="utf-8").splitlines() if line.strip()]
    steps = [r for r in rows if "eval" not in r]
    status = json.loads((run_dir / "status.json").read_text(encoding="utf-8")) if (run_dir / "status.json").is_file() else {}
    text = log_path.read_text(encoding="utf-8", errors="replace") if log_path.is_file() else ""
    speed = sorted(r["samples_per_s"] for r in steps[len(steps) // 2:] if _finite(r.get("samples_per_s")))
    return {"steps_logged": len(steps), "total_iters": status.get("total_iters"), "finished": bool(status.get("finished")),
            "final_loss": steps[-1].get("loss") if steps else None,
            "losses_finite": bool(steps) and all(_finite(r.get("loss")) for r in steps),
            "samples_per_s_median_2nd_half": speed[len(speed) // 2] if speed else None,
            "nccl": NCCL_LINE in text}


def _check_ok(name: str, step: dict[str, Any], detail: dict[str, Any]) -> bool:
    if step["status"] != "ok" or "error" in detail:
        return False
    if name == "pytest":
        return detail["failed"] == 0 and detail["errors"] == 0 and detail["passed"] > 0
    if name == "benchmark":
        return not detail["errors"]
    if name == "torchrun":
        return (detail["finished"] and detail["losses_finite"] and detail["nccl"]
                and detail["steps_logged"] == detail["total_iters"])
    return True


def build_report(work: str | os.PathLike, command: str = "bash scripts/gpu_check.sh") -> dict[str, Any]:
    """Everything the steps left in ``work`` as one dict (what ``gpu_check.json`` holds); ``ok`` when every step passed."""
    work = Path(work)
    env = json.loads((work / "env.json").read_text(encoding="utf-8")) if (work / "env.json").is_file() else {}
    details = {"pytest": pytest_summary(work / "pytest.xml"), "synthetic": {},
               "benchmark": benchmark_summary(work / "benchmark.json"),
               "torchrun": torchrun_summary(work / "torchrun", work / "torchrun.log")}
    steps = {}
    for name in STEPS:
        step = read_step(work, name)
        step.update(details[name])
        step["ok"] = _check_ok(name, step, details[name])
        steps[name] = step
    return {"schema": SCHEMA, "command": command, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "environment": env, "steps": steps, "ok": all(s["ok"] for s in steps.values())}


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "/").replace("\n", " ")


def _step_detail(name: str, step: dict[str, Any]) -> str:
    if "error" in step:
        return step["error"]
    if name == "pytest":
        text = f"{step['passed']} passed, {step['failed']} failed, {step['errors']} errors, {step['skipped']} skipped"
        return text + (f"; failed: {', '.join(step['failed_tests'])}" if step["failed_tests"] else "")
    if name == "benchmark":
        goal = step.get("goal", {})
        text = f"{len(step.get('rows', []))} rows"
        if "best_samples_per_s" in goal:
            text += (f"; best {_fmt(goal['best_samples_per_s'])} samples/s ({goal.get('best_row')}) vs goal "
                     f"{_fmt(goal.get('target_samples_per_s'))}: {'met' if goal.get('meets_target') else 'not met'}")
        return text + (f"; errors: {'; '.join(step['errors'])}" if step.get("errors") else "")
    if name == "torchrun":
        return (f"{step['steps_logged']}/{step['total_iters']} steps, finished {step['finished']}, final loss "
                f"{_fmt(step['final_loss'])}, {_fmt(step['samples_per_s_median_2nd_half'])} samples/s, "
                f"NCCL group {'joined' if step['nccl'] else 'NOT joined'}")
    return ""


def render_table(report: dict[str, Any]) -> str:
    """The report as one markdown table: environment, each step, then every benchmark row."""
    env = report.get("environment", {})
    gpu = f"{env.get('gpu')} ({env.get('gpu_memory_gib')} GiB)" if env.get("gpu") else "no GPU"
    rows = [["environment", "-", f"torch {env.get('torch')}, CUDA {env.get('cuda')}, cuDNN {env.get('cudnn')}, {gpu}"]]
    for name, step in report.get("steps", {}).items():
        result = ("ok" if step.get("ok") else step["status"] if step["status"] != "ok" else "failed")
        secs = f" ({step['seconds']} s)" if step.get("seconds") is not None else ""
        rows.append([name, f"{result}{secs}", _fmt(_step_detail(name, step))])
    for bench, metric, value in report.get("steps", {}).get("benchmark", {}).get("rows", []):
        rows.append([_fmt(bench), _fmt(value), _fmt(metric)])
    title = f"## GPU check ({report.get('date', '')}): {'OK' if report.get('ok') else 'FAILED'}"
    return f"{title}\n\n{markdown_table(['check', 'result', 'detail'], rows)}\n"


def write_report(report: dict[str, Any], out_dir: str | os.PathLike) -> Path:
    """``<out_dir>/gpu_check.json`` (the folder is made); returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "gpu_check.json"
    path.write_text(json.dumps(report, indent=1, default=str) + "\n", encoding="utf-8")
    return path
