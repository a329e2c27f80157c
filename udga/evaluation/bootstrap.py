"""Scene-bootstrap confidence intervals for NDS*, mAP, depth AbsRel and (paired) Closed Gap.

Frames of one scene are strongly correlated (the same cars, seconds apart), so the resampling
unit is the **scene**: each draw takes as many scenes as the split has, with replacement, and
rescores the frames of the drawn scenes (a scene drawn k times counts k times). The draws
depend only on the seed and on the evaluated frames and their scenes, so two models scored on
the same split get the *same* resamples (the ``fingerprint`` says so). That makes paired
statistics possible after the fact from the stored draws: Closed Gap
``(m_k - dt_k) / (oracle_k - dt_k)`` per draw k, or the mean over seeds per draw.

The interval is the percentile interval of the draws (``level`` 0.95: the 2.5 % and 97.5 %
quantiles). Detection draws rescore the stored matching outcome (``MatchTable``); no box is
matched again, so 1,000 draws cost about as much as a few evaluations.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from udga.evaluation.metrics import MatchTable, closed_gap, table_summary

__all__ = ["BootstrapDraws", "scene_draws", "bootstrap_table", "percentile_interval", "paired_closed_gap",
           "seed_mean_interval", "bootstrap_record", "seed_scene_means", "BOOTSTRAP_METRICS", "SEED_DRAW_SEED"]

BOOTSTRAP_METRICS = ("nds_star", "mAP", "depth_abs_rel")  # the metrics whose draws are stored
SEED_DRAW_SEED = 0  # the generator's seed of the seed resamples of :func:`seed_scene_means` (fixed: a table renders the same)


@dataclass(frozen=True)
class BootstrapDraws:
    """The resamples of one evaluated split: per draw, how often each frame is taken."""

    counts: np.ndarray  # [R, F] int32: draw r takes frame f counts[r, f] times
    num_scenes: int  # S scenes in the split
    seed: int  # the generator's seed
    fingerprint: str  # hash of (seed, R, the frames and their scenes): equal fingerprints, equal draws


def scene_draws(frames: Sequence[str], scene_of: Mapping[str, str], draws: int = 1000, seed: int = 0) -> BootstrapDraws:
    """``draws`` scene resamples of ``frames`` (frame ids, in scoring order).

    Args:
        frames: F frame ids; scene_of: frame id -> scene id (every frame must have one).
        draws: R resamples; seed: the generator's seed (``np.random.default_rng``).
    Raises:
        ValueError naming a frame without a scene, or when there are no frames.
    """
    if not frames:
        raise ValueError("scene bootstrap: no frames to resample")
    if draws < 1:
        raise ValueError(f"scene bootstrap: draws must be >= 1, got {draws}")
    missing = [f for f in frames if f not in scene_of]
    if missing:
        raise ValueError(f"scene bootstrap: {len(missing)} frame(s) have no scene id, e.g. {missing[:3]}")
    scenes = sorted({str(scene_of[f]) for f in frames})
    index = {s: i for i, s in enumerate(scenes)}
    frame_scene = np.array([index[str(scene_of[f])] for f in frames], dtype=np.int64)  # [F]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(scenes), size=(draws, len(scenes)))  # [R, S] drawn scenes
    scene_counts = np.zeros((draws, len(scenes)), dtype=np.int32)
    np.add.at(scene_counts, (np.arange(draws)[:, None], picks), 1)
    key = "\n".join(f"{f}\t{scene_of[f]}" for f in sorted(frames))
    fingerprint = hashlib.sha256(f"seed={seed};draws={draws}\n{key}".encode()).hexdigest()[:16]
    return BootstrapDraws(scene_counts[:, frame_scene], len(scenes), seed, fingerprint)


def percentile_interval(samples: Sequence[float], level: float = 0.95) -> Optional[list[float]]:
    """The ``level`` percentile interval [lo, hi] of the finite samples (None if there are none)."""
    x = np.asarray(samples, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    a = (1.0 - level) / 2.0
    return [float(np.quantile(x, a)), float(np.quantile(x, 1.0 - a))]


def bootstrap_table(table: MatchTable, draws: BootstrapDraws) -> dict[str, np.ndarray]:
    """Per draw ``nds_star`` and ``mAP`` [R] of a detection :class:`MatchTable` (frames in its order).

    A draw without any GT box of some scored class leaves AP undefined: it is NaN (and left out of
    the interval) rather than the devkit's 0 for "nothing to find".
    """
    out = {"nds_star": np.full(len(draws.counts), np.nan), "mAP": np.full(len(draws.counts), np.nan)}
    for r, count in enumerate(draws.counts):
        if any(count[rec.gt_frame].sum() == 0 for rec in table.records.values()):
            continue
        s = table_summary(table, count)
        out["nds_star"][r], out["mAP"][r] = s["nds_star"], s["mAP"]
    return out


def bootstrap_record(samples: Mapping[str, np.ndarray], draws: BootstrapDraws, level: float = 0.95) -> dict[str, Any]:
    """The JSON record of a bootstrap: ``intervals`` {metric: [lo, hi]} and the draws themselves
    (rounded to 6 digits) so that paired intervals can be formed later."""
    return {
        "unit": "scene", "draws": int(len(draws.counts)), "seed": draws.seed, "level": level,
        "num_scenes": draws.num_scenes, "fingerprint": draws.fingerprint,
        "intervals": {k: percentile_interval(v, level) for k, v in samples.items()},
        "undefined_draws": {k: int(np.count_nonzero(~np.isfinite(np.asarray(v, dtype=float)))) for k, v in samples.items()},
        "samples": {k: [None if not math.isfinite(x) else round(float(x), 6) for x in v] for k, v in samples.items()},
    }


def _draws_of(metrics: Mapping[str, Any], key: str, what: str) -> tuple[np.ndarray, str]:
    boot = metrics.get("bootstrap")
    if not boot or key not in boot.get("samples", {}):
        raise ValueError(f"{what} has no bootstrap draws of {key!r}; score it with eval.bootstrap_draws > 0")
    return np.array([np.nan if v is None else v for v in boot["samples"][key]], dtype=float), str(boot["fingerprint"])


def paired_closed_gap(model: Mapping[str, Any], dt: Mapping[str, Any], oracle: Mapping[str, Any],
                      level: float = 0.95) -> list[float]:
    """The paired percentile interval of Closed Gap (%): per draw k, ``(m_k - dt_k) / (oracle_k - dt_k)``.

    All three metrics dicts must hold NDS* draws of the same split and seed (equal fingerprints);
    otherwise a ValueError says which differs. Draws where the Oracle ties DT are dropped.
    """
    m, fm = _draws_of(model, "nds_star", "the model's metrics")
    d, fd = _draws_of(dt, "nds_star", "the Direct Transfer metrics")
    o, fo = _draws_of(oracle, "nds_star", "the Oracle metrics")
    if not fm == fd == fo:
        raise ValueError(f"Closed Gap interval: the bootstrap draws differ (fingerprints model {fm}, DT {fd}, "
                         f"Oracle {fo}); score all three on the same split with the same eval.bootstrap_seed")
    ok = o != d
    gap = [closed_gap(a, b, c) for a, b, c in zip(m[ok], d[ok], o[ok])]
    interval = percentile_interval(gap, level)
    if interval is None:
        raise ValueError("Closed Gap interval: the Oracle ties Direct Transfer in every draw")
    return interval


def seed_mean_interval(runs: Sequence[Mapping[str, Any]], key: str, level: float = 0.95) -> Optional[list[float]]:
    """The interval of the mean over seeds: per draw the mean of the runs' draws (same fingerprint),
    or None when a run has no draws of ``key`` or the runs were scored on different splits."""
    arrays, prints = [], set()
    for run in runs:
        try:
            x, fp = _draws_of(run, key, "a run")
        except ValueError:
            return None
        arrays.append(x)
        prints.add(fp)
    if not arrays or len(prints) != 1:
        return None
    return percentile_interval(np.mean(np.stack(arrays), 0), level)


def seed_scene_means(*per_seed: Sequence[Sequence[float]], seed: int = SEED_DRAW_SEED) -> list[np.ndarray]:
    """The two-level bootstrap of seed means: per draw r, n seeds drawn with replacement, and within each drawn
    seed its own scene resample r (the stored draws pair scenes across rows and seeds).

    Args:
        per_seed: one or more arrays [n, R]: per seed (the same n seeds, in one order) its R scene-bootstrap draws
            of one quantity (NaN or None: undefined). The arrays share the seed picks, so rows stay paired.
        seed: the seed picks' generator seed.
    Returns:
        Per array, [R]: draw r's mean over its drawn seeds (NaN where a drawn seed's draw is undefined).
    Raises:
        ValueError when the arrays are empty or their shapes differ.
    """
    arrays = [np.array([[np.nan if v is None else v for v in row] for row in a], dtype=float) for a in per_seed]
    if not arrays or arrays[0].ndim != 2 or arrays[0].size == 0:
        raise ValueError("two-level bootstrap: needs [seeds, draws] arrays with at least one seed and one draw")
    if any(a.shape != arrays[0].shape for a in arrays):
        raise ValueError(f"two-level bootstrap: the arrays' shapes differ {[a.shape for a in arrays]}")
    n, r = arrays[0].shape
    picks = np.random.default_rng(seed).integers(0, n, size=(r, n))  # [R, n] the seeds of draw r
    cols = np.arange(r)[:, None]  # [R, 1]: draw r takes scene resample r of every drawn seed
    return [a[picks, cols].mean(axis=1) for a in arrays]
