"""The reproduction's named stages (tools/reproduce.py, udga.experiments): a budget stage at the tiny
preset trains its runs, writes curve rows and reuses them on a rerun; a failing run stops it with that
run's exit code and one line naming the command; the plan's folders and row choice."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from udga.experiments.plan import Plan
from udga.experiments.reproduce import ALL_STAGES, DEFAULT_STAGES, run_stages
from udga.experiments.steps import Steps, finished

ROOT = Path(__file__).resolve().parents[1]
EXTRA = "train.max_iters=2 data.batch_size=1 data.num_workers=0"


def _reproduce(tmp_path: Path, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "tools/reproduce.py", *args, "--data", str(tmp_path / "data"), "--preset", "tiny",
           "--out", str(tmp_path / "results"), "--works", str(tmp_path / "works"), "--qs-work", str(tmp_path / "qs")]
    return subprocess.run(cmd, cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="2"), capture_output=True, text=True,
                          timeout=timeout)


def test_plan_folders_and_rows(tmp_path) -> None:
    plan = Plan(Steps(ROOT, tmp_path), seeds=[0, 3], works=tmp_path / "w", qs_work=tmp_path / "qs", rows="headline,SSF 5%")
    assert plan.first == 0
    assert plan.work_of("lyft2nusc", 0) == tmp_path / "qs"  # the quickstart's four runs
    assert plan.work_of("lyft2nusc", 3) == tmp_path / "w" / "lyft2nusc_seed3"
    assert plan.work_of("nusc2nusc_height", 0) == tmp_path / "w" / "nusc2nusc_height_seed0"
    assert plan.want("SSF 5%") and not plan.want("SSF 1%") and not plan.want("Full FT 5%")
    assert Plan(Steps(ROOT, tmp_path)).want("Adapter 1%")
    assert set(DEFAULT_STAGES) <= set(ALL_STAGES)
    with pytest.raises(ValueError, match="unknown stage.*'mian'"):
        run_stages(plan, ["mian"])


BUDGET = ("--budgets", "1", "2", "--budget-runs", "dt", "--seeds", "1", "--train-scenes", "1", "--extra", EXTRA)


@pytest.fixture(scope="module")
def staged(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One reproduction of the budget and resolution stages (one set of worlds; the budget's 1x DT is the
    resolution's 8x20 DT, trained once)."""
    tmp_path = tmp_path_factory.mktemp("stages")
    return tmp_path, _reproduce(tmp_path, "budget", "resolution", *BUDGET, timeout=1200)


@pytest.mark.slow
def test_budget_stage_trains_adds_curve_rows_and_reuses(staged) -> None:
    tmp_path, proc = staged
    args = ("budget", *BUDGET)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for mult, work in ((1, tmp_path / "works" / "lyft2nusc_seed1"), (2, tmp_path / "works" / "budget2x_seed1")):
        assert finished(work / "dt"), mult
        assert float((work / "dt" / "wall_s.txt").read_text()) >= 0
    assert (tmp_path / "data_b2" / "lyft" / "v1.0-trainval" / "sample.json").is_file()  # one more train scene
    b1 = json.loads((tmp_path / "data" / "lyft" / "v1.0-trainval" / "scene.json").read_text())
    b2 = json.loads((tmp_path / "data_b2" / "lyft" / "v1.0-trainval" / "scene.json").read_text())
    assert len(b2) == len(b1) + 1
    table = json.loads((tmp_path / "results" / "budget_lyft2nusc.json").read_text())
    assert table["kind"] == "budget" and "Budget curve" in table["title"]
    rows = {r["row"]: r for r in table["rows"]}
    assert set(rows) == {"DT (L_d) 1x", "DT (L_d) 2x"}
    assert [(rows[r]["series"], rows[r]["x"], rows[r]["seed"]) for r in sorted(rows)] == [("DT (L_d)", 1.0, 1), ("DT (L_d)", 2.0, 1)]
    assert f"data.source.root={tmp_path / 'data_b2' / 'lyft'}" in rows["DT (L_d) 2x"]["argv"]
    assert "train.max_iters=2" in rows["DT (L_d) 2x"]["argv"]  # --extra reaches every run
    again = _reproduce(tmp_path, *args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "budget 1x seed 1" not in again.stderr and "budget 2x seed 1" not in again.stderr  # nothing retrained
    assert len(json.loads((tmp_path / "results" / "budget_lyft2nusc.json").read_text())["rows"]) == 2
    bad = _reproduce(tmp_path, "ablation", "--seeds", "1", "--extra", f"{EXTRA} train.no_such_key=1")
    assert bad.returncode == 2, bad.stderr[-3000:]  # the failing run's own status
    assert "train.no_such_key" in bad.stderr
    assert "tools/train.py configs/synthetic/lyft2nusc_dg_dovp.yaml" in bad.stderr.splitlines()[-1]


@pytest.mark.slow
def test_resolution_stage_trains_both_depth_maps_on_the_same_seeds(staged) -> None:
    tmp_path, proc = staged
    assert proc.returncode == 0, proc.stderr[-3000:]
    work = tmp_path / "works" / "lyft2nusc_seed1"
    table = json.loads((tmp_path / "results" / "resolution_lyft2nusc.json").read_text())
    rows = {r["row"]: r for r in table["rows"]}
    assert set(rows) == {f"{m}, {c} depth cells" for m in ("DT", "DG") for c in ("8x20", "16x44")}
    assert {r["seed"] for r in rows.values()} == {1}
    for name in ("dt", "dg"):  # 8x20: the main table's own run folder; 16x44: the same config at 128x352
        small, large = rows[f"{name.upper()}, 8x20 depth cells"], rows[f"{name.upper()}, 16x44 depth cells"]
        assert Path(small["work_dir"]) == work / name and Path(large["work_dir"]) == work / f"{name}_128x352"
        sizes = [yaml.safe_load((Path(r["work_dir"]) / "config.yaml").read_text())["data"]["input_size"] for r in (small, large)]
        assert sizes == [[64, 160], [128, 352]]
        assert large["config"] == small["config"] == f"configs/synthetic/lyft2nusc_{name}.yaml"
        assert "depth_abs_rel" in large["target"]


def test_the_released_stage_chooses_the_dg_recipe_on_the_source_val_only(tmp_path) -> None:
    """source_choice: the highest source-val NDS* averaged over the seeds wins, whatever the target says; the
    adaptation overrides carry the released recipe's focal constant."""
    from udga.experiments.released import _focal_overrides, dg_candidates, source_choice

    plan = Plan(Steps(ROOT, tmp_path), seeds=[1, 2], works=tmp_path / "w", qs_work=tmp_path / "qs")
    source = {"dg": (0.30, 0.30), "dg_ovrobust": (0.35, 0.27), "dg_official_ov0.2": (0.32, 0.32)}  # means 0.30, 0.31, 0.32
    for folder, _ in dg_candidates(0.2):
        for seed, nds in zip(plan.seeds, source[folder]):
            run = plan.work_of("lyft2nusc", seed) / folder
            run.mkdir(parents=True)
            (run / "metrics_source.json").write_text(json.dumps({"nds_star": nds}))
            (run / "metrics_target.json").write_text(json.dumps({"nds_star": 0.9 if folder == "dg" else 0.1}))
    assert source_choice(plan, "lyft2nusc", 0.2) == "dg_official_ov0.2"
    assert "model.depth_focal_constant=62" in _focal_overrides("lyft2nusc")


def test_the_released_weight_is_chosen_on_the_source_val_only(tmp_path) -> None:
    """released_weight: every λ_ov candidate is (re)used from its run folder and added to the selection table; the
    best source-val NDS* wins although the target says otherwise, and a tie goes to the released ssl_weight."""
    from udga.experiments.released import RELSELECT, chosen_weight, released_weight
    from udga.results.rows import released_folder
    from udga.results.store import read_results_file

    for source_nds, expected in (((0.30, 0.33, 0.31), RELSELECT[1]), ((0.33, 0.33, 0.30), RELSELECT[0])):
        out = tmp_path / f"out{expected:g}"
        plan = Plan(Steps(ROOT, tmp_path), seeds=[1, 2], works=tmp_path / f"w{expected:g}", qs_work=tmp_path / "qs", out=out)
        for weight, nds in zip(RELSELECT, source_nds):
            _fake_finished_run(plan.work_of("lyft2nusc", 1) / released_folder("dg_official", weight), nds, 0.9 - nds, 1)
        assert released_weight(plan, "lyft2nusc") == expected
        assert chosen_weight(plan, "lyft2nusc") == expected  # read back without training
        rows = read_results_file(out / "relselect_lyft2nusc.json")["rows"]
        assert [r["seed"] for r in rows] == [1, 1, 1] and rows[0]["row"] == "λ_ov 1 (released ssl_weight)"
        fresh = Plan(Steps(ROOT, tmp_path), seeds=[3], works=tmp_path / f"fresh{expected:g}", qs_work=tmp_path / "qs", out=out)
        assert chosen_weight(fresh, "lyft2nusc") == expected  # a fresh clone: read from the committed selection rows
    assert chosen_weight(Plan(Steps(ROOT, tmp_path), works=tmp_path / "none", out=tmp_path / "none"), "lyft2nusc") is None


def test_released_rows_trains_only_the_named_rows_at_the_committed_weight(tmp_path) -> None:
    """--rows on the released stage: only the named rows are trained and added, for every seed, at the λ_ov of the
    committed selection (no selection run exists), into the tagged file with --tag; an unknown name is refused before
    anything runs."""
    from udga.experiments.released import released_stage
    from udga.results.rows import released_folder
    from udga.experiments.steps import StepError
    from udga.results.files import add_run
    from udga.results.store import read_results_file

    out, works = tmp_path / "out", tmp_path / "w"
    plan = Plan(Steps(ROOT, tmp_path), seeds=[1, 2], tasks=["lyft2nusc"], works=works, qs_work=tmp_path / "qs", out=out,
                rows="dg_official_no_yaw")
    with pytest.raises(StepError, match="λ_ov has not been chosen"):
        released_stage(plan)
    sel = tmp_path / "sel"
    for weight, nds in ((1.0, 0.30), (0.2, 0.31), (5.0, 0.29)):  # the committed selection chose 0.2
        _fake_finished_run(sel / f"{weight:g}", nds, 0.9 - nds)
        add_run(out / "relselect_lyft2nusc.json", f"λ_ov {weight:g}" + (" (released ssl_weight)" if weight == 1 else ""),
                sel / f"{weight:g}", kind="selection", task="lyft2nusc")
    for seed in plan.seeds:  # finished, so the stage reuses them instead of training
        _fake_finished_run(plan.work_of("lyft2nusc", seed) / released_folder("dg_official_no_yaw", 0.2), 0.4, 0.2, seed)
    released_stage(plan)
    rows = read_results_file(out / "released_lyft2nusc.json")["rows"]
    assert [(r["row"], r["seed"]) for r in rows] == [("released recipe without yaw copies", 1), ("released recipe without yaw copies", 2)]
    assert not (works / "lyft2nusc_seed1" / "dt_focal").exists()
    plan.rows, plan.tag = "dt", "m2"  # a second machine's reference rows go to their own file
    for seed in plan.seeds:
        _fake_finished_run(plan.work_of("lyft2nusc", seed) / "dt", 0.3, 0.1, seed)
    released_stage(plan)
    tagged = read_results_file(out / "released_lyft2nusc_m2.json")
    assert [(r["row"], r["seed"]) for r in tagged["rows"]] == [("Direct Transfer", 1), ("Direct Transfer", 2)]
    assert "second machine (m2)" in tagged["title"] and len(read_results_file(out / "released_lyft2nusc.json")["rows"]) == 2
    plan.rows = "dt_focal,dt_foca"
    with pytest.raises(StepError, match=r"no row of the stage: \['dt_foca'\]"):
        released_stage(plan)


def test_released_rows_adapt_the_committed_choice_into_the_tagged_file(tmp_path) -> None:
    """--rows udga_5pct,adapter_5pct: UDGA / Adapter 5 % of every seed on the DG recipe that the full stage's source
    val chose (read from the untagged file's adaptation rows), added to the tagged file; without such a row, refused."""
    from udga.experiments.released import committed_choice, released_stage
    from udga.results.rows import released_folder
    from udga.experiments.steps import StepError
    from udga.results.files import add_run
    from udga.results.store import read_results_file

    out, works = tmp_path / "out", tmp_path / "w"
    plan = Plan(Steps(ROOT, tmp_path), seeds=[1, 2], tasks=["lyft2nusc"], works=works, qs_work=tmp_path / "qs", out=out,
                rows="udga_5pct,adapter_5pct", tag="m2")
    for weight, nds in ((1.0, 0.30), (0.2, 0.31), (5.0, 0.29)):  # the committed selection chose 0.2
        _fake_finished_run(tmp_path / "sel" / f"{weight:g}", nds, 0.9 - nds)
        add_run(out / "relselect_lyft2nusc.json", f"λ_ov {weight:g}" + (" (released ssl_weight)" if weight == 1 else ""),
                tmp_path / "sel" / f"{weight:g}", kind="selection", task="lyft2nusc")
    with pytest.raises(StepError, match="no DG recipe that the source val chose"):
        released_stage(plan)
    _fake_finished_run(tmp_path / "first" / "dt", 0.3, 0.1)
    add_run(out / "released_lyft2nusc.json", "Direct Transfer", tmp_path / "first" / "dt", kind="main", task="lyft2nusc")
    with pytest.raises(StepError, match="no DG recipe"):  # a table without adaptation rows names no choice
        committed_choice(plan, "lyft2nusc", 0.2)
    _fake_finished_run(tmp_path / "first" / "udga", 0.2, 0.3)
    add_run(out / "released_lyft2nusc.json", "UDGA 5% on DG (released recipe)", tmp_path / "first" / "udga")
    chosen = released_folder("dg_official", 0.2)
    assert committed_choice(plan, "lyft2nusc", 0.2) == chosen
    for seed in plan.seeds:  # finished (no adapter.pt: no adapter-free evaluation), so the stage reuses them
        for method in ("udga", "adapter"):
            _fake_finished_run(plan.work_of("lyft2nusc", seed) / f"{method}_5pct_on_{chosen}", 0.2, 0.3, seed)
    released_stage(plan)
    tagged = read_results_file(out / "released_lyft2nusc_m2.json")
    assert [(r["row"], r["seed"]) for r in tagged["rows"]] == [
        ("UDGA 5% on DG (released recipe)", 1), ("UDGA 5% on DG (released recipe)", 2),
        ("Adapter 5% on DG (released recipe)", 1), ("Adapter 5% on DG (released recipe)", 2)]
    assert "second machine (m2)" in tagged["title"]


def _fake_finished_run(run: Path, source: float, target: float, seed: int = 0) -> None:
    """A finished, evaluated run folder that add_run reads (no training)."""
    run.mkdir(parents=True)
    (run / "status.json").write_text(json.dumps({"finished": True}))
    (run / "env.json").write_text(json.dumps({"argv": ["tools/train.py", "configs/synthetic/lyft2nusc_dg_official.yaml"]}))
    (run / "config.yaml").write_text(f"train: {{seed: {seed}}}\n")
    for domain, nds in (("source", source), ("target", target)):
        (run / f"metrics_{domain}.json").write_text(json.dumps({"nds_star": nds, **dict.fromkeys(("mAP", "mATE", "mASE", "mAOE"), 0.5),
                                                                 "num_frames": 4}))


def _finished_run(run: Path, seed: int, step: int = 7) -> None:
    """A finished training run of ``seed`` in ``run``: status, env and a whole-model checkpoint."""
    import torch

    from udga.engine.checkpoint import save_checkpoint

    run.mkdir(parents=True, exist_ok=True)
    (run / "status.json").write_text(json.dumps({"finished": True, "step": step}))
    (run / "env.json").write_text(json.dumps({"git_commit": "abc", "git_dirty": False}))
    save_checkpoint({"model": {"w": torch.ones(2)}, "config": {"train": {"seed": seed}}, "step": step}, run / "latest.pt")


@pytest.mark.parametrize("dg_source, shipped", [(0.30, True), (0.50, False)])
def test_ship_releases_the_median_source_seed_of_the_chosen_recipe(tmp_path, dg_source, shipped) -> None:
    """ship: DT and lyft2nusc_dg_official come from the seed whose recorded source-val NDS* is the median of the
    seeds (DT 0.34, 0.30, 0.32 on seeds 0-2: seed 2; the released DG 0.41, 0.38, 0.39: seed 2 again, not the best
    seed 0), the released DG only when its mean source NDS* beats the paper text's and the robust DG's; a paper-text
    DG ahead on the source keeps it unshipped. The Oracle and the paper text's DG stay the first seed's."""
    from udga.experiments.released import RELSELECT
    from udga.results.rows import released_folder
    from udga.experiments.reproduce import ship_stage
    from udga.results.release import read_manifest, verify_release
    from udga.results.store import write_results_file

    plan = Plan(Steps(ROOT, tmp_path), seeds=[0, 1, 2], works=tmp_path / "w", qs_work=tmp_path / "qs", out=tmp_path / "out")
    relselect = [{"row": f"λ_ov {w:g}" + (" (released ssl_weight)" if w == RELSELECT[0] else ""), "seed": 0,
                  "source": {"nds_star": nds}} for w, nds in zip(RELSELECT, (0.38, 0.40, 0.36))]  # λ_ov 0.2 chosen
    write_results_file(plan.out / "relselect_lyft2nusc.json", {"rows": relselect})
    source = {"Direct Transfer": (0.34, 0.30, 0.32), "DG (released recipe)": (0.41, 0.38, 0.39),
              "DG": (dg_source,) * 3, "DG, L_ov static + robust": (0.33,) * 3}
    rows = [{"row": label, "seed": seed, "source": {"nds_star": v}} for label, vs in source.items() for seed, v in enumerate(vs)]
    write_results_file(plan.out / "released_lyft2nusc.json", {"rows": rows})
    for seed in (0, 2):
        _finished_run(plan.work_of("lyft2nusc", seed) / "dt", seed)
        _finished_run(plan.work_of("lyft2nusc", seed) / released_folder("dg_official", RELSELECT[1]), seed)
    ship_stage(plan)
    assert read_manifest(plan.out / "checkpoints")["files"]["lyft2nusc_dt"]["seed"] == 2  # the median, not the first
    release = plan.out / "checkpoints" / "lyft2nusc_dg_official.pt"
    assert release.is_file() == shipped
    if shipped:
        entry = verify_release(release)
        chosen = plan.work_of("lyft2nusc", 2) / released_folder("dg_official", RELSELECT[1])
        assert entry["run"] == str(chosen) and entry["seed"] == 2 and entry["step"] == 7
        assert "loss.overlap_weight=0.2" in entry["command"] and "median source-val NDS*" in entry["command"]
        assert sorted(read_manifest(plan.out / "checkpoints")["files"]) == ["lyft2nusc_dg_official", "lyft2nusc_dt"]
        before, stat = release.read_bytes(), release.stat()
        ship_stage(plan)  # a second ship keeps the file as it is (an export would replace it: a new inode)
        assert (release.stat().st_ino, release.stat().st_mtime_ns) == (stat.st_ino, stat.st_mtime_ns)
        release.write_bytes(before[:-10])  # a damaged file is exported again
        ship_stage(plan)
        assert verify_release(release)["step"] == 7


@pytest.mark.parametrize("ours_source, shipped", [((0.45, 0.43, 0.44), True), ((0.37, 0.36, 0.38), False)])
def test_ship_releases_ours_when_the_source_val_chose_it(tmp_path, ours_source, shipped) -> None:
    """ship: lyft2nusc_dg_ours, the quickstart's UDGA base, is released when ours has the best mean source-val NDS*
    of the DG rows (0.44 against the released recipe's 0.393), from its median seed (0.43, 0.44, 0.45: seed 2); behind
    the released recipe on the source (0.37), it is not."""
    from udga.experiments.reproduce import ship_stage
    from udga.results.release import read_manifest, verify_release
    from udga.results.rows import OURS
    from udga.results.store import write_results_file

    plan = Plan(Steps(ROOT, tmp_path), seeds=[0, 1, 2], works=tmp_path / "w", qs_work=tmp_path / "qs", out=tmp_path / "out")
    source = {"DG (released recipe)": (0.41, 0.38, 0.39), OURS.label: ours_source}
    rows = [{"row": label, "seed": seed, "source": {"nds_star": v}} for label, vs in source.items() for seed, v in enumerate(vs)]
    write_results_file(plan.out / "released_lyft2nusc.json", {"rows": rows})
    for seed in range(3):
        _finished_run(plan.work_of("lyft2nusc", seed) / OURS.folder, seed)
    ship_stage(plan)
    release = plan.out / "checkpoints" / "lyft2nusc_dg_ours.pt"
    assert release.is_file() == shipped
    if shipped:
        entry = verify_release(release)
        assert entry["run"] == str(plan.work_of("lyft2nusc", 2) / OURS.folder) and entry["seed"] == 2
        assert "configs/synthetic/lyft2nusc_dg_ours.yaml train.seed=2" in entry["command"]
        assert list(read_manifest(plan.out / "checkpoints")["files"]) == ["lyft2nusc_dg_ours"]


def test_median_source_seed_needs_every_seed_and_takes_the_lower_middle(tmp_path) -> None:
    """Four seeds (0.30, 0.40, 0.35, 0.35): sorted 0 (0.30), 2 and 3 (0.35, by seed), 1: the lower middle is seed 2;
    a seed without a row gives None."""
    from udga.experiments.released import median_source_seed
    from udga.results.store import write_results_file

    out = tmp_path / "out"
    rows = [{"row": "DT", "seed": s, "source": {"nds_star": v}} for s, v in enumerate((0.30, 0.40, 0.35, 0.35))]
    write_results_file(out / "released_lyft2nusc_m.json", {"rows": rows})
    plan = Plan(Steps(ROOT, tmp_path), seeds=[0, 1, 2, 3], out=out, tag="m")
    assert median_source_seed(plan, "lyft2nusc", "DT") == 2
    plan.seeds = [0, 1, 2, 3, 4]
    assert median_source_seed(plan, "lyft2nusc", "DT") is None


def test_ours_takes_the_maps_and_the_l_ov_form_that_the_source_val_chose(tmp_path) -> None:
    """ours_choices reads seed 0's source NDS* of the released file, whatever seeds the run names (seed 1's far
    better strongest DT is ignored): the Plücker row beats the strongest DT
    and the other maps (whatever their target NDS*), and the truth-minimal L_ov loses to the logits form, so ours gets
    the Plücker map and λ_ov; until a candidate is there, ours is refused."""
    from udga.experiments.released import _choices, ours_choices
    from udga.experiments.steps import StepError
    from udga.results.rows import DG_OV_TRUTH, DG_RELEASED, DT_FOCAL_SCALED_LONG, GEOMETRY_SCREEN, OURS
    from udga.results.store import write_results_file

    out = tmp_path / "out"
    out.mkdir()
    plan = Plan(Steps(ROOT, tmp_path), seeds=[3, 4], works=tmp_path / "w", qs_work=tmp_path / "qs", out=out)  # any seeds
    source = {DT_FOCAL_SCALED_LONG.label: 0.30, **{r.label: 0.29 for r in GEOMETRY_SCREEN},
              GEOMETRY_SCREEN[2].label: 0.33, DG_RELEASED.label: 0.32, DG_OV_TRUTH.label: 0.31}
    rows = [{"row": label, "seed": 0, "source": {"nds_star": nds}, "target": {"nds_star": 1.0 - nds}}
            for label, nds in source.items()]
    rows.append({"row": DT_FOCAL_SCALED_LONG.label, "seed": 1, "source": {"nds_star": 0.9}, "target": {"nds_star": 0.9}})
    write_results_file(out / "released_lyft2nusc.json", {"table": "released_lyft2nusc", "rows": rows[1:]})
    assert ours_choices(plan, "lyft2nusc", 1.0) is None
    with pytest.raises(StepError, match="needs seed 0's rows"):
        _choices(plan, "lyft2nusc", OURS, 1.0)
    write_results_file(out / "released_lyft2nusc.json", {"table": "released_lyft2nusc", "rows": rows})
    assert ours_choices(plan, "lyft2nusc", 1.0) == ["model.depthnet.geometry_maps=[plucker]", "loss.overlap_weight=1"]
    assert OURS.resolved_overrides([], 1.0, _choices(plan, "lyft2nusc", OURS, 1.0))[0] == "model.depthnet.camera_norm=scaled"
    with pytest.raises(ValueError, match="chooses nothing"):
        DG_RELEASED.resolved_overrides([], 1.0, ["x=1"])


def test_the_adaptation_base_is_the_best_dg_row_on_the_source_val(tmp_path) -> None:
    """best_base: the claims' best_dg of the released file: among the DG rows trained on all of the released
    recipe's seeds, the highest source NDS* (the recipe + scaled camera vector here; the truth-minimal row lacks seed
    2 and is not a candidate, whatever its score or its target); the adaptation then takes that row's model: the
    recipe's focal depth and camera frame, and its own scaled camera vector."""
    from udga.experiments.released import _base_model, _focal_overrides, best_base
    from udga.experiments.steps import StepError
    from udga.results.rows import DG_OV_TRUTH, DG_RELEASED, DG_SCALED
    from udga.results.store import write_results_file

    out = tmp_path / "out"
    out.mkdir()
    plan = Plan(Steps(ROOT, tmp_path), seeds=[1, 2], works=tmp_path / "w", qs_work=tmp_path / "qs", out=out)
    with pytest.raises(StepError, match="no DG row"):
        best_base(plan, "lyft2nusc")
    rows = [{"row": row.label, "seed": seed, "source": {"nds_star": nds}, "target": {"nds_star": 1.0 - nds}}
            for row, nds, seeds in ((DG_RELEASED, 0.30, (1, 2)), (DG_SCALED, 0.31, (1, 2)), (DG_OV_TRUTH, 0.50, (1,)))
            for seed in seeds]
    write_results_file(out / "released_lyft2nusc.json", {"table": "released_lyft2nusc", "rows": rows})
    assert best_base(plan, "lyft2nusc") == DG_SCALED
    focal = _focal_overrides("lyft2nusc")
    assert _base_model(plan, "lyft2nusc", DG_SCALED, focal, 1.0) == [
        *focal, "model.depthnet.camera_frame=augmented", "model.depthnet.camera_norm=scaled"]
    assert _base_model(plan, "lyft2nusc", DG_RELEASED, focal, 1.0) == [*focal, "model.depthnet.camera_frame=augmented"]
