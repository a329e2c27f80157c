"""Focal depth normalisation (model.depth_normalization: focal): the bins hold n = d k, k = c sqrt(fx'^-2 + fy'^-2),
lifted to d = n / k; L_d's target, the lift and preds['depth'] agree in metres for any focal length and resize."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from udga.benchmarks.model import random_batch
from udga.data.depth import lidar_depth_maps
from udga.engine.schema import load_config
from udga.models.build import build_detector
from udga.models.view_transform import LiftSplat, depth_bin_centres, focal_depth_scale

BINS = (2.0, 58.0, 1.0)


def _K(f: float, W: int = 160, H: int = 64) -> torch.Tensor:
    return torch.tensor([[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]])


def test_scale_follows_the_input_focal_and_ignores_in_plane_rotation():
    K = _K(90.0)[None, None]
    eye = torch.eye(3)[None, None]
    k = focal_depth_scale(K, eye, 400.0)
    assert float(k) == pytest.approx(400.0 * math.sqrt(2) / 90.0, rel=1e-6)
    half = torch.diag(torch.tensor([0.5, 0.5, 1.0]))[None, None]  # a resize to half: focal / 2, k x 2
    assert float(focal_depth_scale(K, half, 400.0)) == pytest.approx(2 * float(k), rel=1e-6)
    a = 0.3
    rot = torch.tensor([[math.cos(a), -math.sin(a), 5.0], [math.sin(a), math.cos(a), -3.0], [0, 0, 1]])[None, None]
    assert float(focal_depth_scale(K, rot, 400.0)) == pytest.approx(float(k), rel=1e-6)


@pytest.mark.parametrize("f,resize", [(60.0, 1.0), (90.0, 1.0), (130.0, 1.0), (200.0, 0.5), (90.0, 1.4)])
def test_a_lidar_points_bin_lifts_back_onto_the_point(f, resize):
    """The cell and bin L_d trains for a LiDAR point (target d k) lift to the point's depth (n / k), not d / k^2."""
    H, W, s = 64, 160, 8
    K, A = _K(f / resize, W / resize, H / resize), torch.diag(torch.tensor([resize, resize, 1.0]))
    k = float(focal_depth_scale(K[None, None], A[None, None], 63.6))
    pts_cam = np.array([[1.5, 0.4, 7.3], [-3.0, 0.9, 23.6], [0.2, -0.1, 41.2]])
    depth = lidar_depth_maps(pts_cam, np.eye(4)[None], K.numpy()[None], A.numpy()[None], (H, W), s)[0]  # camera = ego
    lift = LiftSplat((H // s, W // s), s, BINS, 51.2, 1.6, (-5.0, 3.0))
    pts = lift.get_geometry(K[None, None], torch.eye(4)[None, None], A[None, None], torch.eye(4)[None],
                            torch.tensor([[k]]))[0, 0]  # [D, h, w, 3] camera frame (cam2ego = I, no BEV aug)
    centres = depth_bin_centres(BINS)
    checked = 0
    for r, c in zip(*np.nonzero(depth)):
        d = float(depth[r, c])
        b = int(math.floor((d * k - BINS[0]) / BINS[2]))  # L_d's one-hot bin of the normalised target
        if not 0 <= b < len(centres):
            continue
        z = float(pts[b, r, c, 2])
        assert z == pytest.approx(float(centres[b]) / k, rel=1e-5)  # the lift divides once
        assert abs(z - d) <= 0.5 * BINS[2] / k + 1e-4  # within half a bin (in metres) of the point
        checked += 1
    assert checked >= 2


def test_an_object_at_two_focal_lengths_with_the_same_apparent_size_gets_one_target():
    """d / f fixes an object's apparent size: at focal f and distance d, or 2f and 2d, n = d k is the same."""
    eye = torch.eye(3)[None, None]
    n1 = 12.0 * float(focal_depth_scale(_K(90.0)[None, None], eye, 63.6))
    n2 = 24.0 * float(focal_depth_scale(_K(180.0)[None, None], eye, 63.6))
    assert n1 == pytest.approx(n2, rel=1e-6)


def _tiny(**model: object):
    cfg = load_config("configs/synthetic/lyft2nusc_dt.yaml")
    return dataclasses.replace(cfg.model, **model), tuple(cfg.data.input_size)


def test_focal_with_k_one_is_the_metric_model():
    """With c chosen so that k = 1 (random_batch: fx = fy = W / 2), focal normalisation predicts exactly as none."""
    mcfg, size = _tiny()
    batch = random_batch(mcfg, size, batch_size=1)
    torch.manual_seed(0)
    base = build_detector(mcfg, size).eval()
    focal = build_detector(dataclasses.replace(mcfg, depth_normalization="focal", depth_focal_constant=(size[1] / 2) / math.sqrt(2)), size)
    focal.load_state_dict(base.state_dict())
    focal.eval()
    with torch.no_grad():
        a, b = base(batch), focal(batch)
    torch.testing.assert_close(b["depth_scale"], torch.ones_like(b["depth_scale"]), rtol=1e-6, atol=0)
    torch.testing.assert_close(a["depth"], b["depth"], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(a["bev"], b["bev"], rtol=1e-4, atol=1e-5)
    assert "depth_scale" not in a


def test_focal_training_step_keeps_depth_in_metres():
    mcfg, size = _tiny(depth_normalization="focal", depth_focal_constant=20.0)  # k = 20 sqrt(2) / 80 ~ 0.35
    batch = random_batch(mcfg, size, batch_size=1)
    model = build_detector(mcfg, size).train()
    preds = model(batch)
    k = float(preds["depth_scale"][0, 0])
    assert k == pytest.approx(20.0 * math.sqrt(2) / (size[1] / 2), rel=1e-5)
    centres = depth_bin_centres(mcfg.depth_bins)
    assert float(preds["depth"].detach().max()) <= float(centres[-1]) / k + 1e-3 and float(preds["depth"].detach().min()) >= float(centres[0]) / k - 1e-3
    losses = model.loss(preds, batch)
    assert torch.isfinite(losses["loss_depth"])
    losses["loss_depth"].backward()
