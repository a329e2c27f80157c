"""Depth quality of a camera depth net against LiDAR: AbsRel, RMSE, delta < 1.25 and entropy.

What is compared: per depth cell (the feature grid of ``preds["depth"]``, stride s) the
model's **expected depth** ``sum(softmax * bin centres)`` against the batch's ``lidar_depth``,
the minimum camera-z of the LiDAR points projected into that cell with the projection that L_d
uses (``udga.data.depth.lidar_depth_maps``). Cells without a LiDAR point, or whose LiDAR depth
lies outside the depth bins ``[dmin, dmax)``, are not compared (L_d ignores them too).

- ``depth_abs_rel`` = mean |d - d*| / d*; ``depth_rmse`` = sqrt(mean (d - d*)^2) (metres);
  ``depth_delta1`` = share of cells with max(d / d*, d* / d) < 1.25; means over the compared
  cells of all frames (cells weigh equally).
- ``depth_entropy``: mean over **all** cells (LiDAR or not) of the entropy of the depth
  distribution, nats; ``depth_entropy_uniform`` = log D is its maximum (no depth learned).
- ``depth_buckets``: the three errors per LiDAR-depth bucket (0-15, 15-30, 30-60 m by default).
- ``depth_median_ratio``: per camera (in the frames' camera order) the median of d / d* over its compared
  cells, from a histogram of log(d / d*) in bins of 0.002 (0.2 %) over [-3, 3] (ratios beyond count at the ends);
  a rig's depth scale per camera: 1 is metric, the target's over the source's shows the shift between rigs.

Frames are reduced to sums (:class:`DepthSums`) so that a scene bootstrap can re-weight them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np

__all__ = ["DepthSums", "depth_frame_sums", "summarize_depth", "depth_abs_rel_draws", "median_ratio", "DEPTH_BUCKETS", "DEPTH_KEYS",
           "LOG_RATIO_EDGES"]

DEPTH_BUCKETS = ((0.0, 15.0), (15.0, 30.0), (30.0, 60.0))  # LiDAR-depth buckets of the full metrics, metres
DEPTH_KEYS = ("depth_abs_rel", "depth_rmse", "depth_delta1", "depth_entropy")
LOG_RATIO_EDGES = np.linspace(-3.0, 3.0, 3001)  # bins of log(d / d*) of the per-camera median ratio
_FIELDS = ("n", "abs_rel", "sq", "delta1")  # per-bucket sums: compared cells, sum |d-d*|/d*, sum (d-d*)^2, cells within 1.25


@dataclass
class DepthSums:
    """Sums over the cells of one frame (all cameras).

    ``sums`` [K + 1, 4] holds (cells, sum abs rel, sum squared error, cells with delta < 1.25):
    row 0 over every compared cell, row 1 + k over bucket k. ``entropy_sum`` / ``cells`` is the
    frame's mean entropy.
    """

    sums: np.ndarray  # [K + 1, 4] float64
    entropy_sum: float  # sum of the per-cell entropies (nats), all cells
    cells: int  # all cells of the frame
    log_ratio_hist: Optional[np.ndarray] = None  # [N, len(LOG_RATIO_EDGES) - 1] compared cells per camera and log(d / d*) bin


def depth_frame_sums(expected: np.ndarray, probs: np.ndarray, lidar: np.ndarray, depth_range: tuple[float, float],
                     buckets: Sequence[tuple[float, float]] = DEPTH_BUCKETS) -> DepthSums:
    """The sums of one frame.

    Args:
        expected: [N, h, w] expected depth, metres (camera z).
        probs: [N, D, h, w] depth distribution (sums to 1 over D).
        lidar: [N, h, w] LiDAR depth per cell, metres, 0 where empty.
        depth_range: (dmin, dmax) of the depth bins; LiDAR depths outside are not compared.
        buckets: (lo, hi) LiDAR-depth ranges, metres, lo <= d* < hi.
    """
    expected = np.asarray(expected, dtype=np.float64)
    lidar = np.asarray(lidar, dtype=np.float64)
    if expected.shape != lidar.shape:
        raise ValueError(f"depth metrics: expected depth {expected.shape} and LiDAR depth {lidar.shape} differ in shape")
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 4 or (p.shape[0],) + p.shape[2:] != expected.shape:
        raise ValueError(f"depth metrics: probabilities {p.shape} do not match the depth map {expected.shape} as [N, D, h, w]")
    entropy = -(p * np.log(np.clip(p, 1e-12, None))).sum(1)  # [N, h, w]
    valid = (lidar > 0) & (lidar >= depth_range[0]) & (lidar < depth_range[1])
    d, g = expected[valid], lidar[valid]
    ratio = np.maximum(d / g, g / np.maximum(d, 1e-9))
    per_cell = np.stack([np.ones_like(g), np.abs(d - g) / g, (d - g) ** 2, (ratio < 1.25).astype(np.float64)], 1)  # [V, 4]
    rows = [per_cell.sum(0)]
    for lo, hi in buckets:
        rows.append(per_cell[(g >= lo) & (g < hi)].sum(0))
    cam = np.nonzero(valid)[0]  # [V] camera of each compared cell
    log_r = np.clip(np.log(np.maximum(d, 1e-9) / g), LOG_RATIO_EDGES[0], LOG_RATIO_EDGES[-1])
    nb = len(LOG_RATIO_EDGES) - 1
    b = np.clip(np.searchsorted(LOG_RATIO_EDGES, log_r, side="right") - 1, 0, nb - 1)
    hist = np.bincount(cam * nb + b, minlength=expected.shape[0] * nb).reshape(expected.shape[0], nb)  # [N, nb]
    return DepthSums(np.stack(rows), float(entropy.sum()), int(entropy.size), hist)


def median_ratio(hist: np.ndarray) -> list[Optional[float]]:
    """Per camera the median of d / d* from a summed ``log_ratio_hist`` [N, nb] (the centre of the bin holding the
    middle cell; None for a camera without compared cells)."""
    out: list[Optional[float]] = []
    centres = 0.5 * (LOG_RATIO_EDGES[:-1] + LOG_RATIO_EDGES[1:])
    for row in np.asarray(hist):
        n = int(row.sum())
        if n == 0:
            out.append(None)
            continue
        k = int(np.searchsorted(np.cumsum(row), (n + 1) / 2))  # the bin of the middle cell (of the lower middle for even n)
        out.append(float(np.exp(centres[k])))
    return out


def _errors(row: np.ndarray) -> dict[str, float]:
    n = row[0]
    if n == 0:
        return {"depth_abs_rel": math.nan, "depth_rmse": math.nan, "depth_delta1": math.nan, "depth_num_cells": 0}
    return {"depth_abs_rel": float(row[1] / n), "depth_rmse": float(math.sqrt(row[2] / n)),
            "depth_delta1": float(row[3] / n), "depth_num_cells": int(n)}


def summarize_depth(frames: Mapping[str, DepthSums], num_bins: int,
                    buckets: Sequence[tuple[float, float]] = DEPTH_BUCKETS) -> dict[str, Any]:
    """The depth metrics of all ``frames`` (frame id -> sums): ``depth_abs_rel``, ``depth_rmse``,
    ``depth_delta1``, ``depth_num_cells``, ``depth_entropy``, ``depth_entropy_uniform`` (log D),
    ``depth_buckets`` {"lo-hi": the three errors and the cell count} and ``depth_median_ratio`` (per camera, when
    every frame has the same number of cameras)."""
    if not frames:
        raise ValueError("depth metrics: no frames")
    total = np.sum([f.sums for f in frames.values()], 0)  # [K + 1, 4]
    cells = sum(f.cells for f in frames.values())
    out: dict[str, Any] = _errors(total[0])
    out["depth_entropy"] = float(sum(f.entropy_sum for f in frames.values()) / max(cells, 1))
    out["depth_entropy_uniform"] = float(math.log(num_bins))
    out["depth_buckets"] = {f"{lo:g}-{hi:g}": _errors(total[1 + k]) for k, (lo, hi) in enumerate(buckets)}
    hists = [f.log_ratio_hist for f in frames.values()]
    if all(h is not None for h in hists) and len({h.shape for h in hists}) == 1:  # one rig: the same cameras in every frame
        out["depth_median_ratio"] = median_ratio(np.sum(hists, 0))
    return out


def depth_abs_rel_draws(frames: Sequence[str], sums: Mapping[str, DepthSums], counts: np.ndarray) -> np.ndarray:
    """AbsRel [R] of each resample: ``counts`` [R, F] frame multiplicities over ``frames`` (ids, in that order)."""
    per_frame = np.array([[sums[f].sums[0, 0], sums[f].sums[0, 1]] for f in frames])  # [F, 2]
    totals = counts.astype(np.float64) @ per_frame  # [R, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(totals[:, 0] > 0, totals[:, 1] / totals[:, 0], np.nan)

