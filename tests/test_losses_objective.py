"""Eq. 8 in one place: udga.losses.objective.weigh_terms and the engine's assembled total."""

from __future__ import annotations

import pytest
import torch

from udga.config import ConfigError, config_to_dict
from udga.engine.schema import config_from_dict, load_config
from udga.losses.config import LossConfig
from udga.losses.objective import loss_weights, weigh_terms

W = {"det": 2.0, "depth": 3.0, "overlap": 5.0, "photometric": 0.0}


def test_each_term_gets_its_own_lambda_and_zero_lambda_terms_are_dropped():
    terms = {"loss_heatmap": torch.tensor(1.5), "loss_bbox": torch.tensor(0.5), "loss_depth": torch.tensor(2.0),
             "loss_ov": torch.tensor(0.1), "loss_p": torch.tensor(7.0), "ov_raw": torch.tensor(0.1, requires_grad=True)}
    out = weigh_terms(terms, W)
    assert {k: round(float(v), 6) for k, v in out.items() if k.startswith("loss")} == {
        "loss_heatmap": 3.0, "loss_bbox": 1.0, "loss_depth": 6.0, "loss_ov": 0.5}  # λ_p = 0: loss_p is gone
    assert not out["ov_raw"].requires_grad  # diagnostics pass through detached
    assert sum(v for k, v in out.items() if k.startswith("loss")) == pytest.approx(2 * 2.0 + 3 * 2.0 + 5 * 0.1)
    with pytest.raises(KeyError, match="photometric"):
        weigh_terms(terms, {"det": 1.0, "depth": 1.0, "overlap": 1.0})
    assert loss_weights(LossConfig(det_weight=2.0, depth_weight=3.0, overlap_weight=5.0)) == W


def test_the_engine_assembles_eq8_from_unweighted_terms():
    """The trainer's loss function on the tiny detector: its summed loss_* terms are exactly
    λ_det (L_hm + L_bbox) + λ_d L_d + λ_ov L_ov + λ_p L_p of the unweighted parts."""
    from test_models_detector import TINY_INPUT, tiny_batch, tiny_config

    from udga.engine.losses import make_detector_loss_fn
    from udga.models.build import build_detector

    torch.manual_seed(0)
    cfg = tiny_config()
    model = build_detector(cfg, TINY_INPUT)
    batch = tiny_batch(cfg, seed=1)
    weights = {"det": 1.5, "depth": 3.0, "overlap": 0.0, "photometric": 0.0}
    terms = make_detector_loss_fn(None, weights, (0.5, 0.5, 0.5), (0.25, 0.25, 0.25))(model, batch)
    raw = model.loss(model(batch), batch)
    total = sum(float(v.detach()) for k, v in terms.items() if k.startswith("loss"))
    want = 1.5 * (float(raw["loss_heatmap"].detach()) + float(raw["loss_bbox"].detach())) + 3.0 * float(raw["loss_depth"].detach())
    assert total == pytest.approx(want, rel=1e-6)
    assert "depth_entropy_frac" in terms
    off = make_detector_loss_fn(None, {**weights, "depth": 0.0}, (0.5,) * 3, (0.25,) * 3)(model, batch)
    assert "loss_depth" not in off


def test_retired_model_depth_loss_is_an_error_in_a_user_config_and_dropped_from_history(tmp_path):
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text("model:\n  depth_loss:\n    weight: 0.0\n")
    with pytest.raises(ConfigError, match=r"model.depth_loss.*c.yaml.*retired.*loss.depth_weight"):
        load_config(cfg_file)
    assert load_config(cfg_file, history=True).loss.depth_weight == 3.0  # an older run's resolved config still loads
    tree = config_to_dict(load_config(cfg_file, history=True))
    tree["model"]["depth_loss"] = {"weight": 3.0}  # what checkpoints of older versions store
    assert config_from_dict(tree).model == load_config(cfg_file, history=True).model
    assert tree["model"]["depth_loss"] == {"weight": 3.0}  # the caller's tree is not edited
    with pytest.raises(ConfigError, match="retired"):
        config_from_dict(tree, history=False)
