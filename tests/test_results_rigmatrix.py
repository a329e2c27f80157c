"""The train-rig x test-rig matrix (udga.results.rigmatrix, udga/data/synthetic/rig_files): cells as means over
seeds, the depth ratio read against the model's own rig, each model's mean, worst rig and Rig Variance, the section and
its heatmap; and the derived test rigs."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from udga.data.synthetic.rigs import load_rig
from udga.results.rigmatrix import GOAL_MODELS, goal_rows, matrix, rigmatrix_markdown, summary


def rec(model: str, rig: str, seed: int, nds: float, ratios: list) -> dict:
    return {"row": f"{model} | lyft -> {rig}", "model": model, "train_rig": "lyft", "rig": rig, "seed": seed,
            "target": {"nds_star": nds, "depth_median_ratio": ratios}}


ROWS = [rec("DT", "lyft", 0, 0.30, [1.0, 1.0, 1.2]), rec("DT", "lyft", 1, 0.32, [1.0, 1.1, 1.1]),
        rec("DT", "nusc", 0, 0.20, [0.8, 0.8, 0.9]), rec("DT", "nusc", 1, 0.24, [1.1, 1.1, 1.1]),
        rec("DT", "waymo", 0, 0.10, [1.3, 1.3]), rec("DT", "waymo", 1, 0.12, [None, None])]


def test_the_cells_are_seed_means_and_the_ratio_is_against_the_own_rig() -> None:
    """DT on nusc: NDS* (0.20 + 0.24) / 2; ratio: seed 0 median 0.8 over its lyft median 1.0, seed 1 1.1 / 1.1:
    (0.8 + 1.0) / 2. On waymo seed 1 has no depth, so the cell has no ratio."""
    m = matrix(ROWS)[("lyft", "DT")]
    assert m["nusc"]["nds"] == pytest.approx(0.22) and m["nusc"]["ratio"] == pytest.approx(0.9)
    assert m["lyft"]["ratio"] == pytest.approx(1.0) and m["waymo"]["ratio"] is None and m["waymo"]["seeds"] == 2
    s = summary(m)
    assert s["mean"] == pytest.approx((0.31 + 0.22 + 0.11) / 3) and (s["worst_rig"], s["worst"]) == ("waymo", 0.11)
    assert s["rig_variance"] == pytest.approx(statistics.stdev([0.31, 0.22, 0.11]))


def test_the_section_and_the_heatmap(tmp_path) -> None:
    import cv2

    from udga.results.figures import write_plots

    table = {"table": "rigmatrix", "kind": "rigmatrix", "title": "Train rig x test rig", "rows": ROWS}
    text = rigmatrix_markdown([table, {"table": "main", "kind": "main", "rows": ROWS}])
    assert text.count("## Train rig x test rig") == 1
    assert "| DT | lyft | 0.310 / 1.00 | 0.220 / 0.90 | 0.110 | 0.213 | 0.110 (waymo) | 0.100 | 2 |" in text
    assert rigmatrix_markdown([{**table, "rows": []}]) == ""
    (png,) = write_plots([table], tmp_path)
    img = cv2.imread(str(png))
    assert png.name == "rigmatrix_fig_heatmap.png" and img.shape[0] > 80 and img.shape[1] > 3 * 84
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3  # coloured cells, not a blank page


def _goal_rows(ours_worst: float, seeds=(0, 1, 2)) -> list:
    """The four goal models on two rigs: the baselines steady at 0.3 / 0.2; ours at 0.4 and ``ours_worst``."""
    out = []
    for seed in seeds:
        for m, (own, other) in zip(GOAL_MODELS, ((0.3, 0.2), (0.3, 0.25), (0.3, 0.22), (0.4, ours_worst))):
            out += [rec(m, "lyft", seed, own, [1.0]), rec(m, "nusc", seed, other, [1.0])]
    return out


def test_the_goal_names_the_best_worst_rig_and_the_steadiest_model() -> None:
    """Ours at 0.4 / 0.34: its worst 0.34 beats the baselines' best worst 0.25, but its sd (0.042) is above the
    second model's (0.035; the others 0.071, 0.057): not both, so not met. At 0.4 / 0.38 (sd 0.014) ours wins both."""
    (row,) = goal_rows(_goal_rows(0.38))
    assert row[0] == "lyft" and row[1].startswith(GOAL_MODELS[3]) and row[2].startswith(GOAL_MODELS[3])
    assert row[3:] == ["yes", "0, 1, 2"]
    (row,) = goal_rows(_goal_rows(0.34))
    assert row[1] == f"{GOAL_MODELS[3]} (0.340)" and row[2] == f"{GOAL_MODELS[1]} (0.035)" and row[3] == "no"


def test_the_goal_compares_only_the_seeds_all_four_have() -> None:
    """A seed where ours misses a rig is left out for every model; with two seeds left the verdict is an
    indication; without ours at all the train rig is not run."""
    rows = [r for r in _goal_rows(0.38) if not (r["model"] == GOAL_MODELS[3] and r["seed"] == 2 and r["rig"] == "nusc")]
    rows.append(rec(GOAL_MODELS[0], "nusc", 2, 0.9, [1.0]))  # a duplicate of seed 2 that must not count either
    (row,) = goal_rows(rows)
    assert row[3:] == ["indication: yes", "0, 1"]
    (row,) = goal_rows([r for r in rows if r["model"] != GOAL_MODELS[3]])
    assert row[1] == "not run" and GOAL_MODELS[3] in row[4]


def test_the_derived_test_rigs() -> None:
    nusc = {c.name: c for c in load_rig("nusc").cameras}
    low, suv, yaw = (load_rig(n) for n in ("nusc_low", "nusc_suv", "nusc_yaw10"))
    for c in low.cameras:
        assert c.z == pytest.approx(nusc[c.name].z - 0.4)
    for c in suv.cameras:
        assert (c.z, c.pitch) == pytest.approx((nusc[c.name].z + 0.9, nusc[c.name].pitch + 3.0))
    turned = {c.name: c.yaw - nusc[c.name].yaw for c in yaw.cameras}
    assert turned["CAM_FRONT"] == 0 and turned["CAM_FRONT_LEFT"] == 10 and turned["CAM_BACK_RIGHT"] == -10
    four = load_rig("nusc_4cam")
    assert [c.name for c in four.cameras] == [n for n in nusc if n in ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK")]


def test_a_subset_naming_a_missing_camera_is_refused(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nbase: nusc\nkeep: [CAM_FRONT, CAM_TOP]\n")
    with pytest.raises(ValueError, match=r"keep names cameras the base rig lacks \['CAM_TOP'\]"):
        load_rig(bad)
    bad.write_text("name: bad\nkeep: [CAM_FRONT]\ncameras: []\n")
    with pytest.raises(ValueError, match="keep needs a base rig"):
        load_rig(bad)
