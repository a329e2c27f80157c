"""The BEVFormer-style detector: Hungarian matching, the set loss, the batch contract, a one-frame overfit, the
paper-size preset's parameter count, the config check that it has no depth head, and the reference points
of the spatial cross-attention against the renderer."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from udga.benchmarks.model import random_batch
from udga.engine.build import check_consistency
from udga.engine.schema import load_config
from udga.models.build import build_detector
from udga.models.config import BackboneConfig, BEVFormerConfig, ModelConfig
from udga.models.set_loss import decode_boxes, encode_boxes, hungarian_match, set_loss

ROOT = Path(__file__).resolve().parents[1]


def tiny_cfg(**bf) -> ModelConfig:
    """A two-camera BEVFormer small enough for a CPU test (0.2M parameters)."""
    opts = dict(embed_dims=32, num_heads=4, ffn_channels=64, bev_size=8, encoder_layers=1, decoder_layers=2,
                num_queries=8, sca_points=2, pillar_points=2, tsa_points=2, decoder_points=2, dropout=0.0)
    opts.update(bf)
    return ModelConfig(detector="bevformer", num_cameras=2, backbone=BackboneConfig(depth=18, num_stages=1),
                       bev_range=25.6, bevformer=BEVFormerConfig(**opts))


def test_hungarian_matching_hand_made():
    # the greedy pick of the global minimum (q0 -> b0, 1.0) leaves q1 -> b1 (10.0): 11.0 in all; the optimum
    # gives box 0 to query 1 and box 1 to query 0 (1.5 + 2.0), and query 2 stays unmatched
    cost = torch.tensor([[1.0, 2.0], [1.5, 10.0], [6.0, 7.0]])
    queries, boxes = hungarian_match(cost)
    assert boxes.tolist() == [0, 1]  # sorted by box
    assert queries.tolist() == [1, 0]
    assert float(cost[queries, boxes].sum()) == pytest.approx(3.5)
    empty_q, empty_b = hungarian_match(torch.zeros(3, 0))
    assert empty_q.numel() == 0 and empty_b.numel() == 0


def test_set_loss_matches_the_right_query():
    """The box loss is zero when one query predicts the box exactly, whichever query index it is."""
    box = torch.tensor([[5.0, -3.0, 0.8, 4.0, 2.0, 1.5, 0.4]])
    codes = torch.randn(1, 5, 8) * 3
    codes[0, 3] = encode_boxes(box)[0]
    logits = torch.full((1, 5, 1), -5.0)
    logits[0, 3, 0] = 5.0
    _, loss_bbox = set_loss(logits, codes, [box], [torch.zeros(1, dtype=torch.long)], (2.0, 0.25), (0.25, 2.0))
    assert float(loss_bbox) == pytest.approx(0.0, abs=1e-6)
    assert torch.allclose(decode_boxes(encode_boxes(box)), box, atol=1e-5)


def test_forward_predict_contract():
    torch.manual_seed(0)
    cfg = tiny_cfg()
    model = build_detector(cfg, (32, 64))
    batch = random_batch(cfg, (32, 64), batch_size=2)
    preds = model(batch)
    assert preds["cls_logits"].shape == (2, 2, 8, 1) and preds["codes"].shape == (2, 2, 8, 8)
    assert preds["bev_feats"].shape == (2, 32, 8, 8) and "depth" not in preds
    losses = model.loss(preds, batch)
    assert set(losses) == {"loss_cls", "loss_bbox", "loss_cls_d0", "loss_bbox_d0"}
    with pytest.raises(ValueError, match="loss.depth_weight"):
        model.loss(preds, batch, depth_loss=True)
    model.eval()
    dets = model.predict(batch)
    assert len(dets) == 2 and dets[0]["boxes"].shape[1] == 7
    assert dets[0]["scores"].shape == dets[0]["labels"].shape == dets[0]["boxes"].shape[:1]


def test_temporal_self_attention_reads_the_previous_frame():
    torch.manual_seed(0)
    cfg = tiny_cfg(temporal=True)
    model = build_detector(cfg, (32, 64)).eval()
    batch = random_batch(cfg, (32, 64), batch_size=1)
    prev = {k: batch[k].clone() for k in ("intrinsics", "cam2ego", "img_aug")}
    prev.update(imgs=torch.randn_like(batch["imgs"]), cur_from_prev=torch.eye(4)[None], valid=torch.ones(1, dtype=torch.bool))
    without = model(batch)["codes"]
    with_prev = model({**batch, "prev": prev})["codes"]
    invalid = model({**batch, "prev": {**prev, "valid": torch.zeros(1, dtype=torch.bool)}})["codes"]
    assert (with_prev - without).abs().max() > 1e-5
    assert torch.allclose(invalid, without, atol=1e-6)  # an invalid previous frame is the first frame


def test_one_frame_overfit():
    """The loss falls and the two GT boxes are found within 1 m by the top-scoring predictions."""
    torch.manual_seed(0)
    cfg = tiny_cfg(decoder_layers=1)
    model = build_detector(cfg, (32, 64))
    batch = random_batch(cfg, (32, 64), batch_size=1)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, [80], 0.1)
    first = None
    for _ in range(120):
        total = sum(model.loss(model(batch), batch).values())
        first = total.item() if first is None else first
        opt.zero_grad()
        total.backward()
        opt.step()
        sched.step()
    assert total.item() < 0.2 * first
    model.eval()
    det = model.predict(batch)[0]
    top = det["boxes"][:2]
    gt = batch["gt_boxes"][0]
    dist = torch.cdist(gt[:, :2], top[:, :2]).min(1).values
    assert dist.max() < 1.0, (top, gt)
    assert det["scores"][1] > 0.5 > det["scores"][2]


def test_paper_preset_parameter_count():
    cfg = load_config(ROOT / "configs/nusc2lyft_bevformer_dt.yaml")
    with torch.device("meta"):
        model = build_detector(cfg.model, cfg.data.input_size)
    total = sum(p.numel() for p in model.parameters())
    assert abs(total - 33.5e6) < 0.1e6, total  # the paper's BEVFormer: 33.5M


@pytest.mark.parametrize("override,key", [("loss.depth_weight=3.0", "loss.depth_weight"),
                                          ("loss.overlap_weight=1.0", "loss.overlap_weight"),
                                          ("loss.photometric_weight=1.0", "loss.photometric_weight"),
                                          ("model.prev_depth=true", "model.prev_depth")])
def test_depth_losses_are_refused_for_bevformer(override, key):
    cfg = load_config(ROOT / "configs/synthetic/nusc2lyft_bevformer_dt.yaml", [override])
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        check_consistency(cfg)
    check_consistency(load_config(ROOT / "configs/synthetic/nusc2lyft_bevformer_dt.yaml"))


def _pillar_hits(bev_aug_in_batch: bool) -> tuple[int, int, int]:
    """Box centres of a synthetic frame, moved into a rotated / scaled / flipped BEV frame and projected by
    ``project_pillars`` into crop-and-resized views: how many land on their own object's pixels in the
    renderer's image of those same augmented views (an independent projection), how many on no object, of
    how many seen."""
    import numpy as np

    from udga.data.synthetic.frame import boxes_in_ego
    from udga.data.synthetic.render import render_camera, scene_primitives
    from udga.data.synthetic.rigs import load_rig
    from udga.data.synthetic.world import sample_world
    from udga.models.bevformer_transformer import project_pillars

    rig, world = load_rig("nusc"), sample_world(0, 0, 12)  # scene 0 of seed 0, 12 key frames; its first
    prims, ego = scene_primitives(world, 0.0), world.ego_pose(0.0)
    H, W = 64, 176
    img_aug = np.array([[0.5, 0.0, -6.0], [0.0, 0.5, -17.0], [0.0, 0.0, 1.0]])  # half size, then a crop
    cams = [c.scaled(352, 198) for c in rig.cameras]
    ids = np.stack([render_camera(world, prims, img_aug @ c.K, ego @ c.cam2ego, W, H)["ids"] for c in cams])  # [N, H, W]
    c, s = math.cos(0.3), math.sin(0.3)
    bev_aug = torch.tensor([[1.05 * c, -1.05 * s, 0, 0], [-1.05 * s, -1.05 * c, 0, 0], [0, 0, 1.05, 0], [0, 0, 0, 1]])  # rot, scale, flip y
    centres = torch.tensor(boxes_in_ego(world.boxes_at(0.0), ego)[:, :3], dtype=torch.float32)  # [M, 3] ego frame
    points = (centres @ bev_aug[:3, :3].T).view(-1, 1, 3)  # [M, 1, 3] in the augmented BEV frame
    batch = {"intrinsics": torch.tensor(np.stack([c.K for c in cams]), dtype=torch.float32)[None],
             "cam2ego": torch.tensor(np.stack([c.cam2ego for c in cams]), dtype=torch.float32)[None],
             "img_aug": torch.tensor(img_aug, dtype=torch.float32).expand(1, len(cams), 3, 3),
             "bev_aug": bev_aug[None] if bev_aug_in_batch else torch.eye(4)[None]}
    refs, visible = project_pillars(points, batch, (H, W))  # [1, N, M, 1, 2], [1, N, M, 1]
    hits = background = seen = 0
    for n, m in torch.nonzero(visible[0, :, :, 0]).tolist():
        u, v = (refs[0, n, m, 0] * torch.tensor([W, H]) - 0.5).round().long().tolist()
        seen += 1
        hit = ids[n, min(max(v, 0), H - 1), min(max(u, 0), W - 1)]
        hits, background = hits + int(hit == m), background + int(hit < 0)
    return hits, background, seen


def test_pillar_points_project_onto_their_objects():
    """The spatial cross-attention's reference points agree with the renderer: a box centre given in the augmented
    BEV frame lands on that box in the augmented image, or on a nearer object in front of it, never on the
    background (the rest are occluded in this busy scene)."""
    hits, background, seen = _pillar_hits(bev_aug_in_batch=True)
    assert seen >= 20 and hits >= 0.6 * seen and background == 0, (hits, background, seen)
    wrong, _, seen_wrong = _pillar_hits(bev_aug_in_batch=False)  # the BEV augmentation not undone: the test can fail
    assert wrong <= 0.3 * max(seen_wrong, 1), (wrong, seen_wrong)
