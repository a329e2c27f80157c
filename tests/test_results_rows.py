"""The released stage's rows (udga.results.rows): one description per row, which the stage trains and the claims
read. The committed records were trained from the same folders and overrides that the rows resolve to today."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from udga.experiments.released import RELSELECT, _focal_overrides
from udga.results import claims
from udga.results.rows import ADAPT_ROWS, DG_RELEASED, DT_FOCAL_SCALED, LABELS, RELEASED, ROWS, Row, row_named

ROOT = Path(__file__).resolve().parents[1]


def test_a_row_resolves_its_folder_and_overrides_in_order() -> None:
    focal = ["model.depth_normalization=focal", "model.depth_focal_constant=62"]
    assert DG_RELEASED.run_folder(1.0) == "dg_official_ov1" and DT_FOCAL_SCALED.run_folder(1.0) == "dt_focal_scaled"
    assert DG_RELEASED.resolved_overrides(focal, 0.2) == ["loss.overlap_weight=0.2"]
    assert DT_FOCAL_SCALED.resolved_overrides(focal, 0.2) == ["model.depthnet.camera_norm=scaled", *focal]
    row = Row("x", "x", "dg_official", ("a=1",), focal=True, chosen_ov=True)
    assert row.resolved_overrides(focal, 5.0) == ["a=1", *focal, "loss.overlap_weight=5"]
    assert ADAPT_ROWS["udga_5pct"].label(DG_RELEASED.label) == "UDGA 5% on DG (released recipe)"


def test_every_row_has_its_config_on_both_tasks() -> None:
    for row in ROWS.values():
        for task in ("lyft2nusc", "nusc2nusc_height"):
            assert (ROOT / f"configs/synthetic/{task}_{row.config}.yaml").is_file(), (row, task)
    assert len(LABELS) == len(ROWS)


def test_the_committed_records_were_trained_as_the_rows_resolve() -> None:
    """Golden: every trained record of the released files ran the row's config, folder and overrides (the
    overrides between the seed and --auto-resume), at one of the λ_ov candidates."""
    checked = 0
    for path in sorted((ROOT / "results/synthetic").glob("released_*.json")):
        data = json.loads(path.read_text())
        focal = _focal_overrides(data["task"])
        for rec in data["rows"]:
            if rec["row"] not in LABELS:
                continue
            row, argv = LABELS[rec["row"]], rec["argv"]
            assert argv[1] == f"configs/synthetic/{data['task']}_{row.config}.yaml", rec["row"]
            folder = Path(rec["work_dir"]).name
            weights = [w for w in RELSELECT if row.run_folder(w) == folder]
            assert weights, (rec["row"], folder)
            seed_at = next(i for i, a in enumerate(argv) if a.startswith("train.seed="))
            static = row.resolved_overrides(focal, weights[0])
            got = argv[seed_at + 1:-1]
            assert (got[:len(static)] if row.stage_chosen else got) == static, (path.name, rec["row"])
            checked += 1
    assert checked > 50


def test_a_claim_on_a_row_no_stage_defines_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"no row of the released stage is labelled 'DG \(typo\)'"):
        row_named("DG (typo)")
    with pytest.raises(ValueError, match="differs from the released stage's row"):
        claims._check_rows([Row("dt", "Direct Transfer", "dt", ("train.epochs=3",))])
    claims._check_rows(list(RELEASED))


def test_every_adaptation_row_has_a_batch_its_split_fills() -> None:
    """The synthetic target's train split has 144 frames: 5 % is 7 frames, 1 % one frame. A row whose batch is larger
    than its split's frames would stop at its first step ("smaller than one step"), so UDGA 1 % trains with a batch
    of 1, as the main table's UDGA 1 % does."""
    from udga.data.splits import _draw, parse_fraction
    from udga.engine.schema import load_config
    from udga.results.rows import ADAPT_ROWS, BEST_ADAPT_ROWS

    frames = [f"frame{i}" for i in range(144)]
    for a in (*ADAPT_ROWS.values(), *BEST_ADAPT_ROWS.values()):
        batch = load_config(f"configs/synthetic/lyft2nusc_{a.method}.yaml", list(a.overrides)).data.batch_size
        assert len(_draw(frames, parse_fraction(a.split), 0)) >= batch, a.name
