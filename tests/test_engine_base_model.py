"""A base checkpoint whose model keys change what its weights mean (focal depth, the camera vector's frame and
normalisation) is refused for a run configured otherwise, with the overrides that agree; shapes alone would load."""

from __future__ import annotations

import pytest
import torch

from udga.config import config_to_dict
from udga.config.errors import ConfigError
from udga.engine.build import build_model, check_base_model
from udga.engine.checkpoint import save_checkpoint
from udga.engine.schema import load_config

CONFIG = "configs/synthetic/lyft2nusc_udga.yaml"
FOCAL = ["model.depth_normalization=focal", "model.depth_focal_constant=62", "model.depthnet.camera_frame=augmented"]


def test_a_focal_base_is_refused_by_a_metric_run_and_loads_when_the_keys_agree(tmp_path) -> None:
    base_cfg = load_config(CONFIG, FOCAL)
    base = build_model(base_cfg, torch.device("cpu"), init=False)
    path = save_checkpoint({"model": base.state_dict(), "config": config_to_dict(base_cfg)}, tmp_path / "base.pt")
    with pytest.raises(ConfigError, match=r"model.depth_normalization 'focal' \(this run: 'none'\).*"
                                          r"model.depth_normalization=focal model.depth_focal_constant=62 "
                                          r"model.depthnet.camera_frame=augmented"):
        build_model(load_config(CONFIG, [f"train.init_checkpoint={path}"]), torch.device("cpu"))
    model = build_model(load_config(CONFIG, [f"train.init_checkpoint={path}", *FOCAL]), torch.device("cpu"))
    assert all((a == b).all() for a, b in zip(model.state_dict().values(), base.state_dict().values()))


def test_the_focal_constant_is_not_compared_without_focal_depth_and_old_configs_read_as_defaults() -> None:
    cfg = load_config(CONFIG, [])
    tree = config_to_dict(load_config(CONFIG, ["model.depth_focal_constant=7"]))
    check_base_model(cfg.model, tree, "base.pt")  # both 'none': the constant is unused
    del tree["model"]["depth_normalization"], tree["model"]["depthnet"]["camera_frame"]  # a checkpoint before the keys
    check_base_model(cfg.model, tree, "base.pt")
    check_base_model(cfg.model, None, "base.pt")  # no stored config: nothing to compare
    with pytest.raises(ConfigError, match="camera_norm 'scaled'"):
        check_base_model(cfg.model, config_to_dict(load_config(CONFIG, ["model.depthnet.camera_norm=scaled"])), "b.pt")
