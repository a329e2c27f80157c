"""Camera-height normalisation (``data.camera_height``): every rig is seen as if mounted at one height.

Focal normalisation removes the focal length from the depth cue; nothing removes the mount height. A network
trained on one rig reads depth partly from how far below the horizon a point appears, which scales with the
camera's height: on a taller rig its depth falls short by about the height ratio.

This module changes the world instead of the network. Each frame's world is scaled vertically about the road
(ego z -> s * z, with s = ``camera_height`` / the rig's mean camera height, or a random factor when training with
``data.augment.height_scale``). A camera with the same orientation at height s * h sees that world through a linear
map of its coordinates, so its image is the real one through a homography
(:func:`udga.geometry.height_scaling_homography`; for a level camera, a stretch about the horizon row). Each image
is then a true perspective image of the scaled world, taken by the camera's twin:

- the bird's-eye view (x, y) is unchanged, and so is a level camera's depth (its z axis is horizontal);
- boxes' z and height, the LiDAR points and the cameras' z scale by s; every multi-view relation stays exact;
- predictions come back to the real frame through :func:`unscale_boxes` (z and height divided by s).

A rig already at the canonical height is left exactly as it is (s = 1: identity warp).
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from udga.data.records import CameraRecord, FrameRecord
from udga.geometry import height_scaling_homography

__all__ = ["rig_height", "vertical_scaling", "scale_frame", "normalise_frame", "unscale_boxes"]


def rig_height(fr: FrameRecord) -> float:
    """The mean mount height (m, ego z above the road) of ``fr``'s cameras."""
    heights = [float(c.cam2ego[2, 3]) for c in fr.cameras]
    if not heights or min(heights) <= 0:
        raise ValueError(f"frame {fr.frame_id}: data.camera_height needs cameras above the road (ego z > 0), got "
                         f"heights {[round(h, 3) for h in heights]} (is data.<domain>.ego_z_offset set?)")
    return float(np.mean(heights))


def vertical_scaling(scale: float) -> np.ndarray:
    """[4, 4] ego -> scaled ego: z -> ``scale`` * z."""
    return np.diag([1.0, 1.0, float(scale), 1.0])


def _twin(cam: CameraRecord, scale: float) -> CameraRecord:
    """The twin of ``cam`` in the world scaled by ``scale`` (its prewarp after any earlier one)."""
    cam2ego, H = height_scaling_homography(cam.K, cam.cam2ego, scale)
    if np.allclose(H, np.eye(3), atol=1e-12) and np.allclose(cam2ego, cam.cam2ego, atol=1e-12):
        return cam
    return dataclasses.replace(cam, cam2ego=cam2ego, prewarp=H if cam.prewarp is None else H @ cam.prewarp)


def scale_frame(fr: FrameRecord, scale: float) -> FrameRecord:
    """``fr`` in its world scaled vertically by ``scale`` (z -> scale * z): cameras become their twins at the
    scaled height (``prewarp`` maps each stored, undistorted image to the twin's), boxes' z and h and the
    LiDAR -> ego transform scale with the world, and ``height_scale`` accumulates ``scale``."""
    if not scale > 0:
        raise ValueError(f"frame {fr.frame_id}: the vertical scale must be > 0, got {scale}")
    boxes = np.array(fr.boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    boxes[:, 2] *= scale
    boxes[:, 5] *= scale
    return dataclasses.replace(fr, cameras=[_twin(c, scale) for c in fr.cameras], boxes=boxes,
                               lidar2ego=vertical_scaling(scale) @ fr.lidar2ego, height_scale=fr.height_scale * scale)


def normalise_frame(fr: FrameRecord, camera_height: Optional[float]) -> FrameRecord:
    """``fr`` with its world scaled so that its rig's mean camera height is ``camera_height`` (m)
    (:func:`scale_frame`); None: ``fr`` itself."""
    if camera_height is None:
        return fr
    if not camera_height > 0:
        raise ValueError(f"data.camera_height must be > 0 m (or null), got {camera_height}")
    return scale_frame(fr, float(camera_height) / rig_height(fr))


def unscale_boxes(boxes: np.ndarray, height_scale: float) -> np.ndarray:
    """Boxes [M, 7] (x, y, z, l, w, h, yaw) of a height-normalised frame -> the real ego frame (z, h / s)."""
    out = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    if height_scale != 1.0:
        out[:, 2] /= height_scale
        out[:, 5] /= height_scale
    return out
