"""The engine entry point: config -> DGLosses, weights of Eq. 8, labelled-frame policy, benchmark."""

from __future__ import annotations

import pytest
import torch

from test_losses_scene import BINS, geometry, render_frame
from udga.config.loader import from_tree
from udga.benchmarks.losses import benchmark_dg_losses
from udga.losses.config import LossConfig
from udga.losses.dg import build_dg_losses
from udga.losses.objective import loss_weights, weigh_terms


def _cfg(**tree) -> LossConfig:
    return from_tree(LossConfig, tree)


def test_config_tree_reaches_the_losses_and_weights_are_applied():
    cfg = _cfg(overlap_weight=30.0, photometric_weight=2.0, overlap={"form": "distribution", "occlusion_tolerance": 0.2},
               photometric={"scale": 0.5}, pairs={"depth_range": [1.0, 60.0], "temporal": False}, no_overlap_policy="warn")
    losses = build_dg_losses(cfg, depth_bins=BINS)
    assert losses.overlap and losses.photometric and losses.ov is cfg.overlap and losses.ph is cfg.photometric
    assert losses.ov.form == "distribution" and losses.ph.scale == 0.5 and losses.pair_depth_range == (1.0, 60.0)
    assert losses.ov.occlusion_tolerance == 0.2 and not losses.pairs.temporal and losses.no_overlap_policy == "warn"
    assert not build_dg_losses(_cfg(overlap_weight=1.0), depth_bins=BINS).photometric  # a term is on when its λ > 0
    assert loss_weights(cfg) == {"det": 1.0, "depth": 3.0, "overlap": 30.0, "photometric": 2.0}
    f = render_frame()
    logits = torch.randn(1, 6, 112, 32, 88)
    out = build_dg_losses(_cfg(overlap_weight=30.0, photometric_weight=2.0), depth_bins=BINS)(
        f["depth"] * 0.9, **geometry(f), images=f["images"], depth_logits=logits)
    assert float(out["loss_ov"]) == float(out["ov_raw"]) and float(out["loss_p"]) == float(out["p_raw"])  # unweighted
    weighted = weigh_terms(out, loss_weights(_cfg(overlap_weight=30.0, photometric_weight=2.0)))
    assert float(weighted["loss_ov"]) == pytest.approx(30.0 * float(out["ov_raw"]))
    assert float(weighted["loss_p"]) == pytest.approx(2.0 * float(out["p_raw"]))
    assert {"ov_valid_frac", "p_valid_frac", "nonfinite_depth", "ov_pairs"} <= set(out)


def test_bad_config_values_are_named():
    with pytest.raises(ValueError, match="form"):
        _cfg(overlap={"form": "median"})
    with pytest.raises(ValueError, match=r"loss.photometric.scale must be in \(0, 1\], got 2.0"):
        _cfg(photometric={"scale": 2.0})  # the section checks its range once, when the config is read


def test_terms_off_return_nothing():
    f = render_frame()
    out = build_dg_losses(_cfg(), depth_bins=BINS)(f["depth"], **geometry(f), images=f["images"])
    assert out == {}


@pytest.mark.parametrize("ss_unlabelled", [False, True])
def test_unlabelled_frames_follow_the_policy(ss_unlabelled):
    f = render_frame()
    cfg = _cfg(overlap_weight=1.0, photometric_weight=1.0, self_supervised_on_unlabelled=ss_unlabelled)
    losses = build_dg_losses(cfg, depth_bins=BINS)
    out = losses(f["depth"] * 0.8, **geometry(f), images=f["images"], labelled=torch.tensor([False]))
    ref = losses(f["depth"] * 0.8, **geometry(f), images=f["images"], labelled=torch.tensor([True]))
    assert float(ref["ov_raw"]) > 0.0 and float(ref["p_valid_frac"]) > 0.1
    if ss_unlabelled:  # an unlabelled frame counts exactly like a labelled one
        for key in ("ov_raw", "p_raw", "ov_valid_frac", "p_valid_frac"):
            assert float(out[key]) == pytest.approx(float(ref[key]))
    else:
        assert float(out["ov_raw"]) == 0.0 and float(out["p_raw"]) == 0.0 and float(out["ov_valid_frac"]) == 0.0


def test_benchmark_reports_numbers():
    stats = benchmark_dg_losses(batch_size=1, num_cameras=5, input_hw=(64, 176), stride=8, repeats=1, warmup=0,
                                step_fn=lambda: None, with_prev=True)
    assert stats["pairs"] == 10 and stats["dg_ms"] > 0 and "overhead_frac" in stats


def _run_on(device: str, autocast: bool) -> dict:
    f = render_frame()
    to = lambda t: t.to(device)  # noqa: E731
    losses = build_dg_losses(_cfg(overlap_weight=1.0, photometric_weight=1.0), depth_bins=BINS)
    geo = {k: to(v) for k, v in geometry(f).items()}
    with torch.autocast(device_type=device, dtype=torch.bfloat16 if device == "cpu" else torch.float16, enabled=autocast):
        out = losses(to(f["depth"] * 0.9), **geo, images=to(f["images"]))
    return {k: float(v) for k, v in out.items()}


def test_autocast_does_not_change_the_losses():
    ref, amp = _run_on("cpu", False), _run_on("cpu", True)
    assert amp["ov_raw"] == pytest.approx(ref["ov_raw"], rel=1e-5) and amp["p_raw"] == pytest.approx(ref["p_raw"], rel=1e-5)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    ref, gpu = _run_on("cpu", False), _run_on("cuda", True)
    assert gpu["ov_raw"] == pytest.approx(ref["ov_raw"], rel=1e-3) and gpu["p_raw"] == pytest.approx(ref["p_raw"], rel=1e-3)


def test_forward_batch_reads_the_batch_contract():
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    motion = (torch.linalg.inv(cur["ego2global"]) @ prev["ego2global"]).float()[None]
    geo = {k: v for k, v in geometry(cur).items() if k != "image_valid"}
    batch = {"imgs": (cur["images"] - 0.5) / 0.25, **geo, "img_valid": cur["image_valid"], "labelled": torch.tensor([True]),
             "prev": {"imgs": prev["images"], "intrinsics": prev["intrinsics"], "cam2ego": prev["cam2ego"],
                      "img_aug": prev["img_aug"], "img_valid": prev["image_valid"], "cur_from_prev": motion,
                      "valid": torch.tensor([True])}}
    losses = build_dg_losses(_cfg(overlap_weight=1.0, photometric_weight=1.0), depth_bins=BINS)
    out = losses.forward_batch(batch, cur["depth"], images=cur["images"], prev_images=prev["images"], prev_depth=prev["depth"])
    direct = losses(cur["depth"], **geometry(cur), images=cur["images"], labelled=batch["labelled"],
                    prev=dict(batch["prev"], images=prev["images"], depth=prev["depth"], image_valid=prev["image_valid"]))
    assert float(out["ov_raw"]) == pytest.approx(float(direct["ov_raw"])) and float(out["p_raw"]) == pytest.approx(float(direct["p_raw"]))
    no_prev = losses(cur["depth"], **geometry(cur), images=cur["images"])
    assert float(out["ov_valid_frac"]) > float(no_prev["ov_valid_frac"])  # the temporal pairs were used


@pytest.mark.parametrize("term", ["overlap", "photometric"])
def test_minimising_the_terms_repairs_per_camera_depth_scales(term):
    """Per-camera log-scales start at +-0.2: L_ov makes them agree, L_p also pulls them to the truth."""
    f = render_frame()
    weights = {"overlap_weight": 1.0 if term == "overlap" else 0.0, "photometric_weight": 1.0 if term == "photometric" else 0.0}
    losses = build_dg_losses(_cfg(**weights), depth_bins=BINS)
    s = torch.tensor([0.2, -0.15, 0.1, -0.2, 0.15, -0.1], requires_grad=True)
    opt = torch.optim.Adam([s], lr=0.02)
    for _ in range(100):
        out = losses(f["depth"] * s.exp()[None, :, None, None], **geometry(f), images=f["images"])
        opt.zero_grad()
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        opt.step()
    s = s.detach()
    if term == "overlap":
        assert float(s.max() - s.min()) < 0.03, s  # from a spread of 0.4 (the common scale is weakly observable)
    else:
        assert float(s.abs().max()) < 0.04, s  # the true scale
