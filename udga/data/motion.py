"""Which depth cells see a moving annotated object (the static-scene mask of L_ov's temporal pairs).

A temporal pair (a camera and itself in the previous key frame) assumes a static scene: the
reprojection carries only the ego motion. A cell whose ray hits an object that moved between the two
key frames has no such correspondence, so at the true depth its residual is the object's own motion.
Both frames' boxes are annotated on the labelled frames where pre-training runs, with the instance
across frames, so the cells are known exactly: a cell is *moving* when the ray through its centre
(docs/ARCHITECTURE.md: input pixel ``(s - 1) / 2 + s * index``) crosses the box, grown by a margin,
of an object whose centre moved more than ``min_displacement`` between the key frames.
"""

from __future__ import annotations

import numpy as np

from udga.data.depth import cell_centre_pixels
from udga.data.records import FrameRecord

__all__ = ["moving_objects", "cell_rays", "moving_cells", "ray_box_hits"]


def _global_centres(fr: FrameRecord) -> np.ndarray:
    """[M, 3] box centres of ``fr`` in the global frame."""
    c = fr.boxes[:, :3].astype(np.float64)
    return c @ fr.ego2global[:3, :3].T + fr.ego2global[:3, 3]


def _moved(fr: FrameRecord, other: FrameRecord, min_displacement: float) -> np.ndarray:
    """[M] bool for the boxes of ``fr``: the instance moved more than ``min_displacement`` metres between
    ``fr`` and ``other``. An instance missing from ``other`` moved when its annotated velocity times the
    key-frame interval exceeds it, and counts as moving when its velocity is unknown (NaN)."""
    if fr.num_boxes == 0:
        return np.zeros(0, dtype=bool)
    if len(fr.instance_ids) != fr.num_boxes or len(other.instance_ids) != other.num_boxes:
        raise ValueError(f"frames {fr.frame_id} / {other.frame_id}: the moving-object mask needs an instance id per box "
                         f"({len(fr.instance_ids)} ids for {fr.num_boxes} boxes, {len(other.instance_ids)} for {other.num_boxes})")
    where = {inst: m for m, inst in enumerate(other.instance_ids)}
    mine, theirs = _global_centres(fr), _global_centres(other)
    dt = abs(fr.timestamp - other.timestamp) * 1e-6
    out = np.ones(fr.num_boxes, dtype=bool)
    for m, inst in enumerate(fr.instance_ids):
        j = where.get(inst)
        if j is not None:
            out[m] = float(np.linalg.norm(mine[m] - theirs[j])) > min_displacement
        elif np.all(np.isfinite(fr.velocities[m])):
            out[m] = float(np.linalg.norm(fr.velocities[m])) * dt > min_displacement
    return out


def moving_objects(cur: FrameRecord, prev: FrameRecord, min_displacement: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """([M_cur] bool, [M_prev] bool): which boxes of each key frame belong to an object that moved
    between them (all categories, not only the trained classes)."""
    return _moved(cur, prev, min_displacement), _moved(prev, cur, min_displacement)


def cell_rays(K: np.ndarray, cam2ego: np.ndarray, img_aug: np.ndarray, input_hw: tuple[int, int], stride: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Rays through the depth-cell centres: origins [N, 3] and unit directions [N, h*w, 3], ego frame.

    Args:
        K: [N, 3, 3] stored-image intrinsics; cam2ego: [N, 4, 4]; img_aug: [N, 3, 3] stored -> input pixel.
        input_hw: network input (H, W); stride: depth-cell stride s (cells ``H / s x W / s``, row-major).
    """
    pix = cell_centre_pixels(input_hw, stride)  # [3, M] input pixels
    dirs = []
    for n in range(K.shape[0]):
        cam = np.linalg.inv(img_aug[n].astype(np.float64) @ K[n].astype(np.float64)) @ pix  # [3, M] camera rays (z = 1)
        d = (cam2ego[n][:3, :3].astype(np.float64) @ cam).T  # [M, 3] ego
        dirs.append(d / np.linalg.norm(d, axis=1, keepdims=True))
    return cam2ego[:, :3, 3].astype(np.float64), np.stack(dirs)


_BOX_BATCH = 64  # boxes tested together by ray_box_hits


def ray_box_hits(origin: np.ndarray, dirs: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
    """[M] bool: ray ``origin`` [3] + t ``dirs`` [M, 3] (t > 0) crosses any box [K, 7] (x, y, z, l, w, h, yaw),
    each grown by ``margin`` metres on every side (slab test in the box frame; boxes in batches, the arithmetic of
    one box at a time)."""
    hit = np.zeros(dirs.shape[0], dtype=bool)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    for k in range(0, len(boxes), _BOX_BATCH):
        b = boxes[k:k + _BOX_BATCH]  # [B, 7]
        c, s, zero = np.cos(b[:, 6]), np.sin(b[:, 6]), np.zeros(len(b))
        R = np.stack([np.stack([c, s, zero], -1), np.stack([-s, c, zero], -1),
                      np.stack([zero, zero, zero + 1.0], -1)], -2)  # [B, 3, 3] ego -> box axes
        o = (R @ (origin - b[:, :3])[:, :, None])[:, None, :, 0]  # [B, 1, 3]
        d = dirs[None] @ np.swapaxes(R, 1, 2)  # [B, M, 3]
        half = (b[:, 3:6] / 2.0 + margin)[:, None]  # [B, 1, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-half - o) / d, (half - o) / d  # [B, M, 3]
        inside_slab = np.abs(o) <= half  # a ray parallel to a slab stays in it only if its origin is in it
        lo = np.where(d == 0, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2)).max(-1)
        hi = np.where(d == 0, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2)).min(-1)
        hit |= ((hi >= np.maximum(lo, 0.0)) & (hi > 0)).any(0)
    return hit


def moving_cells(boxes: np.ndarray, moving: np.ndarray, K: np.ndarray, cam2ego: np.ndarray, img_aug: np.ndarray,
                 input_hw: tuple[int, int], stride: int, margin: float = 0.25) -> np.ndarray:
    """[N, h, w] bool: the depth cells of each camera whose ray hits a moving object's box.

    Args:
        boxes: [M, 7] key-frame ego boxes of the frame the cameras belong to; moving: [M] bool.
        K, cam2ego, img_aug: [N, ...] that frame's cameras (see :func:`cell_rays`).
    """
    H, W = input_hw
    N, h, w = K.shape[0], H // stride, W // stride
    out = np.zeros((N, h * w), dtype=bool)
    sel = np.asarray(boxes)[np.asarray(moving, dtype=bool)]
    if len(sel):
        origins, dirs = cell_rays(K, cam2ego, img_aug, input_hw, stride)
        for n in range(N):
            out[n] = ray_box_hits(origins[n], dirs[n], sel, margin)
    return out.reshape(N, h, w)
