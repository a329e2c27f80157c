"""The train-rig x test-rig matrix (udga.results.rigmatrix, udga/data/synthetic/rig_files): cells as means over
seeds, the depth ratio read against the model's own rig, each model's mean, worst rig and Rig Variance, the section and
its heatmap; and the derived test rigs."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from udga.data.synthetic.rigs import load_rig
from udga.results.rigmatrix import matrix, rigmatrix_markdown, summary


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
