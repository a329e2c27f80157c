"""The quickstart's console (udga.experiments.console) and plan (udga.experiments.quickstart): one line per stage,
periodic progress without a terminal, the tools' output in the log (a tool's warning on the console once), the
compact table; the DG recipe the source val split chose, read back from the committed results files."""

from __future__ import annotations

import io
import json
import logging
import re
from pathlib import Path

import pytest

from udga.experiments import console as console_module
from udga.experiments.console import Console, ConsoleSteps, compact_table, setup_console
from udga.experiments.quickstart import DG_RELEASED, SOURCE_VAL_DG, UDGA_BASE, base_model_overrides, quick_rows
from udga.experiments.steps import Steps, StepError
from udga.results.store import read_results_file
from udga.utils import setup_logging

ROOT = Path(__file__).resolve().parents[1]
FAKE_TOOL = """import sys, time
for i in range(1, 6):
    print(f"2026-12-25 05:00:0{i} INFO udga.engine.runlog: step {i}/5 epoch 0 loss 1.0", flush=True)
    time.sleep(0.01)
for _ in range(2):
    print("2026-12-25 05:00:07 WARNING udga.engine.trainer: depth collapse in epoch 0", file=sys.stderr, flush=True)
sys.exit(int(sys.argv[1]))
"""


@pytest.fixture()
def screen(tmp_path: Path, monkeypatch):
    """A console writing to a string (no terminal), progress lines at every update; the log file."""
    monkeypatch.setattr(console_module, "PROGRESS_EVERY_S", 0.0)
    stream = io.StringIO()
    setup_console(tmp_path / "quickstart.log", verbose=False, stream=stream)
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "fake.py").write_text(FAKE_TOOL)
    steps = ConsoleSteps.of(Steps(tmp_path, tmp_path / "data"), Console(tty=False))
    yield steps, stream, tmp_path / "quickstart.log"
    setup_logging()


def test_a_stage_is_one_line_its_progress_periodic_and_the_tool_output_in_the_log(screen) -> None:
    steps, stream, log = screen
    with steps.console.stage("3/6 DT: trained", "step") as st:
        steps.tool("fake", "0")
        st.note = ": target NDS* 0.2"
    with steps.console.stage("3/6 DT: trained again", "step"):
        steps.tool("fake", "0")
    lines = stream.getvalue().splitlines()
    progress = [line for line in lines if "... 3/6 DT: step" in line]
    assert [p.split("step ")[1].split(",")[0] for p in progress[:5]] == [f"{i}/5 ({20 * i} %)" for i in range(1, 6)]
    # the stage's end line: its elapsed seconds (a loaded machine takes one or two), then its note
    assert lines[6].endswith(": target NDS* 0.2") and re.search(r"3/6 DT: trained \(\d+ s\)", lines[6])
    warnings = [line for line in lines if "depth collapse" in line]
    assert warnings == ["  WARNING udga.engine.trainer: depth collapse in epoch 0"]  # 4 printed by the tools: shown once
    assert not [line for line in lines if "INFO udga.engine.runlog" in line]  # per-step lines: the log's
    text = log.read_text()
    assert text.count("INFO udga.engine.runlog: step 3/5") == 2 and "$ " in text and "tools/fake.py 0" in text


def test_a_failing_tool_shows_its_last_lines_and_raises(screen) -> None:
    steps, stream, _ = screen
    with pytest.raises(StepError, match="tools/fake.py 3 exited with status 3"):
        with steps.console.stage("4/6 UDGA", "step"):
            steps.tool("fake", "3")
    out = stream.getvalue()
    assert "tools/fake.py failed (status 3); its last lines:" in out and "step 5/5" in out
    assert "4/6 UDGA (" not in out  # no end line for a stage that failed


def test_verbose_shows_the_tools_lines(tmp_path: Path) -> None:
    stream = io.StringIO()
    setup_console(tmp_path / "q.log", verbose=True, stream=stream)
    try:
        logging.getLogger("udga.quickstart.tool").info("2026-12-25 05:00:01 INFO udga.engine.runlog: step 1/5")
        logging.getLogger("udga.results.files").info("row added")
    finally:
        setup_logging()
    assert "step 1/5" in stream.getvalue() and "INFO udga.results.files: row added" in stream.getvalue()


def test_compact_table_columns_and_row_order() -> None:
    table = read_results_file(ROOT / "results" / "synthetic" / "released_lyft2nusc.json")
    table["rows"] = [r for r in table["rows"] if r["seed"] == 0]
    lines = compact_table(table, ["Direct Transfer", "Oracle", "DG (released recipe)", "UDGA 5% on DG (released recipe)"])
    assert lines[0].split("  ")[0] == "Method" and "Closed Gap [95% CI]" in lines[0] and "Trainable" in lines[0]
    assert [line.split("  ")[0] for line in lines[2:]] == ["Direct Transfer", "Oracle", "DG (released recipe)",
                                                           "UDGA 5% on DG (released recipe)"]
    assert max(len(line) for line in lines) < 120
    udga = lines[-1]
    assert "0.303 [" in udga and "%" in udga  # target NDS* of seed 0 with its interval, its Closed Gap


@pytest.mark.parametrize("task", sorted(SOURCE_VAL_DG))
def test_the_quickstart_dg_is_the_source_val_choice_of_the_committed_files(task: str) -> None:
    results = ROOT / "results" / "synthetic"
    adapted = {r["row"] for r in json.loads((results / f"released_{task}.json").read_text())["rows"]}
    assert f"UDGA 5% on {DG_RELEASED}" in adapted  # the full stage adapted the released recipe: its source val's choice
    sel = json.loads((results / f"relselect_{task}.json").read_text())["rows"]
    best = max(sel, key=lambda r: r["source"]["nds_star"])  # chosen on the source columns
    lam = next(a for a in best["argv"] if a.startswith("loss.overlap_weight="))
    row = next(r for r in quick_rows(task) if r.row == DG_RELEASED)
    assert row.overrides == (lam,) == SOURCE_VAL_DG[task] and row.config == "dg_official"


@pytest.mark.parametrize("task", sorted(UDGA_BASE))
def test_udga_adapts_the_best_dg_of_the_source_val_and_ours_config_is_its_recipe(task: str) -> None:
    """UDGA_BASE names the row that the claims' best_dg reads from the committed five-seed released file (source
    val only), and configs/synthetic/<task>_dg_ours.yaml resolves to the config that every seed of ours trained."""
    from udga.engine.schema import load_config
    from udga.results.claims import best_dg
    from udga.results.rows import OURS

    rows = read_results_file(ROOT / "results" / "synthetic" / f"released_{task}_avx512.json")["rows"]
    assert UDGA_BASE[task] == "DG (ours)" and best_dg(rows) == OURS
    row = next(r for r in quick_rows(task) if r.row == UDGA_BASE[task])
    mine = load_config(f"configs/synthetic/{task}_{row.config}.yaml", [])
    runs = [r for r in rows if r["row"] == OURS.label]
    assert len(runs) == 5
    for rec in runs:
        argv = rec["argv"]
        over = argv[argv.index(f"train.seed={rec['seed']}") + 1:-1]
        trained = load_config(argv[1], [*over, f"train.seed={rec['seed']}"])
        assert trained.model == mine.model and trained.loss == mine.loss and trained.data == mine.data, rec["seed"]


def test_the_adaptation_takes_the_released_bases_model_keys() -> None:
    assert base_model_overrides("lyft2nusc", "dg_official") == [
        "model.depth_normalization=focal", "model.depth_focal_constant=62", "model.depthnet.camera_frame=augmented"]
    assert base_model_overrides("lyft2nusc", "dg") == []
    assert base_model_overrides("nusc2nusc_height", "dg_ours")[3:] == [
        "model.depthnet.camera_norm=scaled", "model.depthnet.geometry_maps=[ground_depth,inverse_focal,plucker]"]


def test_on_a_terminal_a_stage_draws_a_bar_and_prints_no_progress_lines(screen, capsys) -> None:
    steps, stream, _ = screen
    steps.console.tty = True
    with steps.console.stage("4/6 UDGA 5%: adapted", "step") as st:
        steps.tool("fake", "0")
        bar = st.bar
        assert (bar.n, bar.total) == (5, 5)  # the tool's last "step 5/5"
    lines = stream.getvalue().splitlines()
    assert not [line for line in lines if "... 4/6" in line] and "4/6 UDGA 5%: adapted (" in lines[-1]
    assert "4/6 UDGA 5%" in capsys.readouterr().err  # the bar itself, on stderr, named by the stage


def test_the_table_line_names_each_rows_seed() -> None:
    """One seed for every row is said once; mixed seeds (a shipped DT of the median source-val seed) row by row,
    with where the picks are recorded."""
    from udga.experiments.quickstart import _seeds

    table = {"rows": [{"row": "DT", "seed": 0}, {"row": "DG", "seed": 0}]}
    assert _seeds(table, ["DT", "DG"], scratch=False) == "seed 0"
    table["rows"][0]["seed"] = 1
    assert _seeds(table, ["DT", "DG"], scratch=True) == "seeds DT 1, DG 0"
    assert _seeds(table, ["DT", "DG"], scratch=False).endswith("results/synthetic/checkpoints/manifest.json)")
