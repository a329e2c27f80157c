"""CenterPoint head: target assignment -> decode round trip, gaussian targets, focal loss, NMS, undo of BEV aug."""

from __future__ import annotations

import math

import pytest
import torch

from udga.config import ConfigError
from udga.engine.schema import load_config
from udga.geometry import wrap_angle
from udga.models.centerpoint_utils import circle_nms, gaussian_focal_loss, gaussian_radius
from udga.models.config import HeadConfig
from udga.models.detector import undo_bev_aug
from udga.models.head import CenterPointHead

R, RES = 25.6, 0.8
GRID = (64, 64)
HEADS = {"reg": (2, 2), "height": (1, 2), "dim": (3, 2), "rot": (2, 2)}


def _head(tasks=((0,), (1, 2)), heads=HEADS, **kw) -> CenterPointHead:
    torch.manual_seed(0)
    return CenterPointHead(16, [list(t) for t in tasks], heads, GRID, R, RES, shared_channels=8, head_channels=8,
                           nms_radius=[2.0] * len(tasks), score_threshold=0.5, **kw)


def _boxes():
    boxes = torch.tensor([
        [3.3, -7.1, 0.9, 4.5, 1.9, 1.6, 0.3],
        [-12.05, 9.7, 1.1, 4.0, 1.8, 1.5, -2.9],
        [20.2, 20.9, 0.6, 0.8, 0.7, 1.7, 1.2],
        [-20.0, -3.0, 1.6, 10.0, 2.5, 3.2, 3.1],
    ])
    labels = torch.tensor([0, 0, 1, 2])
    return boxes, labels


def _ideal_outputs(head: CenterPointHead, targets):
    """Prediction maps equal to the targets: heatmap logits of the gaussian, codes at the GT cells."""
    outputs = []
    for t, classes in enumerate(head.tasks):
        heat = torch.stack([tg[t]["heatmap"] for tg in targets])  # [B, K, Y, X]
        task = {"heatmap": torch.logit(heat.clamp(1e-6, 1 - 1e-6))}
        code_maps = torch.zeros(len(targets), sum(HEADS[n][0] for n in head.heads), GRID[1], GRID[0])
        for b, tg in enumerate(targets):
            cells, codes = tg[t]["cells"], tg[t]["codes"]
            code_maps[b, :, cells[:, 1], cells[:, 0]] = codes.t()
        start = 0
        for name in head.heads:
            c = HEADS[name][0]
            task[name] = code_maps[:, start : start + c]
            start += c
        outputs.append(task)
    return outputs


@pytest.mark.parametrize("yaw_frame", ["ego", "view"])
def test_target_decode_round_trip(yaw_frame):
    head = _head(yaw_frame=yaw_frame)
    boxes, labels = _boxes()
    targets = head.get_targets([boxes], [labels])
    assert [float(t["num_pos"]) for t in targets[0]] == [2.0, 2.0]
    dets = head.decode(_ideal_outputs(head, targets))[0]
    assert dets["boxes"].shape == (4, 7)
    for box, label in zip(boxes, labels):
        dist = torch.linalg.norm(dets["boxes"][:, :2] - box[:2], dim=1)
        i = int(dist.argmin())
        assert dist[i] < RES, f"box {box.tolist()} not recovered within one cell"
        assert int(dets["labels"][i]) == int(label)
        assert abs(float(wrap_angle(dets["boxes"][i, 6] - box[6]))) < 0.1
        torch.testing.assert_close(dets["boxes"][i, 2:6], box[2:6], rtol=1e-4, atol=1e-4)


def test_view_yaw_frame_regresses_the_observation_angle():
    """A car heading +x straight ahead and one heading -x straight behind both show their rear to the
    ego: with yaw_frame view their rot targets are equal (observation angle 0), with ego opposite."""
    boxes = torch.tensor([[12.4, 0.4, 0.8, 4.5, 1.9, 1.6, 0.0], [-12.4, -0.4, 0.8, 4.5, 1.9, 1.6, math.pi]])
    labels = torch.tensor([0, 0])
    for frame, same in (("view", True), ("ego", False)):
        codes = _head(tasks=((0,),), yaw_frame=frame).get_targets([boxes], [labels])[0][0]["codes"][:, -2:]
        assert torch.allclose(codes[0], codes[1], atol=1e-5) == same, frame
    with pytest.raises(ValueError, match="yaw_frame"):
        _head(yaw_frame="camera")


def test_heatmap_peak_and_radius():
    head = _head(tasks=((0,),))
    boxes = torch.tensor([[0.4, 0.4, 0.0, 4.0, 2.0, 1.5, 0.0]])
    tgt = head.get_targets([boxes], [torch.tensor([0])])[0][0]
    heat = tgt["heatmap"][0]
    iy, ix = 32, 32  # floor((0.4 + 25.6) / 0.8) = 32
    assert heat[iy, ix] == 1.0 and heat.eq(1).sum() == 1
    r = max(2, int(gaussian_radius(4.0 / RES, 2.0 / RES, 0.1)))
    assert heat[iy, ix + r] > 0 and heat[iy, ix + r + 1] == 0
    torch.testing.assert_close(tgt["codes"][0, :2], torch.tensor([0.5, 0.5]))


def test_gaussian_radius_min_overlap():
    # a looser overlap allows a larger shift of the box
    assert gaussian_radius(5.0, 2.5, 0.1) > gaussian_radius(5.0, 2.5, 0.7) > 0


def test_focal_loss_prefers_the_target():
    target = torch.zeros(1, 8, 8)
    target[0, 3, 3] = 1.0
    good = torch.full((1, 8, 8), -6.0)
    good[0, 3, 3] = 6.0
    bad = -good
    assert gaussian_focal_loss(good, target, 2.0, 4.0) < 0.1 * gaussian_focal_loss(bad, target, 2.0, 4.0)


def test_loss_terms_named_and_masked():
    head = _head()
    boxes, labels = _boxes()
    feats = torch.randn(2, 16, GRID[1], GRID[0])
    out = head(feats)
    losses = head.loss(out, [boxes, boxes[:1]], [labels, labels[:1]])
    assert set(losses) == {"loss_heatmap", "loss_bbox"} and all(v > 0 for v in losses.values())
    none = head.loss(out, [boxes, boxes[:1]], [labels, labels[:1]], sample_mask=torch.tensor([False, False]))
    assert all(float(v.detach()) == 0.0 and v.requires_grad for v in none.values())
    assert out[0]["heatmap"].mean().item() == pytest.approx(-2.19, abs=0.5)


def test_circle_nms_suppresses_close_centres():
    centres = torch.tensor([[0.0, 0.0], [0.5, 0.0], [5.0, 0.0], [5.2, 0.3]])
    scores = torch.tensor([0.9, 0.95, 0.3, 0.8])
    assert circle_nms(centres, scores, 1.0).tolist() == [1, 3]


def test_a_vel_head_is_rejected_naming_the_key(tmp_path):
    """The batch carries no velocity targets: a 'vel' head is an error in the config and in the head."""
    with pytest.raises(ValueError, match=r"model.head.heads: 'vel' is not supported.*no velocity targets"):
        HeadConfig(heads={**HEADS, "vel": (2, 2)})
    cfg = tmp_path / "vel.yaml"
    cfg.write_text("model:\n  head:\n    heads: {reg: [2, 2], height: [1, 2], dim: [3, 2], rot: [2, 2], vel: [2, 2]}\n")
    with pytest.raises(ConfigError, match=r"model.head.*vel.yaml.*'vel' is not supported"):
        load_config(cfg)
    with pytest.raises(ValueError, match="'vel' is not supported"):
        _head(tasks=((0,),), heads={**HEADS, "vel": (2, 2)})
    with pytest.raises(ValueError, match=r"unknown \['speed'\], missing \['rot'\]"):
        HeadConfig(heads={"reg": (2, 2), "height": (1, 2), "dim": (3, 2), "speed": (2, 2)})


@pytest.mark.parametrize("angle,scale,flip", [(0.0, 1.0, False), (0.7, 1.05, False), (-2.5, 0.95, True)])
def test_undo_bev_aug(angle, scale, flip):
    boxes, _ = _boxes()
    c, s = math.cos(angle), math.sin(angle)
    T = torch.eye(4)
    T[:2, :2] = torch.tensor([[c, -s], [s, c]])
    T[:3, :3] *= scale
    if flip:
        T = torch.diag(torch.tensor([1.0, -1.0, 1.0, 1.0])) @ T
    # augment by hand: centre through T, sizes times scale, yaw + angle (then mirrored by the y flip)
    aug = boxes.clone()
    aug[:, :3] = boxes[:, :3] @ T[:3, :3].t()
    aug[:, 3:6] = boxes[:, 3:6] * scale
    yaw = boxes[:, 6] + angle
    aug[:, 6] = -yaw if flip else yaw
    back = undo_bev_aug(aug, T)
    torch.testing.assert_close(back[:, :6], boxes[:, :6], rtol=1e-4, atol=1e-4)
    assert torch.all(wrap_angle(back[:, 6] - boxes[:, 6]).abs() < 1e-4)
