"""The steps curve (udga.results.schedule): per series the source and target NDS* by optimizer steps, the source
gain per doubling, the steps at which a schedule converges, and its figure with the points beside it."""

from __future__ import annotations

import json

import pytest

from udga.results.schedule import chosen_steps, curve, schedule_markdown

DT_ROWS = ("DT + focal, scaled camera vector", "DT + focal, scaled camera vector, the released recipe's steps",
           "DT + focal, scaled camera vector, 2880 steps")


def rec(row: str, seed: int, steps: int, source: float, target: float) -> dict:
    return {"row": row, "seed": seed, "steps": steps, "source": {"nds_star": source}, "target": {"nds_star": target}}


ROWS = [rec(DT_ROWS[0], s, 720, 0.30 + 0.01 * s, 0.20) for s in range(2)]
ROWS += [rec(DT_ROWS[1], s, 1440, 0.33 + 0.01 * s, 0.22) for s in range(2)]
ROWS += [rec(DT_ROWS[2], s, 2880, 0.333 + 0.01 * s, 0.23) for s in range(2)]
ROWS += [rec("DG (released recipe), 720 steps", 0, 720, 0.30, 0.21), rec("DG (released recipe)", 0, 1440, 0.33, 0.25)]


def test_the_curve_and_where_it_converges() -> None:
    """The strongest DT gains +0.030 from 720 to 1440 steps and +0.003 from 1440 to 2880: converged at 1440; the
    released recipe gains +0.030 at its last doubling: not converged within the steps run."""
    c = curve(ROWS)
    assert [s for s, _ in c["strongest DT"]] == [720, 1440, 2880]
    assert c["strongest DT"][1][1]["source"] == pytest.approx((0.335, 0.00707, 2), abs=1e-5)
    assert chosen_steps(c["strongest DT"]) == (1440, "converged at 1440 steps (doubling gains +0.003 source NDS*, 2 common "
                                                     "seeds)")
    assert chosen_steps(c["DG (released recipe)"]) == (None, "not converged within the steps run (up to 1440)")
    text = schedule_markdown({"rows": ROWS})
    assert "| strongest DT | 1440 | 0.335 ± 0.007 | 0.220 ± 0.000 | +0.030 (2 seeds) | 2 |" in text
    assert "| DG (released recipe) | 1440 | 0.330 (1 seed) | 0.250 (1 seed) | +0.030 (1 seed) | 1 |" in text
    assert schedule_markdown({"rows": ROWS[:2]}) == ""  # one point per series: no curve yet
    assert chosen_steps(c["strongest DT"][:1]) == (None, "no doubling of its steps run yet")


def test_the_figure_and_its_points(tmp_path) -> None:
    from udga.results.figures import write_plots

    (png,) = write_plots([{"table": "released_lyft2nusc", "rows": ROWS}], tmp_path)
    points = json.loads(png.with_suffix(".json").read_text())["series"]
    assert png.name == "released_lyft2nusc_fig_steps.png" and png.stat().st_size > 1000
    assert [p[0] for p in points["strongest DT, target"]] == [720, 1440, 2880]
    assert points["DG (released recipe), source"][1][1] == pytest.approx(0.33)


def test_the_gain_pairs_the_common_seeds() -> None:
    """720 steps on seeds 0-2 (source 0.30, 0.34, 0.38: mean 0.34) against 1440 on seed 0 only (0.32): the gain is
    seed 0's +0.020, not the means' -0.020."""
    rows = [rec(DT_ROWS[0], s, 720, 0.30 + 0.04 * s, 0.2) for s in range(3)] + [rec(DT_ROWS[1], 0, 1440, 0.32, 0.2)]
    (a, pa), (b, pb) = curve(rows)["strongest DT"]
    from udga.results.schedule import gain

    assert gain(pa, pb) == pytest.approx((0.02, 1))
