"""The CPU-step benchmark (udga.benchmarks.step): tools/train.py run for real in a fresh process, its speed read
from the run's own log, and a failing lever reported as a row, never as numbers."""

from __future__ import annotations

from pathlib import Path

import pytest

from udga.benchmarks.step import COMPILE_LOSSES, LEVERS, case_overrides, cpu_step_rows, select_levers, train_speed
from udga.config.errors import ConfigError
from udga.data.synthetic import generate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def roots(tmp_path_factory) -> list[str]:
    out = tmp_path_factory.mktemp("step_world")
    generate(str(out), ["lyft", "nusc"], scenes=2, frames=3, seed=0, width=192, height=108)
    return [f"data.source.root={out}/lyft", f"data.target.root={out}/nusc", "data.num_workers=0"]


def test_train_speed_reads_the_runs_own_log(roots) -> None:
    r = train_speed(ROOT / "configs/synthetic/lyft2nusc_dt.yaml", roots, iters=3, threads=1)
    assert r["samples_per_s"] > 0 and r["step_ms"] > 0 and r["cpu_s_per_sample"] > 0
    # batch 2 of the config: samples/s and ms per step of the last window agree to the logging's rounding
    assert r["samples_per_s"] == pytest.approx(2 * 1000.0 / r["step_ms"], rel=0.3)


def test_side_by_side_runs_each_train_and_their_samples_per_s_add_up(roots) -> None:
    r = train_speed(ROOT / "configs/synthetic/lyft2nusc_dt.yaml", roots, iters=3, threads=1, processes=2)
    assert r["processes"] == 2 and len(r["per_process"]) == 2 and all(v > 0 for v in r["per_process"])
    assert r["samples_per_s"] == pytest.approx(sum(r["per_process"]))
    rows = cpu_step_rows(roots, iters=2, threads=1, levers=(("bad key", ("train.no_such_key=1",)),), processes=2)
    assert len(rows) == 2 and all("2 runs side by side x 1 threads, summed" in name for name, _, _ in rows)  # refused before any run
    with pytest.raises(ValueError, match="processes must be >= 1"):
        train_speed(ROOT / "configs/synthetic/lyft2nusc_dt.yaml", roots, iters=2, threads=1, processes=0)


def test_a_failing_lever_gives_an_error_row(roots) -> None:
    rows = cpu_step_rows(roots, iters=2, threads=1, levers=(("bad key", ("train.no_such_key=1",)),))
    assert [r[1] for r in rows] == ["error", "error"]  # DT and DG
    assert all("bad key" in r[0] and "no_such_key" in r[2] for r in rows)
    with pytest.raises(ConfigError, match="no_such_key"):  # before a process starts
        train_speed(ROOT / "configs/synthetic/lyft2nusc_dt.yaml", [*roots, "train.no_such_key=1"], iters=2, threads=1)


def test_repeats_report_medians_and_the_spread(roots) -> None:
    rows = cpu_step_rows(roots, iters=2, threads=1, levers=select_levers("defaults"), repeats=2)
    by = {(r[0].split(":")[0][9:11], r[1]): r[2] for r in rows}  # ("DT" | "DG", metric) -> value
    assert all("median of 2 runs" in r[0] for r in rows)
    for case in ("DT", "DG"):
        lo, hi = (float(v) for v in by[(case, "step_ms min / max")].split(" / "))
        assert lo <= by[(case, "step_ms")] <= hi


def test_select_levers_by_name_in_order_and_refuses_unknown_names() -> None:
    assert select_levers("") == LEVERS
    assert [n for n, _ in select_levers("AMP bf16 (changes numbers),defaults")] == ["defaults", "AMP bf16 (changes numbers)"]
    with pytest.raises(ValueError, match="no such lever"):
        select_levers("defaults,no such lever")


def test_dt_runs_leave_out_the_dg_losses_compile_and_skip_a_lever_made_of_it_alone() -> None:
    levers = dict(LEVERS)
    every = levers["all of them (the fastest options on)"]
    assert COMPILE_LOSSES in every and case_overrides("DG", every) == tuple(every)
    assert case_overrides("DT", every) == tuple(o for o in every if o != COMPILE_LOSSES)
    assert case_overrides("DT", levers["compile_losses inductor (DG)"]) is None
    assert case_overrides("DT", levers["defaults"]) == ()
