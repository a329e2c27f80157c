"""The moving-object cells (udga.data.motion) and L_ov's static-scene mask of the temporal pairs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from test_losses_pairs import _prev_dict
from test_losses_scene import geometry, make_losses, render_frame
from udga.data.motion import moving_cells, moving_objects, ray_box_hits
from udga.data.records import FrameRecord
from udga.geometry import invert_transform


def _frame(fid: str, t_us: int, x_ego: float, boxes: list, ids: list, vel=None) -> FrameRecord:
    pose = np.eye(4)
    pose[0, 3] = x_ego
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    v = np.full((len(b), 2), np.nan) if vel is None else np.asarray(vel, dtype=np.float64)
    return FrameRecord(fid, "s", t_us, pose, [], None, np.eye(4), b, ["vehicle.car"] * len(b), np.full(len(b), -1), v,
                       instance_ids=list(ids))


def test_ray_box_hits_in_front_only_and_with_the_margin():
    box = np.array([[10.0, 0.0, 0.0, 4.0, 2.0, 1.5, 0.0]])
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0.15, 0], [1.0, 0.1, 0]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hits = ray_box_hits(np.zeros(3), dirs, box, margin=0.0)
    assert hits.tolist() == [True, False, False, True]  # y = 1.2 m at the near face x = 8 m passes beside the 2 m wide car
    assert ray_box_hits(np.zeros(3), dirs[2:3], box, margin=0.5).tolist() == [True]
    assert ray_box_hits(np.array([10.0, 0, 0]), dirs[1:2], box, 0.0).tolist() == [True]  # from inside the box


def test_moving_objects_follow_instances_across_frames():
    cur = _frame("b", 500_000, 5.0, [[20, 0, 0, 4, 2, 1.5, 0], [8, 3, 0, 4, 2, 1.5, 0], [30, -3, 0, 4, 2, 1.5, 0]], ["car", "parked", "new"],
                 vel=[[0, 0], [0, 0], [4.0, 0]])
    prev = _frame("a", 0, 0.0, [[21, 0, 0, 4, 2, 1.5, 0], [13, 3, 0, 4, 2, 1.5, 0], [9, 9, 0, 1, 1, 1, 0]], ["car", "parked", "gone"])
    cur_m, prev_m = moving_objects(cur, prev)
    # global: the car moved 4 m, the parked one stayed (the ego moved 5 m), "new" has 4 m/s x 0.5 s, "gone" is unknown
    assert cur_m.tolist() == [True, False, True] and prev_m.tolist() == [True, False, True]


def test_moving_cells_mark_the_cells_that_see_the_box():
    f = render_frame("nusc", 64, 176, 8)
    K, c2e = f["intrinsics"][0].numpy(), f["cam2ego"][0].numpy()
    box = np.array([[12.0, 0.0, 0.8, 4.5, 2.0, 1.6, 0.0]])  # in front of CAM_FRONT
    cells = moving_cells(box, np.array([True]), K, c2e, np.eye(3)[None].repeat(len(K), 0), (64, 176), 8)
    assert cells.shape == (len(K), 8, 22)
    front = f["names"].index("CAM_FRONT")
    assert cells[front].sum() > 0 and cells[front].sum() < cells[front].size / 2
    assert not cells[[i for i in range(len(K)) if f["names"][i] == "CAM_BACK"]].any()
    assert not moving_cells(box, np.array([False]), K, c2e, np.eye(3)[None].repeat(len(K), 0), (64, 176), 8).any()


def test_static_temporal_leaves_the_moving_cells_out_of_the_temporal_pairs():
    cur, prev = render_frame(frame=1), render_frame(frame=0)
    motion = (invert_transform(cur["ego2global"]) @ prev["ego2global"]).float()[None]
    depth, p = _prev_dict(cur, prev, motion, static_only=False)
    losses = make_losses(photometric=False, ov={"static_temporal": True})
    with pytest.raises(ValueError, match="moving"):
        losses(depth, **geometry(cur), input_hw=(128, 352), prev=p)
    none = torch.zeros_like(depth, dtype=torch.bool)
    free = losses(depth, **geometry(cur), input_hw=(128, 352), prev={**p, "moving": none}, moving=none)
    on_cars = (cur["ids"] >= 0, prev["ids"] >= 0)  # the renderer's annotated objects
    masked = losses(depth, **geometry(cur), input_hw=(128, 352), prev={**p, "moving": on_cars[1]}, moving=on_cars[0])
    assert float(masked["ov_raw"]) < 0.8 * float(free["ov_raw"])  # at the true depth the residual is on the movers
    everything = torch.ones_like(none)
    spatial_only = make_losses(photometric=False, pairs={"temporal": False})(depth, **geometry(cur), input_hw=(128, 352))
    all_masked = losses(depth, **geometry(cur), input_hw=(128, 352), prev={**p, "moving": everything}, moving=everything)
    assert float(all_masked["ov_raw"]) == pytest.approx(float(spatial_only["ov_raw"]), rel=1e-5)
