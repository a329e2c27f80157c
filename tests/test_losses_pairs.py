"""Adjacent pairs from calibration (any rig), the no-overlap policy, temporal pairs through ego motion."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch

from test_losses_scene import BINS, geometry, make_losses, render_frame
from udga.data.synthetic.rigs import load_rig
from udga.geometry import camera_to_ego_from_mount, invert_transform
from udga.losses.dg import NO_PAIR_PATIENCE
from udga.losses.pairs import NoOverlapError, frustum_overlap, spatial_pairs
from udga.losses.warp import augmented_extrinsics, augmented_intrinsics


def _rig_pairs(name: str, W: int = 352, H: int = 128) -> set[frozenset]:
    rig = load_rig(name).scaled(W, H)
    K = torch.tensor(np.stack([c.K for c in rig.cameras]), dtype=torch.float32)[None]
    A = torch.tensor(np.stack([c.cam2ego for c in rig.cameras]), dtype=torch.float32)[None]
    pairs = spatial_pairs(frustum_overlap(K, A, (H, W), (BINS[0], BINS[1])), 0.02)
    assert all((j, i) in pairs for i, j in pairs)  # both directions
    return {frozenset((rig.names[i], rig.names[j])) for i, j in pairs}


def test_nusc_ring_pairs_are_the_six_neighbours():
    ring = ["CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_RIGHT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_FRONT_LEFT"]
    expected = {frozenset((ring[k], ring[(k + 1) % 6])) for k in range(6)}
    assert _rig_pairs("nusc") == expected


def test_waymo_pairs_have_no_rear_link():
    expected = {frozenset(p) for p in [("CAM_FRONT", "CAM_FRONT_LEFT"), ("CAM_FRONT", "CAM_FRONT_RIGHT"),
                                       ("CAM_FRONT_LEFT", "CAM_SIDE_LEFT"), ("CAM_FRONT_RIGHT", "CAM_SIDE_RIGHT")]}
    assert _rig_pairs("waymo") == expected


def _apart_rig():
    """Two 60-degree cameras looking forward and backward."""
    K = torch.tensor([[100.0, 0, 87.5], [0, 100.0, 31.5], [0, 0, 1]])
    A = torch.stack([torch.tensor(camera_to_ego_from_mount(1.5, 0, 1.5, 0, 0, yaw), dtype=torch.float32) for yaw in (0.0, math.pi)])
    return K.expand(1, 2, 3, 3), A[None]


def test_cameras_facing_apart_have_no_pair_and_the_error_names_them(caplog):
    """The error and the warning name the cameras by index and the overlap threshold."""
    K, A = _apart_rig()
    assert spatial_pairs(frustum_overlap(K, A, (64, 176), (2.0, 58.0)), 0.02) == []
    depth = torch.full((1, 2, 16, 44), 10.0)
    geo = dict(intrinsics=K, cam2ego=A, img_aug=torch.eye(3).expand(1, 2, 3, 3), bev_aug=torch.eye(4)[None], input_hw=(64, 176))
    strict = make_losses(photometric=False)
    for _ in range(NO_PAIR_PATIENCE - 1):  # a few batches without a pair may be the augmentation's doing
        assert float(strict(depth, **geo)["ov_pairs"]) == 0.0
    with pytest.raises(NoOverlapError, match=r"camera 0.*camera 1.*loss.pairs.min_overlap=0.02.*5 consecutive batches"):
        strict(depth, **geo)
    losses = make_losses(photometric=False, no_overlap_policy="warn")
    with caplog.at_level(logging.WARNING, logger="udga"):
        out = losses(depth, **geo)
    assert "camera 1" in caplog.text and "disabled" in caplog.text
    assert float(out["ov_raw"]) == 0.0 and float(out["ov_pairs"]) == 0.0


def test_a_batch_without_pairs_on_a_rig_with_pairs_only_skips_the_spatial_terms():
    """Once a batch had adjacent views, a batch whose (augmented) cameras face apart is no error, ever."""
    K, A = _apart_rig()
    yaws = (0.0, math.radians(45.0))  # two 60-degree cameras 45 degrees apart: they overlap
    A_close = torch.stack([torch.tensor(camera_to_ego_from_mount(1.5, 0, 1.5, 0, 0, y), dtype=torch.float32) for y in yaws])[None]
    depth = torch.full((1, 2, 16, 44), 10.0)
    geo = dict(intrinsics=K, img_aug=torch.eye(3).expand(1, 2, 3, 3), bev_aug=torch.eye(4)[None], input_hw=(64, 176))
    losses = make_losses(photometric=False)
    assert float(losses(depth, cam2ego=A_close, **geo)["ov_pairs"]) == 2.0  # both orders of the one pair
    for _ in range(2 * NO_PAIR_PATIENCE):
        out = losses(depth, cam2ego=A, **geo)
        assert float(out["ov_pairs"]) == 0.0 and float(out["ov_raw"]) == 0.0


def _prev_dict(cur: dict, prev: dict, cur_from_prev: torch.Tensor, static_only: bool) -> tuple[torch.Tensor, dict]:
    """Depth of the current frame and the loss's ``prev`` dict; moving objects masked when ``static_only``."""
    d_cur, d_prev = cur["depth"].clone(), prev["depth"].clone()
    if static_only:
        d_cur[cur["ids"] >= 0] = 0.0
        d_prev[prev["ids"] >= 0] = 0.0
    p = {"intrinsics": prev["intrinsics"], "cam2ego": prev["cam2ego"], "img_aug": prev["img_aug"],
         "cur_from_prev": cur_from_prev, "valid": torch.tensor([True]), "images": prev["images"], "depth": d_prev}
    return d_cur, p


def test_temporal_pair_follows_the_known_ego_motion():
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    true_motion = (invert_transform(cur["ego2global"]) @ prev["ego2global"]).float()[None]  # prev ego -> cur ego
    assert float(true_motion[0, :3, 3].norm()) > 2.0  # the ego really moved
    # temporal pairs only: a rig of one camera (no spatial pair) with the policy at warn
    losses = make_losses(no_overlap_policy="warn", photometric=True)
    one = lambda f: {k: (f[k][:, :1] if k in ("intrinsics", "cam2ego", "img_aug", "images", "depth", "ids") else f[k]) for k in f}  # noqa: E731
    c1, p1 = one(cur), one(prev)
    ov, pe = {}, {}
    for label, motion in (("true", true_motion), ("still", torch.eye(4)[None])):
        depth, p = _prev_dict(c1, p1, motion, static_only=True)
        out = losses(depth, **geometry(c1), images=c1["images"], prev=p)
        ov[label], pe[label] = float(out["ov_raw"]), float(out["p_raw"])
        assert float(out["ov_valid_frac"]) > 0.2
    assert ov["true"] < 1e-3 * ov["still"], ov
    assert pe["true"] < pe["still"], pe


def test_temporal_pairs_off_by_config_and_with_invalid_prev():
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    motion = (invert_transform(cur["ego2global"]) @ prev["ego2global"]).float()[None]
    depth, p = _prev_dict(cur, prev, motion, static_only=True)
    on = make_losses()(depth, **geometry(cur), images=cur["images"], prev=p)
    off = make_losses(pairs={"temporal": False})(depth, **geometry(cur), images=cur["images"], prev=p)
    p_invalid = dict(p, valid=torch.tensor([False]))
    inv = make_losses()(depth, **geometry(cur), images=cur["images"], prev=p_invalid)
    assert float(on["ov_valid_frac"]) > float(off["ov_valid_frac"]) + 0.2
    assert float(inv["ov_valid_frac"]) == pytest.approx(float(off["ov_valid_frac"]))


def test_augmented_geometry_helpers_compose_as_documented():
    f = render_frame()
    img_aug = torch.tensor([[0.5, 0, -3.0], [0, 0.5, 2.0], [0, 0, 1]]).expand(1, 6, 3, 3)
    assert torch.allclose(augmented_intrinsics(f["intrinsics"], img_aug), img_aug @ f["intrinsics"])
    bev = torch.diag(torch.tensor([1.1, 1.1, 1.1, 1.0]))[None]
    assert torch.allclose(augmented_extrinsics(f["cam2ego"], bev), bev[:, None] @ f["cam2ego"])


def test_distribution_form_needs_the_previous_logits():
    """The previous frame's depth without its logits is an error for the distribution form, never a silent drop
    of the temporal pairs; with them, L_ov and L_p both use all 2N temporal pairs."""
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    motion = (invert_transform(cur["ego2global"]) @ prev["ego2global"]).float()[None]
    depth, p = _prev_dict(cur, prev, motion, static_only=False)
    from test_losses_overlap import _logits_from_depth

    losses = make_losses(ov={"form": "distribution"})
    kw = dict(images=cur["images"], depth_logits=_logits_from_depth(depth))
    with pytest.raises(ValueError, match="prev_depth_logits"):
        losses(depth, **geometry(cur), prev=p, **kw)
    out = losses(depth, **geometry(cur), prev={**p, "depth_logits": _logits_from_depth(p["depth"])}, **kw)
    N = depth.shape[1]
    assert float(out["ov_pairs_temporal"]) == 2 * N and float(out["p_pairs_temporal"]) == 2 * N


def test_l_ov_with_temporal_pairs_needs_the_previous_depth():
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    motion = (invert_transform(cur["ego2global"]) @ prev["ego2global"]).float()[None]
    depth, p = _prev_dict(cur, prev, motion, static_only=False)
    p.pop("depth")
    with pytest.raises(ValueError, match="model.prev_depth"):
        make_losses()(depth, **geometry(cur), images=cur["images"], prev=p)
    only_p = make_losses(overlap=False)(depth, **geometry(cur), images=cur["images"], prev=p)  # L_p alone needs no prev depth
    assert float(only_p["p_pairs_temporal"]) == depth.shape[1]
