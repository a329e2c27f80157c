"""Command-line overrides in hydra's grammar (udga.config.overrides) onto the strict schema."""

from __future__ import annotations

import pytest

from udga.config import ConfigError
from udga.config.overrides import expand_sweeps, parse_override, sweep_keys
from udga.engine.schema import load_config

TINY = "configs/model/cpu_tiny.yaml"


@pytest.mark.parametrize("item, key, value", [
    ("optim.lr=1e-4", "optim.lr", 1e-4),
    ("data.input_size=[128, 352]", "data.input_size", [128, 352]),
    ("train.eval_domains=[]", "train.eval_domains", []),
    ("data.source={format: nuscenes, root: /d/n}", "data.source", {"format": "nuscenes", "root": "/d/n"}),
    ("train.work_dir='/runs/a, b'", "train.work_dir", "/runs/a, b"),
    ("train.work_dir=/runs/x-1.5", "train.work_dir", "/runs/x-1.5"),
    ("data.few_label=null", "data.few_label", None),
    ("train.amp=off", "train.amp", "off"),
    ("data.augment.flip=false", "data.augment.flip", False),
])
def test_values_are_read_in_hydras_grammar(item, key, value):
    assert parse_override(item) == (key, value)


def test_overrides_reach_the_typed_schema():
    cfg = load_config(TINY, ["optim.lr=2e-4", "train.eval_domains=[source]", "train.work_dir='/runs/a, b'", "train.amp=off"])
    assert cfg.optim.lr == 2e-4 and list(cfg.train.eval_domains) == ["source"]
    assert cfg.train.work_dir == "/runs/a, b" and cfg.train.amp == "off"
    with pytest.raises(ConfigError, match="optim.lrr.*did you mean.*lr|lrr"):
        load_config(TINY, ["optim.lrr=1e-4"])


@pytest.mark.parametrize("item, message", [
    ("optim.lr", "usage: key.sub=value"),
    ("optim.lr=1e-3,2e-3", "sweeps several values.*-m"),
    ("+optim.extra=1", r"hydra's \+key=value form"),
    ("++optim.lr=1", r"hydra's \+\+key=value form"),
    ("~optim.lr=1", "hydra's ~key form"),
    ("optim lr=1", "bad override"),
])
def test_bad_overrides_name_the_override_and_the_fix(item, message):
    with pytest.raises(ConfigError, match=message) as err:
        parse_override(item)
    assert item in str(err.value)


def test_expand_sweeps_gives_every_combination_last_sweep_fastest():
    grid = expand_sweeps(["optim.lr=1e-3,2e-3", "train.seed=0", "loss.overlap_weight=choice(1,5)", "train.epochs=range(1,3)"])
    assert len(grid) == 8
    assert grid[0] == ["train.seed=0", "optim.lr=0.001", "loss.overlap_weight=1", "train.epochs=1"]
    assert grid[1] == ["train.seed=0", "optim.lr=0.001", "loss.overlap_weight=1", "train.epochs=2"]
    assert grid[-1] == ["train.seed=0", "optim.lr=0.002", "loss.overlap_weight=5", "train.epochs=2"]
    assert sweep_keys(["optim.lr=1e-3,2e-3", "train.seed=0", "data.input_size=[1,2],[3,4]"]) == ["optim.lr", "data.input_size"]
    assert expand_sweeps(["data.input_size=[1,2],[3,4]"]) == [["data.input_size=[1,2]"], ["data.input_size=[3,4]"]]
    for point in grid:  # every point is a valid, single-valued config
        cfg = load_config(TINY, point)
        assert cfg.train.seed == 0 and cfg.optim.lr in (1e-3, 2e-3)


@pytest.mark.parametrize("items, message", [
    (["optim.lr=1e-3"], "at least one sweep"),
    (["optim.lr=interval(0,1)"], "interval"),
    (["optim.lr=1e-3,2e-3", "optim.lr=1e-4"], "given twice"),
])
def test_bad_sweeps_are_errors(items, message):
    with pytest.raises(ConfigError, match=message):
        expand_sweeps(items)
