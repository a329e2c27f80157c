"""The nuScenes detection algorithm (devkit ``eval/detection/algo.py``), vectorised.

Semantics follow the official devkit exactly:

- predictions of one class are ranked by descending score; equal scores go to the
  prediction that comes **later** in the input order (the devkit's
  ``sorted((score, index))[::-1]``);
- in that order, each prediction takes the nearest (xy centre distance) untaken GT of its
  own frame (the first one on equal distances) and is a true positive iff that distance is
  strictly below the threshold;
- precision and confidence are interpolated on a 101-point recall grid with ``np.interp``
  (no envelope); TP errors are NaN-aware cumulative means interpolated on that confidence.

Frames are independent, so the sequential greedy matching runs as one vectorised step per
prediction *rank within its frame* (the r-th best prediction of every frame at once) for
all thresholds together: no Python loop per box.

All boxes here are in one frame per sample (the key-frame ego frame); distances are xy.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional, Sequence

import numpy as np

__all__ = [
    "NUM_RECALL",
    "TP_METRICS",
    "ClassBoxes",
    "MetricCurves",
    "MatchRecords",
    "accumulate",
    "match_records",
    "curves_from_records",
    "calc_ap",
    "calc_tp",
    "cummean",
    "yaw_diff",
]

NUM_RECALL = 101  # recall grid 0, 0.01, ..., 1
TP_METRICS = ("trans_err", "scale_err", "orient_err", "vel_err", "attr_err")
_RECALL_GRID = np.linspace(0.0, 1.0, NUM_RECALL)


@dataclass
class ClassBoxes:
    """Boxes of one class over all frames, as flat arrays (input order preserved).

    ``frame`` indexes frames 0..F-1; within a frame the order is the input order (GT order
    decides ties in distance, prediction order decides ties in score).
    """

    frame: np.ndarray  # [N] int64 frame index
    xy: np.ndarray  # [N, 2] centre x, y, metres, ego frame
    wlh: np.ndarray  # [N, 3] width, length, height, metres (devkit order)
    yaw: np.ndarray  # [N] radians, ego frame
    vel: np.ndarray  # [N, 2] xy velocity m/s (NaN unknown)
    attr: np.ndarray  # [N] str attribute names ('' none)
    score: Optional[np.ndarray] = None  # [N] confidence (predictions only)

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def take(self, idx: np.ndarray) -> "ClassBoxes":
        """The subset (or permutation) ``idx`` [K] of the boxes."""
        vals = {f.name: getattr(self, f.name) for f in fields(self)}
        return ClassBoxes(**{k: (None if v is None else v[idx]) for k, v in vals.items()})


@dataclass
class MetricCurves:
    """The devkit's ``DetectionMetricData``: curves on the 101-point recall grid."""

    recall: np.ndarray  # [101]
    precision: np.ndarray  # [101]
    confidence: np.ndarray  # [101] descending
    trans_err: np.ndarray  # [101]
    vel_err: np.ndarray  # [101]
    scale_err: np.ndarray  # [101]
    orient_err: np.ndarray  # [101]
    attr_err: np.ndarray  # [101]
    orient_err_pi: Optional[np.ndarray] = None  # [101] pi-periodic orientation error (diagnostic, not in the devkit)

    @classmethod
    def no_predictions(cls) -> "MetricCurves":
        """No GT or no match: precision 0 and every error 1."""
        ones = np.ones(NUM_RECALL)
        return cls(_RECALL_GRID.copy(), np.zeros(NUM_RECALL), np.zeros(NUM_RECALL), ones, ones.copy(),
                   ones.copy(), ones.copy(), ones.copy(), ones.copy())

    @property
    def max_recall_ind(self) -> int:
        """Index of the last non-zero confidence (0 when there is none)."""
        nz = np.nonzero(self.confidence)[0]
        return int(nz[-1]) if nz.size else 0


def cummean(x: np.ndarray) -> np.ndarray:
    """NaN-aware cumulative mean [N] -> [N]; all-NaN gives ones (the devkit's rule)."""
    nan = np.isnan(x)
    if nan.all():
        return np.ones(x.shape[0])
    sums = np.nancumsum(x.astype(float))
    counts = np.cumsum(~nan)
    return np.divide(sums, counts, out=np.zeros_like(sums), where=counts != 0)


def yaw_diff(yaw_gt: np.ndarray, yaw_pred: np.ndarray, period: float = 2 * np.pi) -> np.ndarray:
    """Smallest absolute yaw difference [N] in [0, pi] for the given symmetry period."""
    diff = (yaw_gt - yaw_pred + period / 2) % period - period / 2
    diff = np.where(diff > np.pi, diff - 2 * np.pi, diff)
    return np.abs(diff)


def _score_order(score: np.ndarray) -> np.ndarray:
    """Descending score, equal scores: later index first (``sorted((v, i))[::-1]``)."""
    return np.lexsort((np.arange(score.shape[0]), score))[::-1]


def _pad_gt(gt: ClassBoxes, num_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GT grouped per frame: (index [F, G] into ``gt`` or -1, xy [F, G, 2], start [F])."""
    order = np.argsort(gt.frame, kind="stable")  # per frame, input order kept
    counts = np.bincount(gt.frame, minlength=num_frames)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    gmax = int(counts.max()) if counts.size else 0
    slot = np.arange(len(gt)) - start[gt.frame[order]]  # position within its frame
    index = np.full((num_frames, max(gmax, 1)), -1, dtype=np.int64)
    index[gt.frame[order], slot] = order
    xy = np.zeros(index.shape + (2,))
    valid = index >= 0
    xy[valid] = gt.xy[index[valid]]
    return index, xy, start


def _rank_in_frame(frame: np.ndarray) -> np.ndarray:
    """For predictions already in score order: their rank [P] within their own frame."""
    order = np.argsort(frame, kind="stable")
    counts = np.bincount(frame)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.empty(frame.shape[0], dtype=np.int64)
    rank[order] = np.arange(frame.shape[0]) - start[frame[order]]
    return rank


def greedy_match(
    gt: ClassBoxes, pred_sorted: ClassBoxes, num_frames: int, dist_ths: Sequence[float]
) -> np.ndarray:
    """The devkit's greedy matching for every threshold at once.

    Args:
        gt: GT of one class.
        pred_sorted: predictions of the same class, already in score order.
        num_frames: F, frames indexed by ``.frame``.
        dist_ths: T distance thresholds, metres.
    Returns:
        int64 [T, P]: index into ``gt`` of the GT each prediction matched, -1 for a FP.
    """
    ths = np.asarray(dist_ths, dtype=np.float64)
    P = len(pred_sorted)
    match = np.full((ths.shape[0], P), -1, dtype=np.int64)
    if P == 0 or len(gt) == 0:
        return match
    index, gxy, _ = _pad_gt(gt, num_frames)  # [F, G], [F, G, 2]
    taken = np.broadcast_to(index < 0, (ths.shape[0],) + index.shape).copy()  # [T, F, G]; padding is never free
    rank = _rank_in_frame(pred_sorted.frame)
    by_rank = np.argsort(rank, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rank))])
    for r in range(bounds.shape[0] - 1):
        idx = by_rank[bounds[r]:bounds[r + 1]]  # [n] predictions of rank r (one per frame)
        f = pred_sorted.frame[idx]
        diff = pred_sorted.xy[idx, None, :] - gxy[f]  # [n, G, 2]
        dist = np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)  # [n, G]
        masked = np.where(taken[:, f], np.inf, dist[None])  # [T, n, G]
        j = np.argmin(masked, axis=-1)  # [T, n] first nearest free GT
        dmin = np.take_along_axis(masked, j[..., None], axis=-1)[..., 0]  # [T, n]
        ok = dmin < ths[:, None]  # [T, n]
        tt, nn = np.nonzero(ok)
        taken[tt, f[nn], j[tt, nn]] = True
        match[:, idx] = np.where(ok, index[f[None, :], j], -1)
    return match


def _match_errors(gt: ClassBoxes, pred: ClassBoxes, yaw_period: float) -> dict[str, np.ndarray]:
    """Per-match TP errors [K] for matched pairs (``gt[k]`` with ``pred[k]``), plus the
    pi-periodic orientation error ``orient_err_pi`` (a diagnostic: heading axis right, sign ignored)."""
    d = pred.xy - gt.xy
    dv = pred.vel - gt.vel
    inter = np.minimum(gt.wlh, pred.wlh)
    vol_g = gt.wlh[:, 0] * gt.wlh[:, 1] * gt.wlh[:, 2]
    vol_p = pred.wlh[:, 0] * pred.wlh[:, 1] * pred.wlh[:, 2]
    vol_i = inter[:, 0] * inter[:, 1] * inter[:, 2]
    iou = vol_i / (vol_g + vol_p - vol_i)
    has_attr = gt.attr != ""
    attr_acc = np.where(has_attr, (gt.attr == pred.attr).astype(float), np.nan)
    return {
        "trans_err": np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2),
        "vel_err": np.sqrt(dv[:, 0] ** 2 + dv[:, 1] ** 2),
        "scale_err": 1 - iou,
        "orient_err": yaw_diff(gt.yaw, pred.yaw, yaw_period),
        "attr_err": 1 - attr_acc,
        "orient_err_pi": yaw_diff(gt.yaw, pred.yaw, np.pi),
    }


def _curves(is_tp: np.ndarray, conf: np.ndarray, npos: int, errors: dict[str, np.ndarray],
            match_conf: np.ndarray) -> MetricCurves:
    """Precision/confidence/TP-error curves on the recall grid from one threshold's matches."""
    tp = np.cumsum(is_tp).astype(float)
    fp = np.cumsum(~is_tp).astype(float)
    prec = tp / (fp + tp)
    rec = tp / float(npos)
    prec_i = np.interp(_RECALL_GRID, rec, prec, right=0)
    conf_i = np.interp(_RECALL_GRID, rec, conf, right=0)
    out = {}
    for key, err in errors.items():
        tmp = cummean(err)
        out[key] = np.interp(conf_i[::-1], match_conf[::-1], tmp[::-1])[::-1]
    return MetricCurves(recall=_RECALL_GRID.copy(), precision=prec_i, confidence=conf_i, **out)


@dataclass
class MatchRecords:
    """The greedy-matching outcome of one class: everything its curves depend on.

    Frames are independent in the matching, so the curves of any multiset of frames (a
    bootstrap resample) follow from these records without matching again (:func:`curves_from_records`).
    """

    dist_ths: tuple[float, ...]  # T thresholds, metres
    frame: np.ndarray  # [P] int64 frame of each prediction, predictions in score order
    score: np.ndarray  # [P] confidence, score order
    matched: np.ndarray  # [T, P] bool: the prediction is a TP at threshold t
    errors: list[dict[str, np.ndarray]]  # per threshold: TP errors [P] (values at matched predictions; NaN elsewhere)
    gt_frame: np.ndarray  # [G] int64 frame of each GT box


def match_records(gt: ClassBoxes, pred: ClassBoxes, num_frames: int, dist_ths: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
                  yaw_period: float = 2 * np.pi) -> MatchRecords:
    """Rank ``pred`` by score and match it to ``gt`` at every threshold (arguments as :func:`accumulate`)."""
    ths = tuple(float(t) for t in dist_ths)
    order = _score_order(pred.score) if len(pred) else np.zeros(0, dtype=np.int64)
    ps = pred.take(order)
    match = greedy_match(gt, ps, num_frames, ths)  # [T, P]
    errors = []
    for t in range(len(ths)):
        k = np.nonzero(match[t] >= 0)[0]
        full = {}
        for key, val in _match_errors(gt.take(match[t, k]), ps.take(k), yaw_period).items():
            full[key] = np.full(len(ps), np.nan)
            full[key][k] = val
        errors.append(full)
    score = ps.score if ps.score is not None else np.zeros(0)
    return MatchRecords(ths, ps.frame.astype(np.int64), score, match >= 0, errors, gt.frame.astype(np.int64))


def curves_from_records(rec: MatchRecords, frame_count: Optional[np.ndarray] = None) -> dict[float, MetricCurves]:
    """The devkit's curves per threshold of the frames weighted by ``frame_count``.

    Args:
        rec: one class's :func:`match_records`.
        frame_count: [F] int, how many times each frame is taken (a bootstrap resample), or None
            (every frame once: exactly :func:`accumulate`). A frame taken k times contributes its
            GT and its predictions k times, the copies adjacent in score order.
    """
    if frame_count is None:
        sel, npos = np.arange(len(rec.frame)), len(rec.gt_frame)
    else:
        sel = np.repeat(np.arange(len(rec.frame)), frame_count[rec.frame])
        npos = int(frame_count[rec.gt_frame].sum())
    if npos == 0 or len(sel) == 0:
        return {t: MetricCurves.no_predictions() for t in rec.dist_ths}
    score = rec.score[sel]
    result = {}
    for t, th in enumerate(rec.dist_ths):
        is_tp = rec.matched[t][sel]
        if not is_tp.any():
            result[th] = MetricCurves.no_predictions()
            continue
        k = sel[is_tp]
        errors = {key: val[k] for key, val in rec.errors[t].items()}
        result[th] = _curves(is_tp, score, npos, errors, score[is_tp])
    return result


def accumulate(
    gt: ClassBoxes,
    pred: ClassBoxes,
    num_frames: int,
    dist_ths: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
    yaw_period: float = 2 * np.pi,
) -> dict[float, MetricCurves]:
    """The devkit's ``accumulate`` for one class and every threshold.

    Args:
        gt: GT boxes of the class (already range/point filtered).
        pred: predictions of the class (``score`` set), input order = devkit list order.
        num_frames: number of frames F indexed by ``frame``.
        dist_ths: centre-distance thresholds, metres.
        yaw_period: symmetry period for AOE (pi for barriers, else 2 pi).
    Returns:
        ``{threshold: MetricCurves}``.
    """
    return curves_from_records(match_records(gt, pred, num_frames, dist_ths, yaw_period))


def calc_ap(curves: MetricCurves, min_recall: float = 0.1, min_precision: float = 0.1) -> float:
    """AP = mean(clip(precision above min_recall - min_precision, 0)) / (1 - min_precision)."""
    if not (0 <= min_precision < 1 and 0 <= min_recall <= 1):
        raise ValueError(f"min_precision must be in [0, 1) and min_recall in [0, 1]; got {min_precision}, {min_recall}")
    prec = curves.precision[round(100 * min_recall) + 1:] - min_precision
    prec = np.where(prec < 0, 0.0, prec)
    return float(np.mean(prec)) / (1.0 - min_precision)


def calc_tp(curves: MetricCurves, min_recall: float, metric_name: str) -> float:
    """Mean TP error from just above ``min_recall`` to the max recall; 1 if that is empty."""
    first = round(100 * min_recall) + 1
    last = curves.max_recall_ind
    if last < first:
        return 1.0
    return float(np.mean(getattr(curves, metric_name)[first:last + 1]))
