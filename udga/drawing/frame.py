"""Pictures of one sample: multi-view images with projected boxes, a BEV plot, depth vs
LiDAR depth, and a ``.glb`` scene (LiDAR points, boxes, camera frustums). OpenCV draws;
trimesh writes the 3D scene. Every image is uint8 RGB ``[H, W, 3]``.

Boxes come in the augmented ego frame of the batch (``gt_boxes``, predictions); they are
taken to the key-frame ego frame with ``inverse(bev_aug)``, to each camera with
``inverse(cam2ego)``, to stored-image pixels with ``K`` and to network-input pixels with
``img_aug``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
import torch

from udga.geometry import box_corners, invert_transform, project_points, transform_points
from udga.utils.tensors import denormalize

__all__ = ["GT_COLOR", "PRED_COLOR", "uint8_images", "draw_multiview", "draw_bev", "draw_depth",
           "export_glb", "tile", "legend_strip", "sample_pictures", "side_by_side", "render_sample"]

GT_COLOR = (0, 200, 0)  # green (RGB)
PRED_COLOR = (230, 0, 0)  # red (RGB)
_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7),
          (0, 5), (1, 4)]  # the last two cross the front face


def uint8_images(imgs, mean: Sequence[float], std: Sequence[float]) -> np.ndarray:
    """Network input ``[N, 3, H, W]`` (a tensor, normalised) -> uint8 ``[N, H, W, 3]`` RGB for drawing
    (:func:`udga.utils.tensors.denormalize`, then x 255)."""
    rgb = denormalize(imgs.detach().float().cpu(), mean, std)  # [N, 3, H, W] in [0, 1]
    return (rgb * 255.0).permute(0, 2, 3, 1).numpy().astype(np.uint8)


def tile(images: Sequence[np.ndarray], cols: int = 3) -> np.ndarray:
    """Images of equal size in a grid (row-major), black padding."""
    h, w = images[0].shape[:2]
    rows = (len(images) + cols - 1) // cols
    out = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, cols)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = img
    return out


def _project_boxes(boxes: np.ndarray, ego_from_aug: np.ndarray, cam2ego: np.ndarray, K: np.ndarray,
                   img_aug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box corners [M, 8, 3] (augmented ego) -> network-input pixels [M, 8, 2] and depth [M, 8]."""
    corners = box_corners(boxes.astype(np.float64))  # [M, 8, 3] augmented ego frame
    ego = transform_points(ego_from_aug, corners.reshape(-1, 3))  # [M*8, 3] key-frame ego
    cam = transform_points(invert_transform(cam2ego), ego)  # [M*8, 3] camera frame
    uv, depth = project_points(K, cam)  # stored-image pixels
    uv = np.concatenate([uv, np.ones_like(uv[:, :1])], 1) @ img_aug.T  # [M*8, 3] network-input pixels
    return uv[:, :2].reshape(-1, 8, 2), depth.reshape(-1, 8)


def _draw_boxes(img: np.ndarray, uv: np.ndarray, depth: np.ndarray, color: tuple[int, int, int]) -> None:
    for box_uv, box_d in zip(uv, depth):
        if (box_d <= 0.1).all():
            continue
        for a, b in _EDGES:
            if box_d[a] > 0.1 and box_d[b] > 0.1:
                pa, pb = tuple(int(round(v)) for v in box_uv[a]), tuple(int(round(v)) for v in box_uv[b])
                cv2.line(img, pa, pb, color, 1, cv2.LINE_8)


def draw_multiview(images: np.ndarray, K: np.ndarray, cam2ego: np.ndarray, img_aug: np.ndarray,
                   bev_aug: np.ndarray, gt_boxes: np.ndarray, pred_boxes: Optional[np.ndarray] = None,
                   names: Optional[Sequence[str]] = None, cols: int = 3) -> np.ndarray:
    """The cameras of one sample with GT (green) and predicted (red) boxes, tiled.

    Args:
        images: uint8 ``[N, H, W, 3]`` network input.
        K, cam2ego, img_aug: ``[N, 3, 3]``, ``[N, 4, 4]``, ``[N, 3, 3]`` of the batch.
        bev_aug: ``[4, 4]`` key-frame ego -> augmented ego.
        gt_boxes, pred_boxes: ``[M, 7]`` augmented ego frame.
        names: camera names written in each tile.
    """
    ego_from_aug = invert_transform(bev_aug.astype(np.float64))
    tiles = []
    for n in range(images.shape[0]):
        img = np.ascontiguousarray(images[n]).copy()
        for boxes, color in ((gt_boxes, GT_COLOR), (pred_boxes, PRED_COLOR)):
            if boxes is not None and len(boxes):
                uv, d = _project_boxes(np.asarray(boxes), ego_from_aug, cam2ego[n].astype(np.float64),
                                       K[n].astype(np.float64), img_aug[n].astype(np.float64))
                _draw_boxes(img, uv, d, color)
        if names is not None:
            cv2.putText(img, str(names[n]), (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(img)
    return tile(tiles, cols)


def draw_bev(gt_boxes: np.ndarray, pred_boxes: Optional[np.ndarray], bev_range: float, size: int = 512,
             points: Optional[np.ndarray] = None) -> np.ndarray:
    """Top-down view of ``[-bev_range, bev_range]^2`` (ego frame: x up the image, y to the left).

    GT footprints green, predictions red, optional LiDAR points ``[P, 3]`` grey, ego at the centre.
    """
    img = np.full((size, size, 3), 24, dtype=np.uint8)
    scale = size / (2.0 * bev_range)

    def to_px(xy: np.ndarray) -> np.ndarray:  # ego (x, y) -> pixel (col, row)
        return np.stack([(bev_range - xy[..., 1]) * scale, (bev_range - xy[..., 0]) * scale], -1)

    for r in range(10, int(bev_range) + 1, 10):  # range rings every 10 m, labelled in metres
        cv2.circle(img, (size // 2, size // 2), int(r * scale), (60, 60, 60), 1)
        cv2.putText(img, f"{r} m", (size // 2 + 3, size // 2 - int(r * scale) + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (150, 150, 150), 1, cv2.LINE_AA)
    if points is not None and len(points):
        px = to_px(points[:, :2]).astype(int)
        ok = (px >= 0).all(1) & (px < size).all(1)
        img[px[ok, 1], px[ok, 0]] = (150, 150, 150)
    for boxes, color in ((gt_boxes, GT_COLOR), (pred_boxes, PRED_COLOR)):
        if boxes is None or not len(boxes):
            continue
        corners = box_corners(np.asarray(boxes, dtype=np.float64))[:, :4, :2]  # [M, 4, 2] bottom face
        for quad in to_px(corners):
            cv2.polylines(img, [np.round(quad).astype(np.int32)], True, color, 1, cv2.LINE_8)
            front = np.round((quad[0] + quad[1]) / 2).astype(int)
            centre = np.round(quad.mean(0)).astype(int)
            cv2.line(img, tuple(centre), tuple(front), color, 1, cv2.LINE_8)
    cv2.drawMarker(img, (size // 2, size // 2), (255, 255, 0), cv2.MARKER_TRIANGLE_UP, 8)
    return img


def _colorize(depth: np.ndarray, max_depth: float) -> np.ndarray:
    norm = np.clip(depth / max_depth, 0, 1)
    img = cv2.applyColorMap((255 * (1 - norm)).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1].copy()
    img[depth <= 0] = 0
    return img


def draw_depth(pred_depth: np.ndarray, lidar_depth: np.ndarray, max_depth: float = 60.0, scale: int = 4) -> np.ndarray:
    """Per camera, the predicted expected depth ``[N, h, w]`` beside the LiDAR depth ``[N, h, w]`` (0 empty)."""
    rows = []
    for pred, lidar in zip(pred_depth, lidar_depth):
        pair = np.concatenate([_colorize(pred, max_depth), _colorize(lidar, max_depth)], 1)
        rows.append(cv2.resize(pair, (pair.shape[1] * scale, pair.shape[0] * scale), interpolation=cv2.INTER_NEAREST))
    return np.concatenate(rows, 0)


def _box_lines(boxes: np.ndarray) -> np.ndarray:
    corners = box_corners(np.asarray(boxes, dtype=np.float64))  # [M, 8, 3]
    return np.concatenate([corners[:, [a, b]] for a, b in _EDGES], 0)  # [M*14, 2, 3]


def _frustum_lines(K: np.ndarray, cam2ego: np.ndarray, width: int, height: int, depth: float) -> np.ndarray:
    uv = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]], dtype=np.float64)
    rays = np.concatenate([uv, np.ones((4, 1))], 1) @ np.linalg.inv(K).T * depth  # [4, 3] camera frame
    far = transform_points(cam2ego, rays)
    apex = cam2ego[:3, 3]
    return np.array([[apex, far[i]] for i in range(4)] + [[far[i], far[(i + 1) % 4]] for i in range(4)])


def export_glb(path: str | os.PathLike, points: Optional[np.ndarray], gt_boxes: np.ndarray,
               pred_boxes: Optional[np.ndarray], cameras: Sequence[tuple[np.ndarray, np.ndarray, int, int]],
               frustum_depth: float = 5.0) -> Path:
    """Write a ``.glb`` scene in the key-frame ego frame.

    Args:
        points: LiDAR points ``[P, 3]`` ego frame (grey), or None.
        gt_boxes, pred_boxes: ``[M, 7]`` ego frame (green / red line boxes).
        cameras: per camera ``(K [3, 3], cam2ego [4, 4], width, height)`` (frustums, blue).
    """
    import trimesh

    scene = trimesh.Scene()
    if points is not None and len(points):
        scene.add_geometry(trimesh.PointCloud(points[:, :3], colors=np.tile([160, 160, 160, 255], (len(points), 1))),
                           geom_name="lidar")
    groups = [("gt_boxes", gt_boxes, GT_COLOR), ("pred_boxes", pred_boxes, PRED_COLOR)]
    for name, boxes, color in groups:
        if boxes is not None and len(boxes):
            path3d = trimesh.load_path(_box_lines(boxes))
            path3d.colors = np.tile([*color, 255], (len(path3d.entities), 1))
            scene.add_geometry(path3d, geom_name=name)
    for i, (K, cam2ego, w, h) in enumerate(cameras):
        fr = trimesh.load_path(_frustum_lines(np.asarray(K, float), np.asarray(cam2ego, float), w, h, frustum_depth))
        fr.colors = np.tile([40, 90, 255, 255], (len(fr.entities), 1))
        scene.add_geometry(fr, geom_name=f"camera_{i}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(scene.export(file_type="glb"))
    return path


def legend_strip(width: int, entries: Sequence[tuple[str, tuple[int, int, int]]], height: int = 16) -> np.ndarray:
    """A dark strip ``[height, width, 3]`` that says what the colours of a picture mean: per entry a swatch of its
    colour and its text, left to right."""
    img = np.full((height, width, 3), 24, dtype=np.uint8)
    x = 4
    for text, color in entries:
        cv2.rectangle(img, (x, height // 2 - 4), (x + 8, height // 2 + 4), color, -1)
        cv2.putText(img, text, (x + 12, height // 2 + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (230, 230, 230), 1, cv2.LINE_AA)
        x += 12 + cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.35, 1)[0][0] + 12
    return img


def sample_pictures(batch: dict, pred_boxes: np.ndarray, img_mean: Sequence[float], img_std: Sequence[float],
                    bev_range: float, b: int = 0, names: Optional[Sequence[str]] = None,
                    score_threshold: Optional[float] = None) -> dict[str, np.ndarray]:
    """The pictures of sample ``b`` of a batch with given predictions ``[M, 7]`` (key-frame ego frame):
    ``multiview`` (the cameras twice, ``names`` written in each tile: above with the ground truth in green, below
    with the predictions in red) and ``bev`` (both, range rings in metres, the ego a yellow triangle, forward up),
    each with a legend strip below it (``score_threshold``: the predictions' score cut, named in the legends). GT
    is drawn through the batch's ``bev_aug``."""
    cpu = lambda t: t.detach().float().cpu().numpy()  # noqa: E731
    images = uint8_images(batch["imgs"][b], img_mean, img_std)
    K, c2e, aug, bev = cpu(batch["intrinsics"][b]), cpu(batch["cam2ego"][b]), cpu(batch["img_aug"][b]), cpu(batch["bev_aug"][b])
    gt = cpu(batch["gt_boxes"][b]).reshape(-1, 7)
    pred = np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 7)
    ego_from_aug = invert_transform(bev.astype(np.float64))
    gt_ego = gt.copy()  # GT boxes to the key-frame ego frame for the BEV plot (centres only; yaw kept)
    if len(gt):
        gt_ego[:, :3] = transform_points(ego_from_aug, gt[:, :3].astype(np.float64))
    kept = "predictions" + ("" if score_threshold is None else f" (score >= {score_threshold:g})")
    views = np.concatenate([draw_multiview(images, K, c2e, aug, bev, gt, None, names),
                            draw_multiview(images, K, c2e, aug, np.eye(4), np.zeros((0, 7)), pred, names)], 0)
    top = draw_bev(gt_ego, pred, bev_range)
    return {
        "multiview": np.concatenate([views, legend_strip(views.shape[1], [("ground truth (upper rows)", GT_COLOR),
                                                                          (f"{kept} (lower rows)", PRED_COLOR)])], 0),
        "bev": np.concatenate([top, legend_strip(top.shape[1], [("ground truth", GT_COLOR), (kept, PRED_COLOR),
                                                                ("ego, forward up", (255, 255, 0))])], 0),
    }


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``right`` scaled to the height of ``left`` and placed beside it (uint8 RGB; one video frame)."""
    h = left.shape[0]
    w = max(1, round(right.shape[1] * h / right.shape[0]))
    return np.concatenate([left, cv2.resize(right, (w, h), interpolation=cv2.INTER_AREA)], 1)


def render_sample(model, batch: dict, classes: Sequence[str], img_mean: Sequence[float], img_std: Sequence[float],
                  bev_range: float, b: int = 0) -> dict[str, np.ndarray]:
    """Run ``model`` on a batch (already on its device) and draw sample ``b``: the pictures of
    :func:`sample_pictures`, ``depth`` (predicted | LiDAR) and ``_pred`` (the predicted boxes
    ``[M, 7]``, key-frame ego frame, from ``model.predict``; not an image)."""
    with torch.no_grad():
        preds = model(batch)
        dets = model.predict(batch, preds)
    pred = dets[b]["boxes"].detach().float().cpu().numpy().reshape(-1, 7)
    out = {**sample_pictures(batch, pred, img_mean, img_std, bev_range, b), "_pred": pred}
    if "depth" in preds and "lidar_depth" in batch:
        out["depth"] = draw_depth(preds["depth"][b].detach().float().cpu().numpy(),
                                  batch["lidar_depth"][b].detach().float().cpu().numpy())
    return out
