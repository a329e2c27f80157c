"""The task configs the engine runs: they load, their sections agree, and every adaptation config
points at the checkpoint its DG config's run writes."""

from __future__ import annotations

from pathlib import Path

import pytest

from udga.engine.build import check_consistency
from udga.engine.schema import load_config
from udga.engine.workdir import default_work_dir

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted(ROOT.glob("configs/*.yaml")) + sorted(ROOT.glob("configs/synthetic/*.yaml"))
ADAPT = [p for p in TASKS if p.stem.endswith(("_udga", "_fullft", "_adapter", "_ssf"))]


@pytest.mark.parametrize("path", TASKS, ids=lambda p: str(p.relative_to(ROOT)))
def test_task_config_loads_and_its_sections_agree(path):
    check_consistency(load_config(path))


@pytest.mark.parametrize("path", ADAPT, ids=lambda p: str(p.relative_to(ROOT)))
def test_adaptation_config_points_at_its_dg_run(path):
    cfg = load_config(path)
    method = {"_udga": "adapter", "_adapter": "adapter", "_ssf": "ssf", "_fullft": "full_ft"}[path.stem[path.stem.rindex("_"):]]
    assert cfg.data.train_domain == "target" and cfg.adapters.method == method
    assert (ROOT / cfg.train.init_config).is_file()
    assert Path(cfg.train.init_checkpoint) == default_work_dir(cfg.train.init_config) / "latest.pt"
    dg = load_config(ROOT / cfg.train.init_config)
    assert dg.model == cfg.model and dg.data.source == cfg.data.source and dg.data.target == cfg.data.target


def test_the_few_label_split_is_the_adapt_split_not_a_config_key(tmp_path):
    from udga.engine.build import few_label_active, split_file

    cfg = load_config(ROOT / "configs/synthetic/lyft2nusc_udga.yaml")
    assert not few_label_active(cfg, None) and not few_label_active(cfg, "100pct") and few_label_active(cfg, "5pct")
    tokens = tmp_path / "split.json"
    tokens.write_text('["a"]', encoding="utf-8")
    assert split_file(str(tokens)) == tokens and few_label_active(cfg, str(tokens)) and split_file("5pct") is None
    with pytest.raises(FileNotFoundError, match="missing.json"):
        split_file(str(tmp_path / "missing.json"))
    assert not few_label_active(load_config(ROOT / "configs/synthetic/lyft2nusc_dt.yaml"), "5pct")  # source domain


def test_baselines_differ_from_dg_only_where_the_paper_says():
    dg = load_config(ROOT / "configs/synthetic/lyft2nusc_dg.yaml")
    dt = load_config(ROOT / "configs/synthetic/lyft2nusc_dt.yaml")
    oracle = load_config(ROOT / "configs/synthetic/lyft2nusc_oracle.yaml")
    assert (dt.loss.depth_weight, dt.loss.overlap_weight, dt.loss.photometric_weight) == (3.0, 0.0, 0.0)
    assert dg.loss.overlap_weight > 0 and dg.loss.photometric_weight > 0
    # DT is stock BEVDepth: the same augmentation as DG (BEV rotation +-22.5 deg included), no previous frame
    assert dt.data.augment == dg.data.augment and tuple(dt.data.augment.bev_rotation) == (-22.5, 22.5)
    assert dg.data.load_prev and dg.model.prev_depth and not dt.data.load_prev and not dt.model.prev_depth
    assert dg.loss.photometric.scale == 1.0 and dg.loss.photometric.auto_mask and dg.loss.photometric.mask_padding
    assert replace_prev(dt.model) == replace_prev(dg.model) and dt.train == dg.train
    assert oracle.data.train_domain == "target" and oracle.loss == dt.loss


def replace_prev(model_cfg):
    from dataclasses import replace

    return replace(model_cfg, prev_depth=False)


def _with(cfg, section: str, **fields):
    from dataclasses import replace

    return replace(cfg, **{section: replace(getattr(cfg, section), **fields)})


@pytest.mark.parametrize("section,fields,keys", [
    ("data", {"class_map": {"vehicle.car": "car", "vehicle.truck": "truck"}}, ["data.class_map", "'truck'", "data.classes"]),
    ("eval", {"classes": ["car", "pedestrian"]}, ["eval.classes", "['pedestrian']", "data.classes"]),
    ("eval", {"class_max_dist": {"bus": 30.0}}, ["eval.class_max_dist", "['bus']", "eval.classes"]),
])
def test_class_lists_that_disagree_are_errors_naming_the_keys(section, fields, keys):
    cfg = load_config(ROOT / "configs/synthetic/lyft2nusc_dg.yaml")
    check_consistency(cfg)
    with pytest.raises(ValueError) as err:
        check_consistency(_with(cfg, section, **fields))
    assert all(k in str(err.value) for k in keys), str(err.value)


def test_head_task_index_outside_the_classes_is_an_error():
    from dataclasses import replace

    cfg = load_config(ROOT / "configs/synthetic/lyft2nusc_dg.yaml")
    bad = replace(cfg, model=replace(cfg.model, head=replace(cfg.model.head, tasks=[[0, 1]])))
    with pytest.raises(ValueError, match=r"model\.head\.tasks .*indices \[1\] outside data\.classes"):
        check_consistency(bad)


def test_unfed_losses_warn_once_at_start(caplog):
    cfg = load_config(ROOT / "configs/synthetic/lyft2nusc_dg.yaml")
    assert cfg.loss.overlap_weight > 0 and cfg.loss.pairs.temporal
    with caplog.at_level("WARNING", logger="udga.engine.build"):
        check_consistency(_with(cfg, "data", load_prev=False))
    assert [r.getMessage() for r in caplog.records if "temporal pairs are off" in r.getMessage()]
    caplog.clear()
    with caplog.at_level("WARNING", logger="udga.engine.build"):
        check_consistency(_with(cfg, "data", load_prev=True))
    assert not caplog.records
    from dataclasses import replace

    waymo = _with(_with(cfg, "loss", depth_weight=3.0), "data", load_prev=True,
                  source=replace(cfg.data.source, format="waymo"))
    with caplog.at_level("WARNING", logger="udga.engine.build"):
        check_consistency(waymo)
    assert any("data.source is format waymo" in r.getMessage() and "loss_depth will be 0" in r.getMessage()
               for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="udga.engine.build"):
        check_consistency(_with(waymo, "loss", depth_weight=0.0))
    assert not caplog.records
