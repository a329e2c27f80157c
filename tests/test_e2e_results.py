"""docs/results.md is what tools/make_results.py renders from results/synthetic/*.json, and the
table arithmetic (seed mean ± std, Closed Gap and its paired interval) is the hand-computed one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import numpy as np

from udga.results.store import add_record
from udga.results.report import aggregate, closed_gap_intervals, closed_gaps, format_text_table, read_metrics

ROOT = Path(__file__).resolve().parents[1]


def test_results_md_matches_the_json_files() -> None:
    if not list((ROOT / "results" / "synthetic").glob("*.json")):
        pytest.skip("no results files yet")
    proc = subprocess.run([sys.executable, "tools/make_results.py", "render", "--check"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _rec(row: str, seed: int, src: float, tgt: float) -> dict:
    m = lambda v: {"nds_star": v, "mAP": v / 2, "mATE": 0.5, "mASE": 0.2, "mAOE": 0.3, "num_frames": 10}  # noqa: E731
    return {"row": row, "seed": seed, "params": {"trainable": 100, "total": 100}, "source": m(src), "target": m(tgt)}


def test_aggregate_and_closed_gap_by_hand(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    for rec in (_rec("Direct Transfer", 0, 0.5, 0.10), _rec("Direct Transfer", 1, 0.5, 0.20),
                _rec("Oracle", 0, 0.2, 0.55), _rec("UDGA 5%", 0, 0.5, 0.40), _rec("UDGA 5%", 0, 0.5, 0.45)):
        data = add_record(path, rec, {"kind": "main", "task": "x"})
    assert len(data["rows"]) == 4  # the second UDGA seed-0 record replaced the first
    groups = {g["row"]: g for g in aggregate(data["rows"])}
    assert groups["Direct Transfer"]["target"]["nds_star"] == pytest.approx((0.15, 0.05 * 2 ** 0.5))  # mean, std (ddof 1)
    gaps = closed_gaps(list(groups.values()))
    assert gaps["UDGA 5%"] == pytest.approx((0.45 - 0.15) / (0.55 - 0.15) * 100)
    text = format_text_table(data)
    assert "+75.0%" in text and "0.150 ± 0.071" in text


def test_read_metrics_rejects_non_finite(tmp_path: Path) -> None:
    (tmp_path / "metrics_target.json").write_text(json.dumps(
        {"nds_star": float("nan"), "mAP": 0, "mATE": 1, "mASE": 1, "mAOE": 1, "num_frames": 3}))
    with pytest.raises(ValueError, match="non-finite"):
        read_metrics(tmp_path, "target")
    with pytest.raises(FileNotFoundError, match="metrics_source.json"):
        read_metrics(tmp_path, "source")


def _boot(values: list[float], fp: str = "f") -> dict:
    return {"draws": {"nds_star": values}, "fingerprint": fp}


def test_seed_mean_and_paired_closed_gap_intervals_by_hand(tmp_path: Path) -> None:
    """Two DT seeds, one Oracle and one UDGA run with four bootstrap draws each (same split)."""
    recs = [_rec("Direct Transfer", 0, 0.5, 0.10), _rec("Direct Transfer", 1, 0.5, 0.20), _rec("Oracle", 0, 0.2, 0.55),
            _rec("UDGA 5%", 0, 0.5, 0.45)]
    draws = {("Direct Transfer", 0): [0.10, 0.12, 0.08, 0.10], ("Direct Transfer", 1): [0.20, 0.18, 0.22, 0.20],
             ("Oracle", 0): [0.55, 0.50, 0.60, 0.55], ("UDGA 5%", 0): [0.45, 0.40, 0.50, 0.30]}
    for r in recs:
        r["target"].update(_boot(draws[(r["row"], r["seed"])]))
    groups = aggregate(recs)
    by = {g["row"]: g for g in groups}
    dt_mean = [0.15, 0.15, 0.15, 0.15]  # per draw, the mean of the two DT seeds
    assert by["Direct Transfer"]["target"]["draws"]["nds_star"] == pytest.approx(dt_mean)
    gaps = [(m - d) / (o - d) * 100 for m, d, o in zip(draws[("UDGA 5%", 0)], dt_mean, draws[("Oracle", 0)])]
    lo, hi = closed_gap_intervals(groups)["UDGA 5%"]
    assert lo == pytest.approx(np.quantile(gaps, 0.025)) and hi == pytest.approx(np.quantile(gaps, 0.975))
    text = format_text_table({"kind": "main", "rows": recs})
    ci = by["UDGA 5%"]["target"]["ci"]["nds_star"]
    assert f"0.450 [{ci[0]:.3f}, {ci[1]:.3f}]" in text
    recs[1]["target"]["fingerprint"] = "other split"  # seeds scored on different splits: no seed-mean interval
    assert "nds_star" not in {g["row"]: g for g in aggregate(recs)}["Direct Transfer"]["target"]["ci"]


def test_selection_table_puts_the_source_columns_first() -> None:
    recs = [_rec("candidate a", 0, 0.30, 0.10), _rec("candidate b", 0, 0.25, 0.20)]
    recs[0]["source"]["depth_abs_rel"], recs[1]["source"]["depth_abs_rel"] = 1.5, 0.4
    text = format_text_table({"kind": "selection", "rows": recs})
    head = text.splitlines()[0]
    assert head.index("Source NDS*") < head.index("Source depth AbsRel") < head.index("Target NDS*")
    assert "1.500" in text and "0.400" in text and "candidate b" in text


def test_budget_table_and_curves_by_hand(tmp_path: Path) -> None:
    from udga.results.figures import write_plots
    from udga.results.report import curve_points

    recs = []
    for series, x, tgt in (("DT", 1, 0.20), ("DT", 2, 0.22), ("DG", 1, 0.10), ("DG", 2, 0.18), ("DG", 4, 0.30)):
        r = _rec(f"{series} {x}x", 0, 0.4, tgt)
        r.update(series=series, x=x, wall_s=120.0 * x)
        r["target"].update(_boot([tgt - 0.01, tgt, tgt + 0.02, tgt]))
        recs.append(r)
    table = {"table": "budget_t", "kind": "budget", "title": "budget", "rows": recs}
    curves = curve_points(aggregate(recs), "target", "nds_star")
    assert [p[0] for p in curves["DG"]] == [1.0, 2.0, 4.0] and curves["DT"][1][1] == pytest.approx(0.22)
    lo, hi = curves["DG"][2][2:]
    assert lo == pytest.approx(np.quantile([0.29, 0.30, 0.32, 0.30], 0.025)) and hi == pytest.approx(np.quantile([0.29, 0.30, 0.32, 0.30], 0.975))
    lines = format_text_table(table).splitlines()
    assert lines[0].split()[:2] == ["Method", "Budget"] and any(ln.startswith("DG") and " 4x " in ln and "0.300" in ln for ln in lines)
    files = write_plots([table], tmp_path)
    assert [f.name for f in files] == ["budget_t_fig_budget_nds_star.png"]  # no depth metrics in these records
    import cv2

    img = cv2.imread(str(files[0]))
    assert img.shape == (480, 640, 3) and (img < 250).any()


def test_depth_by_range_is_read_and_shown_in_the_ablation_table(tmp_path: Path) -> None:
    full = {"nds_star": 0.2, "mAP": 0.1, "mATE": 1, "mASE": 1, "mAOE": 1, "num_frames": 3, "depth_abs_rel": 0.5,
            "depth_buckets": {"0-15": {"depth_abs_rel": 1.25}, "15-30": {"depth_abs_rel": 0.5}, "30-60": {"depth_abs_rel": None}}}
    (tmp_path / "metrics_target.json").write_text(json.dumps(full))
    m = read_metrics(tmp_path, "target")
    assert m["depth_abs_rel_0-15"] == 1.25 and m["depth_abs_rel_15-30"] == 0.5 and m["depth_abs_rel_30-60"] is None
    rec = _rec("L_ov", 0, 0.3, 0.2)
    rec["target"].update({k: v for k, v in m.items() if k.startswith("depth")})
    text = format_text_table({"kind": "ablation", "rows": [rec]})
    assert "Target AbsRel 0-15 / 15-30 / 30-60 m" in text and "1.25 / 0.50 / -" in text


def test_budget_difference_to_the_reference_is_paired_and_seed_matched() -> None:
    from udga.results.report import paired_difference

    draws = {("DT", 0): [0.20, 0.22, 0.18, 0.20], ("DT", 1): [0.00, 0.01, 0.00, 0.00], ("DG", 0): [0.25, 0.26, 0.24, 0.30]}
    recs = []
    for (series, seed), d in draws.items():
        r = _rec(f"{series} 1x", seed, 0.4, sum(d) / len(d))
        r.update(series=series, x=1)
        r["target"].update(_boot(d))
        recs.append(r)
    by = {g["row"]: g for g in aggregate(recs)}
    diff, lo, hi = paired_difference(by["DG 1x"], by["DT 1x"])  # seed means: DT's includes its collapsed seed 1
    assert diff == pytest.approx(0.2625 - 0.1013, abs=1e-3)
    text = format_text_table({"kind": "budget", "rows": recs})
    matched = [a - b for a, b in zip(draws[("DG", 0)], draws[("DT", 0)])]  # seed 0 against seed 0 only
    want = f"{sum(matched) / 4:+.3f} [{np.quantile(matched, 0.025):+.3f}, {np.quantile(matched, 0.975):+.3f}] (1 seeds)"
    assert want in text and "Target NDS* - DT, paired" in text.splitlines()[0]
    recs[2]["target"]["fingerprint"] = "another split"  # scored on other scenes: no paired interval
    by = {g["row"]: g for g in aggregate(recs)}
    assert paired_difference(by["DG 1x"], by["DT 1x"]) is None


def test_paper_numbers_sit_beside_the_table(tmp_path: Path) -> None:
    paper = {"source": "tab. X", "columns": ["# Params", "NDS*"], "rows": {"Oracle": ["33.5M", "0.635"]}}
    path = tmp_path / "t.json"
    add_record(path, _rec("Direct Transfer", 0, 0.5, 0.1), {"kind": "main", "paper": paper})
    data = add_record(path, _rec("Oracle", 0, 0.2, 0.55))
    lines = format_text_table(data).splitlines()
    assert lines[0].rstrip().endswith("Paper (tab. X): # Params / NDS*")
    assert lines[2].rstrip().endswith("-") and "Direct Transfer" in lines[2]  # a row the paper has not
    assert lines[3].rstrip().endswith("33.5M / 0.635") and "Oracle" in lines[3]
    paper["rows"]["Oracle"] = ["33.5M"]
    with pytest.raises(ValueError, match="row 'Oracle'"):
        format_text_table({**data, "paper": paper})


def test_depth_ratio_columns_divide_target_by_source_per_camera_by_name():
    """Per camera the mean over seeds of target / source median depth ratio, matched by camera name (the target lists
    its cameras in another order), a camera without cells left out of its seed's mean."""
    from udga.results.report import depth_ratio_columns

    src = {"depth_median_ratio": [1.0, 0.5], "cameras": ["CAM_FRONT", "CAM_BACK"]}
    recs = [{"source": src, "target": {"depth_median_ratio": [0.6, 1.2], "cameras": ["CAM_BACK", "CAM_FRONT"]}},
            {"source": src, "target": {"depth_median_ratio": [1.0, None], "cameras": ["CAM_FRONT", "CAM_BACK"]}}]
    head, rows = depth_ratio_columns([{"row": "DT", "records": recs}, {"row": "Oracle", "records": [{"source": src}]}])
    assert head == ["Method", "FRONT", "BACK", "seeds"]
    assert rows == [["DT", "1.10", "1.20", "2"]]
    assert depth_ratio_columns([{"row": "Oracle", "records": [{"source": src}]}]) is None
