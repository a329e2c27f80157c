"""The claims table (udga.results.claims): verdicts from paired intervals over the common seeds, the Closed Gap
against the goal, and the section rendered from a released_<task> file."""

from __future__ import annotations

import pytest

from udga.results.claims import LEVERS, claim_cell, claims_markdown, gap_cell, lever_rows, ratio_goal_rows, verdict

DRAWS = 40


def record(row: str, seed: int, target: float, source: float = 0.3, spread: float = 0.0, abs_rel: float = 0.2) -> dict:
    """A results record whose bootstrap draws are ``target + spread * k`` for k in -1, 0, 1 (evenly cycled)."""
    def domain(nds: float) -> dict:
        draws = [nds + spread * ((k % 3) - 1) for k in range(DRAWS)]
        return {"nds_star": nds, "mAP": nds, "mATE": 0.5, "mASE": 0.2, "mAOE": 1.0, "depth_abs_rel": abs_rel,
                "draws": {"nds_star": draws, "mAP": draws, "depth_abs_rel": [abs_rel] * DRAWS}, "fingerprint": "f"}
    return {"row": row, "seed": seed, "target": domain(target), "source": domain(source)}


@pytest.mark.parametrize("lo, hi, higher, seeds, word", [
    (0.01, 0.05, True, 3, "reproduced"), (-0.05, -0.01, True, 3, "reversed"), (-0.01, 0.05, True, 3, "not resolved"),
    (-0.05, -0.01, False, 3, "reproduced"), (0.01, 0.05, False, 3, "reversed"), (0.01, 0.05, True, 2, "indication: reproduced")])
def test_the_verdict_follows_the_protocol(lo, hi, higher, seeds, word) -> None:
    assert verdict(lo, hi, higher, seeds) == word


def test_a_claim_pairs_the_common_seeds_only() -> None:
    """DG has seeds 0-2 at +0.05 over DT; DT lacks seed 2, whose DG record (far below) must not enter the mean."""
    rows = [record("Direct Transfer", s, 0.20) for s in (0, 1)] + [record("DG", 0, 0.25), record("DG", 1, 0.25),
                                                                 record("DG", 2, 0.00)]
    assert claim_cell(rows, "DG", "Direct Transfer", "nds_star", "target", True) == \
        "indication: reproduced: +0.050 [+0.050, +0.050] (2 seeds)"
    assert claim_cell(rows, "DG (released recipe)", "Direct Transfer", "nds_star", "target", True) == "not run"


def test_a_claim_reads_the_paired_interval() -> None:
    """Equal means with opposite-phase draws: the paired difference spans 0 (not resolved); lower AbsRel is better."""
    rows = [record("Direct Transfer", s, 0.20, spread=0.02) for s in range(3)]
    rows += [{**record("DG", s, 0.20, spread=-0.02, abs_rel=0.1)} for s in range(3)]
    cell = claim_cell(rows, "DG", "Direct Transfer", "nds_star", "target", True)
    assert cell.startswith("not resolved: +0.000 [-0.040, +0.040]")
    assert claim_cell(rows, "DG", "Direct Transfer", "depth_abs_rel", "target", False).startswith("reproduced: -0.100")


def test_the_gap_row_against_the_goal() -> None:
    """DT 0.2, Oracle 0.4, UDGA 0.35: 75 % of the gap, above the 50 % goal with every draw."""
    rows = [record(name, s, v) for s in range(3) for name, v in
            (("Direct Transfer", 0.2), ("Oracle", 0.4), ("UDGA 5% on DG", 0.35))]
    assert gap_cell(rows, "DG") == "reached: +75.0 % [+75.0, +75.0] (3 seeds)"
    assert gap_cell(rows, "DG (released recipe)") == "not run (the source val chose another base)"
    assert gap_cell([r for r in rows if not r["row"].startswith("UDGA")], "DG") == "not run"  # nothing adapted yet


def test_the_section_renders_from_a_released_file_only() -> None:
    rows = [record("Direct Transfer", 0, 0.2), record("DG", 0, 0.18)]
    assert claims_markdown([{"table": "main_lyft2nusc", "rows": rows}]) == ""
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "### lyft2nusc" in text and "indication: reversed: -0.020" in text and "| paper text |" in text


def test_the_depth_ratio_goal_reads_target_over_source_per_camera() -> None:
    """Two cameras; target / source ratios 1.05 and 1.2 (seed 0), 1.07 and 1.0 (seed 1): means 1.06 and 1.10, so
    within 10 %; the DT row's second camera at 1.32 / 1.1 = 1.2 misses it. Rows outside RATIO_ROWS are not read."""
    def with_ratios(rec: dict, src: list, tgt: list) -> dict:
        rec["source"]["depth_median_ratio"], rec["target"]["depth_median_ratio"] = src, tgt
        rec["source"]["cameras"] = rec["target"]["cameras"] = ["CAM_FRONT", "CAM_BACK"]
        return rec
    rows = [with_ratios(record("DT + focal", 0, 0.2), [1.0, 1.0], [1.05, 1.2]),
            with_ratios(record("DT + focal", 1, 0.2), [1.0, 1.2], [1.07, 1.2]),
            with_ratios(record("Direct Transfer", 0, 0.2), [1.0, 1.1], [0.95, 1.32]),
            with_ratios(record("DG", 0, 0.2), [1.0, 1.0], [3.0, 3.0])]
    got = {r[0]: r[1:] for r in ratio_goal_rows(rows)}
    assert got == {"DT + focal": ["1.06 to 1.10", "indication: yes", "2"],
                   "Direct Transfer": ["0.95 to 1.20", "indication: no", "1"]}
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "| DT + focal | 1.06 to 1.10 | indication: yes | 2 |" in text


def test_the_equal_steps_claim_is_read_for_the_released_recipe_only() -> None:
    """The released recipe 0.25 against the long DT's 0.24 (+0.010, 1 seed); the paper text's column shows '-', and
    the recipe the file has no DG row of (ours) gets no column."""
    rows = [record("Direct Transfer", 0, 0.20), record("DT, the released recipe's steps", 0, 0.24),
            record("DG", 0, 0.18), record("DG (released recipe)", 0, 0.25)]
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    line = next(x for x in text.splitlines() if x.startswith("| DG beats DT trained as many steps"))
    assert line.split(" | ")[1:] == ["-", "indication: reproduced: +0.010 [+0.010, +0.010] (1 seed) |"]
    assert "| claim | paper text | released code |\n" in text
    line = next(x for x in text.splitlines() if x.startswith("| DG beats DT + focal with the scaled camera vector"))
    assert line.split(" | ")[1:] == ["-", "not run |"]  # no such DT row yet


def test_a_lever_is_the_row_with_it_minus_the_row_without_it() -> None:
    """The released recipe 0.25 against 0.22 without yaw copies (+0.030: the lever helps) and its AbsRel 0.2 against
    0.1 (the lever hurts depth: reversed); levers whose rows are missing are left out."""
    rows = [record("DG (released recipe)", s, 0.25) for s in range(3)]
    rows += [record("released recipe without yaw copies", s, 0.22, abs_rel=0.1) for s in range(3)]
    got = lever_rows(rows)
    assert got == [["yaw copies", "reproduced: +0.030 [+0.030, +0.030] (3 seeds)",
                    "not resolved: +0.000 [+0.000, +0.000] (3 seeds)", "reversed: +0.100 [+0.100, +0.100] (3 seeds)"]]
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "| yaw copies | reproduced: +0.030" in text


def test_the_levers_name_the_released_stages_rows() -> None:
    from udga.results.rows import LABELS

    assert {row.label for _, with_, without in LEVERS for row in (with_, without)} <= set(LABELS)


def test_a_verdict_that_a_seed_contradicts_says_how_many_seeds_agree() -> None:
    """DG - DT per seed: +0.10, -0.01, -0.01. The pooled draws (no spread) give +0.027 [+0.027, +0.027], which
    excludes 0: reproduced by the protocol, but only one seed agrees, and the cell says so. All seeds agreeing adds
    nothing; a reversed interval is read the same way."""
    rows = [record("Direct Transfer", s, 0.20) for s in range(3)]
    rows += [record("DG", 0, 0.30), record("DG", 1, 0.19), record("DG", 2, 0.19)]
    assert claim_cell(rows, "DG", "Direct Transfer", "nds_star", "target", True) == \
        "reproduced: +0.027 [+0.027, +0.027] (3 seeds, 1 of 3 agree)"
    assert claim_cell(rows, "Direct Transfer", "DG", "nds_star", "target", True) == \
        "reversed: -0.027 [-0.027, -0.027] (3 seeds, 1 of 3 agree)"  # only seed 0 is reversed
    assert claim_cell(rows, "DG", "Direct Transfer", "nds_star", "target", False) == \
        "reversed: +0.027 [+0.027, +0.027] (3 seeds, 1 of 3 agree)"  # lower is better: DG's +0.027 is the reverse
    agreeing = [record("Direct Transfer", s, 0.20) for s in range(3)] + [record("DG", s, 0.21 + 0.01 * s) for s in range(3)]
    assert claim_cell(agreeing, "DG", "Direct Transfer", "nds_star", "target", True) == \
        "reproduced: +0.020 [+0.020, +0.020] (3 seeds)"
    two = [r for r in rows if r["seed"] in (0, 1)]
    assert claim_cell(two, "DG", "Direct Transfer", "nds_star", "target", True) == \
        "indication: reproduced: +0.045 [+0.045, +0.045] (2 seeds, 1 of 2 agree)"
