"""The latency protocol (tools/benchmark.py --latency): batch-1 rows of network / post / total, median and p90,
with device and threads named, for PyTorch eager, the static-lift graph in PyTorch and ONNX Runtime; opt-in."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("onnxruntime")

from udga.benchmarks.latency import build_case, latency_goal_rows, latency_rows, percentiles  # noqa: E402
from udga.benchmarks.rows import PRESETS, ROOT, BenchOptions, selected_groups  # noqa: E402


def test_percentiles():
    assert percentiles([3.0, 1.0, 2.0]) == (2.0, pytest.approx(2.8))
    assert percentiles(list(range(1, 11))) == (5.5, pytest.approx(9.1))
    with pytest.raises(ValueError, match="no values"):
        percentiles([])


def test_latency_group_is_opt_in_and_gpu_rows_are_in_the_gpu_check():
    assert "latency" not in selected_groups(BenchOptions())
    assert selected_groups(BenchOptions(only=("latency",))) == ["latency"]
    assert "gpu_latency" in selected_groups(BenchOptions(device="cuda"))  # scripts/gpu_check.sh: --only gpu
    with pytest.raises(ValueError, match="need --device cuda"):
        selected_groups(BenchOptions(only=("gpu_latency",)))


def test_rows_of_every_backend_on_cpu_tiny(tmp_path: Path):
    case = build_case("cpu_tiny", ROOT / PRESETS["cpu_tiny"][0], onnx_path=tmp_path / "tiny.onnx")
    rows, results = latency_rows(case, ("eager", "eager_static", "onnxruntime", "runtime"), frames=3, warmup=1, threads=1)
    for backend, r in results.items():
        assert r["device"] == "cpu" and r["threads"] == 1 and r["frames"] == 3
        for metric in ("network", "post", "total"):
            median, p90 = r[f"{metric}_ms"]
            assert 0 < median <= p90, (backend, metric)
        assert r["total_ms"][0] >= r["network_ms"][0] * 0.5  # the total holds the network
    names = {name for name, _, _ in rows}
    assert results["runtime"]["boxes"] == results["onnxruntime"]["boxes"]  # the torch-free decoding: the same boxes
    assert len(names) == 4 and all("batch 1" in n and "on cpu, 1 threads, 3 frames after 1 warm-up, interleaved" in n for n in names)
    assert {m for _, m, _ in rows} == {f"{m}_ms_{s}" for m in ("network", "post", "total") for s in ("median", "p90")} | {"boxes"}
    (ratio, meets) = latency_goal_rows(case, results)
    assert ratio[2] == pytest.approx(results["onnxruntime"]["total_ms"][0] / results["eager"]["total_ms"][0])
    assert meets[2] == (ratio[2] <= 1.0)
    with pytest.raises(ValueError, match="unknown latency backend 'tensorrt'"):
        latency_rows(case, ("tensorrt",), frames=1, warmup=0)
