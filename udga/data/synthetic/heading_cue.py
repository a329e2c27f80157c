"""How much of a car's appearance tells its heading: the pixels that change when it is turned by pi.

A detector can learn the sign of a car's heading only from the pixels that differ between the
car and the same car turned around. ``flip_pixel_change`` renders a frame twice, once as it is
and once with every car turned by pi about its centre (same box, same paint), downsizes both to
the network's input width with the dataset's area filter, and counts per car the input pixels
whose colour changes.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from udga.data.synthetic.render import render_camera, scene_primitives
from udga.data.synthetic.rigs import Rig
from udga.data.synthetic.world import KEYFRAME_DT, World

__all__ = ["flip_pixel_change", "turned_cars", "CHANGE_THRESHOLD"]

CHANGE_THRESHOLD = 20.0  # mean absolute RGB difference (0..255) at which an input pixel counts as changed


def turned_cars(world: World) -> World:
    """A copy of ``world`` with every car's yaw turned by pi (boxes, paint and motion unchanged: moving
    cars then drive backwards). A model that reads the heading from the cars' appearance follows the
    turn; one that learned "the lane gives the direction" does not."""
    boxes0 = world.boxes0.copy()
    car = np.array([k == "car" for k in world.kinds], dtype=bool)
    boxes0[car, 6] = (boxes0[car, 6] + 2 * math.pi) % (2 * math.pi) - math.pi
    return dataclasses.replace(world, boxes0=boxes0)


def flip_pixel_change(world: World, rig: Rig, frame: int, input_width: int) -> list[dict]:
    """Per visible car of key frame ``frame``: its distance and its changed input pixels.

    Args:
        world: the scene; rig: cameras scaled to their stored image size; input_width: the
            network input width (pixels) the stored images are resized to.
    Returns:
        one dict per (car, camera) with at least one input pixel: ``distance`` (m, ground-plane
        distance of the box centre from the camera), ``pixels`` (input pixels covered by the car),
        ``changed`` (those whose mean |RGB difference| exceeds ``CHANGE_THRESHOLD``).
    """
    t = frame * KEYFRAME_DT
    turned = turned_cars(world)
    prims, prims_turned = scene_primitives(world, t), scene_primitives(turned, t)
    ego2global = world.ego_pose(t)
    boxes = world.boxes_at(t)
    out = []
    for cam in rig.cameras:
        cam2global = ego2global @ cam.cam2ego
        a = render_camera(world, prims, cam.K, cam2global, cam.width, cam.height)
        b = render_camera(turned, prims_turned, cam.K, cam2global, cam.width, cam.height)
        size = (input_width, max(1, round(cam.height * input_width / cam.width)))
        img_a = cv2.resize(a["image"], size, interpolation=cv2.INTER_AREA).astype(np.float32)
        img_b = cv2.resize(b["image"], size, interpolation=cv2.INTER_AREA).astype(np.float32)
        ids = cv2.resize(a["ids"], size, interpolation=cv2.INTER_NEAREST)
        changed = np.abs(img_a - img_b).mean(-1) > CHANGE_THRESHOLD
        for i in np.unique(ids[ids >= 0]):
            if world.kinds[i] != "car":
                continue
            mask = ids == i
            dist = float(np.hypot(*(boxes[i, :2] - cam2global[:2, 3])))
            out.append({"distance": dist, "pixels": int(mask.sum()), "changed": int((mask & changed).sum())})
    return out
