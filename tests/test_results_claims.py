"""The claims section (udga.results.claims, udga.results.verdicts): the two-level verdict over the common seeds at
equal steps, the scene-only interval beside it, the Closed Gap against its goals, the levers and the depth-ratio goal,
rendered from a released_<task> file."""

from __future__ import annotations

import numpy as np
import pytest

from udga.evaluation.bootstrap import seed_scene_means
from udga.results.claims import LEVERS, changed_verdicts, claim_rows, claims_markdown, lever_rows, ratio_goal_rows
from udga.results.verdicts import compare, gap_comparison, old_verdict, verdict

DRAWS = 40
DT, DT_LONG, DG_REL = "Direct Transfer", "DT, the released recipe's steps", "DG (released recipe)"


def record(row: str, seed: int, target: float, source: float = 0.3, spread: float = 0.0, abs_rel: float = 0.2,
           steps: int = 720) -> dict:
    """A results record whose bootstrap draws are ``target + spread * k`` for k in -1, 0, 1 (evenly cycled)."""
    def domain(nds: float) -> dict:
        draws = [nds + spread * ((k % 3) - 1) for k in range(DRAWS)]
        return {"nds_star": nds, "mAP": nds, "mATE": 0.5, "mASE": 0.2, "mAOE": 1.0, "depth_abs_rel": abs_rel,
                "draws": {"nds_star": draws, "mAP": draws, "depth_abs_rel": [abs_rel] * DRAWS}, "fingerprint": "f"}
    return {"row": row, "seed": seed, "steps": steps, "target": domain(target), "source": domain(source)}


def row_of(text: str, start: str) -> list[str]:
    line = next(x for x in text.splitlines() if x.startswith(start))
    return [c.strip() for c in line.strip("|").split(" | ")]


@pytest.mark.parametrize("lo, hi, higher, seeds, word", [
    (0.01, 0.05, True, 5, "reproduced"), (-0.05, -0.01, True, 5, "reversed"), (-0.01, 0.05, True, 5, "not resolved"),
    (-0.05, -0.01, False, 5, "reproduced"), (0.01, 0.05, False, 5, "reversed"), (0.01, 0.05, True, 4, "indication: reproduced")])
def test_the_verdict_follows_the_protocol(lo, hi, higher, seeds, word) -> None:
    assert verdict(lo, hi, higher, seeds) == word


def test_the_two_level_draw_is_hand_computed() -> None:
    """Two seeds, three draws: the generator's seed picks are (1, 1), (1, 0), (0, 0), so draw 0 is seed 1's draw 0
    (10), draw 1 the mean of seed 1's and seed 0's draw 1 ((20 + 2) / 2), draw 2 seed 0's draw 2 (3). A second array
    shares the picks, so a difference pairs."""
    a, b = seed_scene_means([[1, 2, 3], [10, 20, 30]], [[0, 0, 0], [1, 1, 1]])
    assert a.tolist() == [10.0, 11.0, 3.0] and b.tolist() == [1.0, 0.5, 0.0]
    with pytest.raises(ValueError, match="shapes differ"):
        seed_scene_means([[1, 2]], [[1, 2, 3]])


def test_the_scene_only_interval_excludes_zero_where_the_two_level_one_does_not() -> None:
    """Five seeds without scene noise, DG - DT per seed +0.10, -0.02, -0.02, +0.05, -0.03: the pooled scenes give
    [+0.016, +0.016] (the old rule: reproduced, 2 of 5 agree); resampling the seeds spans 0: not resolved."""
    diffs = (0.10, -0.02, -0.02, 0.05, -0.03)
    rows = [record(DT, s, 0.20) for s in range(5)] + [record("DG", s, 0.20 + d) for s, d in enumerate(diffs)]
    c = compare(rows, "DG", DT, "nds_star", "target")
    assert c.scene == pytest.approx((0.016, 0.016)) and c.point == pytest.approx(0.016)
    assert c.two_level[0] < 0 < c.two_level[1]
    assert c.sd == pytest.approx(float(np.std(diffs, ddof=1)))
    half = 2.7764451 * float(np.std(diffs, ddof=1)) / np.sqrt(5)  # Student's t at 97.5 %, 4 degrees of freedom
    assert c.t_interval == pytest.approx((0.016 - half, 0.016 + half))
    assert verdict(*c.two_level, True, 5) == "not resolved" and old_verdict(c, True) == "reproduced (2 of 5 agree)"
    body = claim_rows(rows)
    assert body[0][:4] == ["DG beats DT at equal steps (target NDS*)", "paper text", "720 / 720", "not resolved (5 seeds)"]
    assert changed_verdicts(body[:1]) == [
        "DG beats DT at equal steps (target NDS*) (paper text): reproduced (2 of 5 agree) -> not resolved (5 seeds)"]


def test_both_intervals_agree_when_every_seed_does() -> None:
    """Per seed +0.02 .. +0.06 with scene noise 0.005: both intervals exclude 0, and no verdict changes."""
    rows = [record(DT, s, 0.20, spread=0.005) for s in range(5)]
    rows += [record("DG", s, 0.22 + 0.01 * s, spread=0.005) for s in range(5)]
    c = compare(rows, "DG", DT, "nds_star", "target")
    assert c.two_level[0] > 0 and c.scene[0] > 0 and c.per_seed == pytest.approx((0.02, 0.03, 0.04, 0.05, 0.06))
    assert c.two_level[0] <= c.scene[0] and c.two_level[1] >= c.scene[1]  # the seeds' spread only widens it
    body = claim_rows(rows)
    assert body[0][3] == "reproduced (5 seeds)" and body[0][-1] == "reproduced" and changed_verdicts(body) == []


def test_a_claim_pairs_the_common_seeds_only() -> None:
    """DG has seeds 0-2 at +0.05 over DT; DT lacks seed 2, whose DG record (far below) must not enter."""
    rows = [record(DT, s, 0.20) for s in (0, 1)] + [record("DG", 0, 0.25), record("DG", 1, 0.25), record("DG", 2, 0.00)]
    c = compare(rows, "DG", DT, "nds_star", "target")
    assert c.seeds == (0, 1) and c.point == pytest.approx(0.05) and c.two_level == pytest.approx((0.05, 0.05))
    assert compare(rows, DG_REL, DT, "nds_star", "target") is None


def test_the_claim_reads_the_reference_at_equal_steps_and_refuses_without_one() -> None:
    """The released recipe (1440 steps) meets DT at 1440 (+0.010), not DT at 720 (+0.050); with no DT at 1440 the
    claim is refused, while the budget claim compares the 720-step DT and says so."""
    rows = [record(DT, s, 0.20) for s in range(5)] + [record(DG_REL, s, 0.25, steps=1440) for s in range(5)]
    long = [record(DT_LONG, s, 0.24, steps=1440) for s in range(5)]
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows + long}])
    got = row_of(text, "| DG beats DT at equal steps")
    assert got[1:5] == ["released code", "1440 / 1440", "reproduced (5 seeds)", "+0.010 ± 0.000"]
    got = row_of(text, "| budget: DG beats DT trained half the steps")
    assert got[2:5] == ["1440 / 720", "reproduced (5 seeds)", "+0.050 ± 0.000"]
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    got = row_of(text, "| DG beats DT at equal steps")
    assert got[2] == f"refused: no reference at equal steps ({DT} 1440 / 720)" and got[3:] == ["-"] * 7
    assert row_of(text, "| L_ov adds to the released recipe")[2] == "not run"


def test_the_gap_against_its_goals() -> None:
    """DT 0.2, Oracle 0.4, UDGA 0.35: 75 % of the gap, above the 50 % goal and below 90 % with every draw."""
    rows = [record(name, s, v, steps=120 if name.startswith("UDGA") else 720) for s in range(5) for name, v in
            ((DT, 0.2), ("Oracle", 0.4), ("UDGA 5% on DG", 0.35), ("DG", 0.25))]
    c = gap_comparison(rows, "UDGA 5% on DG", DT, "Oracle")
    assert c.point == pytest.approx(75.0) and c.two_level == pytest.approx((75.0, 75.0)) and c.steps == (120, 720, 720)
    body = [b for b in claim_rows(rows) if b[0].startswith("UDGA 5 % on that DG closes")]
    assert [b[3] for b in body] == ["reached (5 seeds)", "not reached (5 seeds)"] and body[0][4] == "+75.0 ± 0.0"
    assert not [b for b in claim_rows([r for r in rows if not r["row"].startswith("UDGA")]) if b[0].startswith("UDGA")]


def test_udga_against_adapter_needs_equal_steps() -> None:
    rows = [record("UDGA 5% on DG", s, 0.30, steps=120) for s in range(5)]
    rows += [record("Adapter 5% on DG", s, 0.28, steps=120) for s in range(5)] + [record("DG", s, 0.2) for s in range(5)]
    body = {b[0]: b for b in claim_rows(rows)}
    assert body["UDGA 5 % beats Adapter 5 % on that DG (target NDS*)"][3] == "reproduced (5 seeds)"
    rows[-6]["steps"] = 240  # Adapter's seed 4: its seeds' steps are mixed, so unknown
    body = {b[0]: b for b in claim_rows(rows)}
    assert body["UDGA 5 % beats Adapter 5 % on that DG (target NDS*)"][2] == "refused: steps differ (120 / ?)"


def test_the_depth_ratio_goal_reads_target_over_source_per_camera() -> None:
    """Two cameras; target / source ratios 1.05 and 1.2 (seed 0), 1.07 and 1.0 (seed 1): means 1.06 and 1.10, so
    within 10 %; the DT row's second camera at 1.32 / 1.1 = 1.2 misses it. Rows outside RATIO_ROWS are not read."""
    def with_ratios(rec: dict, src: list, tgt: list) -> dict:
        rec["source"]["depth_median_ratio"], rec["target"]["depth_median_ratio"] = src, tgt
        rec["source"]["cameras"] = rec["target"]["cameras"] = ["CAM_FRONT", "CAM_BACK"]
        return rec
    rows = [with_ratios(record("DT + focal", 0, 0.2), [1.0, 1.0], [1.05, 1.2]),
            with_ratios(record("DT + focal", 1, 0.2), [1.0, 1.2], [1.07, 1.2]),
            with_ratios(record(DT, 0, 0.2), [1.0, 1.1], [0.95, 1.32]),
            with_ratios(record("DG", 0, 0.2), [1.0, 1.0], [3.0, 3.0])]
    got = {r[0]: r[1:] for r in ratio_goal_rows(rows)}
    assert got == {"DT + focal": ["1.06 to 1.10", "indication: yes", "2"], DT: ["0.95 to 1.20", "indication: no", "1"]}
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "| DT + focal | 1.06 to 1.10 | indication: yes | 2 |" in text


def test_a_lever_is_the_row_with_it_minus_the_row_without_it_at_equal_steps() -> None:
    """The released recipe 0.25 against 0.22 without L_d (+0.030: the lever helps) and its AbsRel 0.2 against 0.1
    (the lever hurts depth: reversed); the yaw copies' row trained half the steps: refused. Levers whose rows are
    missing are left out."""
    rows = [record(DG_REL, s, 0.25, steps=1440) for s in range(5)]
    rows += [record("released recipe without L_d", s, 0.22, abs_rel=0.1, steps=1440) for s in range(5)]
    rows += [record("released recipe without yaw copies, as many steps", s, 0.22, steps=720) for s in range(5)]
    got = lever_rows(rows)
    assert [g[:4] for g in got[:3]] == [["LiDAR depth L_d", "target NDS*", "1440 / 1440", "reproduced (5 seeds)"],
                                        ["LiDAR depth L_d", "source NDS*", "1440 / 1440", "not resolved (5 seeds)"],
                                        ["LiDAR depth L_d", "target depth AbsRel", "1440 / 1440", "reversed (5 seeds)"]]
    assert got[3][:3] == ["yaw copies (against the row without them, at equal steps)", "target NDS*",
                          "refused: steps differ (1440 / 720)"] and len(got) == 6
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "| LiDAR depth L_d | target NDS* | 1440 / 1440 | reproduced (5 seeds) | +0.030 ± 0.000 |" in text


def test_the_levers_name_the_released_stages_rows() -> None:
    from udga.results.rows import LABELS

    assert {row.label for _, with_, without in LEVERS for row in (with_, without)} <= set(LABELS)


def test_the_section_renders_from_a_released_file_only() -> None:
    rows = [record(DT, 0, 0.2), record("DG", 0, 0.18)]
    assert claims_markdown([{"table": "main_lyft2nusc", "rows": rows}]) == ""
    text = claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}])
    assert "### lyft2nusc" in text and "| indication: reversed (1 seed) | -0.020 ± 0.000 |" in text


def test_the_best_dg_is_chosen_on_the_source_val_and_read_against_the_strongest_dt() -> None:
    """The recipe + scaled camera vector has the higher source NDS* over the common seeds (its lower target does not
    matter), so it is the best DG; it is compared with the strongest DT at its steps."""
    from udga.results.claims import best_dg

    scaled = "released recipe + scaled camera vector"
    rows = [record(DG_REL, s, 0.26, source=0.30, steps=1440) for s in range(5)]
    rows += [record(scaled, s, 0.24, source=0.31, steps=1440) for s in range(5)]
    rows += [record("DT + focal, scaled camera vector, the released recipe's steps", s, 0.23, steps=1440) for s in range(5)]
    assert best_dg(rows).label == scaled and best_dg(rows[:5]) is None
    got = row_of(claims_markdown([{"table": "released_lyft2nusc", "task": "lyft2nusc", "rows": rows}]), "| the best DG")
    assert got[1:4] == [f"best DG: {scaled}", "1440 / 1440", "reproduced (5 seeds)"] and got[4] == "+0.010 ± 0.000"
