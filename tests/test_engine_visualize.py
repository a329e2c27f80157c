"""Drawing: boxes land where the geometry says, BEV orientation, depth panels, .glb scene."""

from __future__ import annotations

import numpy as np
import trimesh

from udga.drawing.frame import GT_COLOR, PRED_COLOR, draw_bev, draw_depth, draw_multiview, export_glb
from udga.geometry import camera_to_ego_from_mount

K = np.array([[100.0, 0, 88], [0, 100.0, 32], [0, 0, 1]])
CAM = camera_to_ego_from_mount(1.5, 0.0, 1.6, 0.0, 0.0, 0.0)  # front camera, looking along +x
BOX = np.array([[12.0, 0.0, 0.8, 4.0, 1.8, 1.6, 0.0]])  # ahead of the ego, centred


def test_projected_box_is_drawn_around_its_centre_pixel():
    imgs = np.zeros((1, 64, 176, 3), dtype=np.uint8)
    out = draw_multiview(imgs, K[None], CAM[None], np.eye(3)[None], np.eye(4), BOX, BOX + [0, 3, 0, 0, 0, 0, 0], cols=1)
    green = np.argwhere((out == GT_COLOR).all(-1))
    red = np.argwhere((out == PRED_COLOR).all(-1))
    assert len(green) > 20 and len(red) > 20
    # centre depth 12 - 1.5 = 10.5 m: u = 88 + 100 * 0 / 10.5 (y=0), v = 32 + 100 * (1.6 - 0.8) / 10.5
    assert abs(green[:, 1].mean() - 88) < 3 and abs(green[:, 0].mean() - (32 + 100 * 0.8 / 10.5)) < 4
    assert red[:, 1].mean() < green[:, 1].mean()  # +y (left) is to the left of the image


def test_bev_puts_forward_up_and_left_left():
    img = draw_bev(BOX + [0, 10, 0, 0, 0, 0, 0], None, bev_range=25.6, size=256)
    ys, xs = np.nonzero((img == GT_COLOR).all(-1))
    scale = 256 / 51.2
    assert abs(ys.mean() - (25.6 - 12.0) * scale) < 3  # x = 12 m ahead: above the centre
    assert abs(xs.mean() - (25.6 - 10.0) * scale) < 3  # y = 10 m left: left of the centre


def test_depth_panel_shapes_and_empty_cells_black():
    pred = np.full((2, 4, 8), 10.0)
    lidar = np.zeros((2, 4, 8))
    lidar[:, 1, 2] = 20.0
    img = draw_depth(pred, lidar, scale=2)
    assert img.shape == (2 * 4 * 2, 16 * 2, 3) and img.dtype == np.uint8
    assert (img[0:2, 16:18] == 0).all() and img[2:4, 16 + 4:16 + 6].any()


def test_glb_holds_points_boxes_and_frustums(tmp_path):
    path = export_glb(tmp_path / "frame.glb", np.random.rand(50, 3), BOX, BOX, [(K, CAM, 176, 64)])
    scene = trimesh.load(path, file_type="glb")
    assert {"lidar", "gt_boxes", "pred_boxes", "camera_0"} <= set(scene.geometry)
    assert len(scene.geometry["lidar"].vertices) == 50


def test_the_legend_names_each_colour_and_the_bev_rings_carry_metres():
    from udga.drawing.frame import legend_strip

    strip = legend_strip(300, [("ground truth", GT_COLOR), ("predictions (score >= 0.3)", PRED_COLOR)])
    assert strip.shape == (16, 300, 3)
    gx = np.argwhere((strip == GT_COLOR).all(-1))[:, 1]
    rx = np.argwhere((strip == PRED_COLOR).all(-1))[:, 1]
    assert len(gx) and len(rx) and gx.max() < rx.min()  # one swatch each, in the order given
    plain = np.full((256, 256, 3), 24, dtype=np.uint8)
    img = draw_bev(np.zeros((0, 7)), None, bev_range=25.6, size=256)
    text = np.argwhere((img > 90).all(-1) & (img < 200).all(-1))  # the rings' grey labels ("10 m", "20 m")
    assert len(text) > 20 and text[:, 1].min() >= 128 and (img != plain).any()
