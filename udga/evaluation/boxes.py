"""Per-frame box containers for evaluation, their checks, filters and flattening.

``FrameBoxes`` holds the GT or the predictions of one frame in the **key-frame ego frame**
(x forward, y left, z up). GT comes from ``FrameRecord``s (raw categories mapped to unified
class names); predictions come from a model or from a nuScenes results file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

from udga.data.records import FrameRecord
from udga.evaluation.algo import ClassBoxes

__all__ = [
    "FrameBoxes",
    "FlatBoxes",
    "NUSCENES_DETECTION_MAP",
    "frames_from_records",
    "validate_frame",
    "range_mask",
    "cap_mask",
    "flatten",
]

# The devkit's default raw nuScenes category -> detection class mapping (category_to_detection_name).
NUSCENES_DETECTION_MAP = {
    "movable_object.barrier": "barrier",
    "vehicle.bicycle": "bicycle",
    "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus",
    "vehicle.car": "car",
    "vehicle.construction": "construction_vehicle",
    "vehicle.motorcycle": "motorcycle",
    "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian",
    "movable_object.trafficcone": "traffic_cone",
    "vehicle.trailer": "trailer",
    "vehicle.truck": "truck",
}


def _numpy(x: Any, dtype: Any) -> np.ndarray:
    """numpy copy-free view of a numpy array, list or (CPU/GPU) torch tensor."""
    if hasattr(x, "detach"):  # torch tensor; half / bfloat16 go through float32
        x = x.detach()
        x = (x.float() if x.is_floating_point() and x.element_size() < 4 else x).cpu().numpy()
    return np.asarray(x, dtype=dtype)


def _column(a: np.ndarray, m: int, what: str) -> np.ndarray:
    if a.shape[0] != m:
        raise ValueError(f"{a.shape[0]} {what} for {m} boxes")
    return a


@dataclass
class FrameBoxes:
    """GT or predicted boxes of one frame, key-frame ego frame.

    Missing optional fields get their "unknown" value: ``num_lidar_pts`` -1, ``velocities``
    NaN, ``attributes`` ''. ``scores`` is None for GT.
    """

    boxes: np.ndarray  # [M, 7] (x, y, z, l, w, h, yaw), ego frame, geometric centre
    names: Sequence[str]  # [M] unified class names
    scores: Optional[np.ndarray] = None  # [M] confidences (predictions), None for GT
    num_lidar_pts: Optional[np.ndarray] = None  # [M] int LiDAR points in the box, -1 unknown
    velocities: Optional[np.ndarray] = None  # [M, 2] ego-frame xy velocity m/s, NaN unknown
    attributes: Optional[Sequence[str]] = None  # [M] attribute names, '' none

    def __post_init__(self) -> None:
        boxes = _numpy(self.boxes, np.float64)
        if boxes.ndim != 2 or boxes.shape[1] != 7:
            if boxes.size:
                raise ValueError(f"boxes must be [M, 7] (x, y, z, l, w, h, yaw), got shape {list(boxes.shape)}")
            boxes = boxes.reshape(0, 7)
        self.boxes = boxes
        m = boxes.shape[0]
        self.names = _column(np.asarray([str(n) for n in self.names], dtype=str), m, "names")
        if self.scores is not None:
            self.scores = _column(_numpy(self.scores, np.float64), m, "scores")
        self.num_lidar_pts = (np.full(m, -1, dtype=np.int64) if self.num_lidar_pts is None
                              else _column(_numpy(self.num_lidar_pts, np.int64), m, "num_lidar_pts"))
        self.velocities = (np.full((m, 2), np.nan) if self.velocities is None
                           else _column(_numpy(self.velocities, np.float64).reshape(-1, 2), m, "velocities"))
        attrs = [""] * m if self.attributes is None else [str(a) for a in self.attributes]
        self.attributes = _column(np.asarray(attrs, dtype=str), m, "attributes")

    @classmethod
    def from_labels(cls, boxes: Any, labels: Any, scores: Any, classes: Sequence[str],
                    velocities: Any = None) -> "FrameBoxes":
        """Model outputs (numpy or torch): boxes [M, 7] ego frame, labels [M] indices into ``classes``."""
        lab = _numpy(labels, np.int64).reshape(-1)
        if lab.size and (lab.min() < 0 or lab.max() >= len(classes)):
            raise ValueError(f"labels must index classes {list(classes)}; got range [{lab.min()}, {lab.max()}]")
        names = [classes[i] for i in lab.tolist()]
        return cls(boxes, names, scores, None, None if velocities is None else velocities)

    def __len__(self) -> int:
        return int(self.boxes.shape[0])

    def subset(self, mask: np.ndarray) -> "FrameBoxes":
        """The boxes selected by a boolean mask or index array [M] (order kept)."""
        return FrameBoxes(
            self.boxes[mask], self.names[mask], None if self.scores is None else self.scores[mask],
            self.num_lidar_pts[mask], self.velocities[mask], self.attributes[mask],
        )


def scenes_from_records(records: Iterable[FrameRecord]) -> dict[str, str]:
    """``{frame_id: scene_id}`` of reader records (the unit of the scene bootstrap)."""
    return {rec.frame_id: str(rec.scene_id) for rec in records}


def frames_from_records(
    records: Iterable[FrameRecord], class_map: Optional[Mapping[str, str]] = None
) -> tuple[dict[str, FrameBoxes], dict[str, np.ndarray]]:
    """GT per frame from reader records, raw categories mapped to unified classes.

    Args:
        records: frame records (boxes in the key-frame ego frame).
        class_map: raw category -> unified class; categories it lacks are dropped. None keeps
            the raw names.
    Returns:
        (``{frame_id: FrameBoxes}``, ``{frame_id: ego2global [4, 4]}``).
    """
    gt: dict[str, FrameBoxes] = {}
    poses: dict[str, np.ndarray] = {}
    for rec in records:
        if rec.frame_id in gt:
            raise ValueError(f"frame {rec.frame_id} appears twice in the records")
        cats = list(rec.categories)
        names = cats if class_map is None else [class_map.get(c, "") for c in cats]
        keep = np.array([n != "" for n in names], dtype=bool)
        attrs = rec.attributes if len(rec.attributes) == len(cats) else None
        fb = FrameBoxes(rec.boxes, names, None, rec.num_lidar_pts, rec.velocities, attrs)
        gt[rec.frame_id] = fb.subset(keep)
        poses[rec.frame_id] = np.asarray(rec.ego2global, dtype=np.float64)
    return gt, poses


def _first_problem(boxes: np.ndarray, scores: Optional[np.ndarray]) -> Optional[tuple[np.ndarray, str]]:
    """(bad mask [N], what is wrong) for the first failing check of boxes [N, 7] / scores [N]."""
    bad = ~np.isfinite(boxes).all(axis=1)
    if bad.any():
        return bad, "non-finite box values"
    bad = (boxes[:, 3:6] <= 0).any(axis=1)
    if bad.any():
        return bad, "size <= 0"
    if scores is not None:
        bad = ~np.isfinite(scores) | (scores < 0)
        if bad.any():
            return bad, "a NaN, infinite or negative score"
    return None


def _raise_problem(frame_id: str, problem: tuple[np.ndarray, str], boxes: np.ndarray,
                   scores: Optional[np.ndarray], is_pred: bool) -> None:
    bad, why = problem
    i = int(np.nonzero(bad)[0][0])
    what = "prediction(s)" if is_pred else "GT box(es)"
    detail = f"score {scores[i]}" if why.endswith("score") else f"box {boxes[i].tolist()}"
    raise ValueError(f"frame {frame_id}: {int(bad.sum())} {what} with {why} (first: {detail})")


def validate_frame(frame_id: str, fb: FrameBoxes, is_pred: bool) -> None:
    """Raise ``ValueError`` naming the frame for non-finite boxes, sizes <= 0 or bad scores."""
    if is_pred and fb.scores is None:
        raise ValueError(f"frame {frame_id}: predictions have no scores")
    problem = _first_problem(fb.boxes, fb.scores if is_pred else None)
    if problem is not None:
        _raise_problem(frame_id, problem, fb.boxes, fb.scores, is_pred)


def range_mask(xy: np.ndarray, names: np.ndarray, mode: str, max_dist: float,
               class_max_dist: Mapping[str, float]) -> np.ndarray:
    """Boxes [N] whose ego-frame centre xy [N, 2] is inside the evaluation range.

    ``square``: |x| <= d and |y| <= d. ``radial``: sqrt(x^2 + y^2) < d (the devkit's ego distance).
    ``d`` is ``class_max_dist[name]`` where given, else ``max_dist``.
    """
    d = np.full(xy.shape[0], float(max_dist))
    for name, dist in class_max_dist.items():
        d[names == name] = dist
    x, y = xy[:, 0], xy[:, 1]
    if mode == "square":
        return (np.abs(x) <= d) & (np.abs(y) <= d)
    if mode == "radial":
        return np.sqrt(x ** 2 + y ** 2) < d
    raise ValueError(f"unknown range mode {mode!r}; expected 'square' or 'radial'")


def cap_mask(frame: np.ndarray, scores: np.ndarray, max_boxes: int) -> np.ndarray:
    """Keep [N] the ``max_boxes`` best predictions of every frame (the devkit's score ranking)."""
    n = frame.shape[0]
    order = np.lexsort((np.arange(n), scores, frame))  # per frame: ascending (score, index)
    counts = np.bincount(frame)
    end = np.cumsum(counts)
    from_top = end[frame[order]] - 1 - np.arange(n)  # 0 = best of its frame
    keep = np.zeros(n, dtype=bool)
    keep[order] = from_top < max_boxes
    return keep


@dataclass
class FlatBoxes:
    """All boxes of many frames as one ``ClassBoxes`` plus their raw rows, names and LiDAR counts."""

    boxes: ClassBoxes
    raw: np.ndarray  # [N, 7] (x, y, z, l, w, h, yaw) ego frame
    names: np.ndarray  # [N] str
    num_lidar_pts: np.ndarray  # [N] int, -1 unknown

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, mask: np.ndarray) -> "FlatBoxes":
        idx = np.nonzero(mask)[0]
        return FlatBoxes(self.boxes.take(idx), self.raw[idx], self.names[idx], self.num_lidar_pts[idx])

    def of_class(self, name: str) -> ClassBoxes:
        return self.boxes.take(np.nonzero(self.names == name)[0])

    def validate(self, frame_ids: Sequence[str], is_pred: bool) -> None:
        """``validate_frame`` for all frames at once; the error names the first bad frame."""
        scores = self.boxes.score if is_pred else None
        problem = _first_problem(self.raw, scores)
        if problem is not None:
            first = int(np.nonzero(problem[0])[0][0])
            f = self.boxes.frame[first]
            in_frame = self.boxes.frame == f
            sub = (problem[0][in_frame], problem[1])
            _raise_problem(frame_ids[f], sub, self.raw[in_frame], None if scores is None else scores[in_frame], is_pred)


def flatten(frames: Sequence[Optional[FrameBoxes]], is_pred: bool, frame_ids: Optional[Sequence[str]] = None) -> FlatBoxes:
    """Concatenate frames (index = position in ``frames``; None = empty) into flat arrays."""
    items = [(i, fb) for i, fb in enumerate(frames) if fb is not None and len(fb)]
    if is_pred:
        for i, fb in items:
            if fb.scores is None:
                raise ValueError(f"frame {frame_ids[i] if frame_ids else i}: predictions have no scores")
    if not items:
        empty = ClassBoxes(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0),
                           np.zeros((0, 2)), np.zeros(0, dtype=str), np.zeros(0) if is_pred else None)
        return FlatBoxes(empty, np.zeros((0, 7)), np.zeros(0, dtype=str), np.zeros(0, np.int64))
    raw = np.concatenate([fb.boxes for _, fb in items])  # [N, 7]
    cb = ClassBoxes(
        frame=np.repeat(np.array([i for i, _ in items], dtype=np.int64), [len(fb) for _, fb in items]),
        xy=raw[:, :2].copy(),
        wlh=raw[:, [4, 3, 5]].copy(),  # (l, w, h) -> devkit (w, l, h)
        yaw=raw[:, 6].copy(),
        vel=np.concatenate([fb.velocities for _, fb in items]),
        attr=np.concatenate([fb.attributes for _, fb in items]),
        score=np.concatenate([fb.scores for _, fb in items]) if is_pred else None,
    )
    return FlatBoxes(cb, raw, np.concatenate([fb.names for _, fb in items]),
                     np.concatenate([fb.num_lidar_pts for _, fb in items]))
