"""Two rows of a results file compared over the seeds both have: the verdict rule of docs/results.md.

A comparison holds, for ``row - ref`` on one metric and domain:

- the per-seed differences, their mean (the difference of the seed means) and their sample sd;
- the **two-level** paired 95 % interval (the verdict's): per bootstrap draw the seeds are drawn with replacement,
  and within each drawn seed that draw's scene resample, which the stored draws pair across rows
  (:func:`udga.evaluation.bootstrap.seed_scene_means`), so the interval holds the seed-to-seed spread;
- the **scene-only** paired interval (the old rule's, kept for reference): the seeds fixed, their scenes pooled;
- both rows' optimizer steps on those seeds.

**Reproduced** when the two-level interval excludes the reverse ordering, **reversed** when it excludes the claimed
one, **not resolved** otherwise; with fewer than :data:`MIN_SEEDS` seeds a verdict is an **indication**.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from udga.evaluation.bootstrap import percentile_interval, seed_scene_means
from udga.evaluation.metrics import closed_gap
from udga.results.report import aggregate, closed_gap_intervals, paired_difference
from udga.results.steps import row_steps

__all__ = ["MIN_SEEDS", "OLD_MIN_SEEDS", "Comparison", "compare", "gap_comparison", "verdict", "old_verdict"]

MIN_SEEDS = 5  # seeds a verdict needs; fewer give an indication
OLD_MIN_SEEDS = 3  # the scene-only rule's (the "old rule" column)


@dataclass(frozen=True)
class Comparison:
    """``row - ref`` (or a Closed Gap, in %) over the seeds both rows have."""

    seeds: tuple[int, ...]  # the common seeds, sorted
    per_seed: tuple[float, ...]  # per seed of ``seeds``: its own value
    point: float  # the difference of the seed means (a Closed Gap: of the seed-mean NDS*)
    two_level: Optional[tuple[float, float]]  # the verdict's interval (None without paired draws)
    scene: Optional[tuple[float, float]]  # the scene-only interval of the old rule
    steps: tuple[Optional[int], ...]  # each row's optimizer steps on ``seeds`` (None: unknown or mixed)

    @property
    def t_interval(self) -> Optional[tuple[float, float]]:
        """The 95 % t-interval of the per-seed values' mean (Student's t, n - 1 degrees of freedom; None for one
        seed): the classical seed-level check beside the bootstrap's, wider at 3 to 5 seeds."""
        n = len(self.per_seed)
        if n < 2:
            return None
        from scipy.stats import t

        m, half = sum(self.per_seed) / n, float(t.ppf(0.975, n - 1)) * self.sd / math.sqrt(n)
        return m - half, m + half

    @property
    def sd(self) -> float:
        """Sample sd (ddof 1) of :attr:`per_seed` (0 for one seed)."""
        if len(self.per_seed) < 2:
            return 0.0
        m = sum(self.per_seed) / len(self.per_seed)
        return math.sqrt(sum((v - m) ** 2 for v in self.per_seed) / (len(self.per_seed) - 1))


def verdict(lo: float, hi: float, higher_is_better: bool, seeds: int, min_seeds: int = MIN_SEEDS) -> str:
    """The protocol's word for a difference (row - ref) whose interval is [lo, hi]."""
    good, bad = (lo > 0, hi < 0) if higher_is_better else (hi < 0, lo > 0)
    word = "reproduced" if good else "reversed" if bad else "not resolved"
    return word if seeds >= min_seeds else f"indication: {word}"


def old_verdict(c: Comparison, higher_is_better: bool) -> str:
    """The scene-only rule's verdict (3 seeds; a verdict some seed contradicts says how many agree), for the column
    that shows which verdicts the two-level rule changes."""
    if c.scene is None:
        return "-"
    word = verdict(c.scene[0], c.scene[1], higher_is_better, len(c.seeds), OLD_MIN_SEEDS)
    if word.endswith(("reproduced", "reversed")):
        sign = 1.0 if word.endswith("reproduced") == higher_is_better else -1.0
        agree = sum(sign * v > 0 for v in c.per_seed)
        word += f" ({agree} of {len(c.seeds)} agree)" if agree < len(c.seeds) else ""
    return word


def _common_seeds(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[int]:
    seeds: Optional[set] = None
    for label in labels:
        have = {r.get("seed") for r in rows if r["row"] == label and r.get("seed") is not None}
        seeds = have if seeds is None else seeds & have
    return sorted(seeds or ())


def _by_seed(rows: Sequence[Mapping[str, Any]], label: str, seeds: Sequence[int]) -> list[Mapping[str, Any]]:
    """The records of ``label`` on ``seeds``, in that order (the last record of a seed when a file repeats one)."""
    found = {r.get("seed"): r for r in rows if r["row"] == label}
    return [found[s] for s in seeds]


def _draws(records: Sequence[Mapping[str, Any]], domain: str, metric: str) -> Optional[list[list[Optional[float]]]]:
    """[n seeds][R] scene-bootstrap draws of ``records`` (None when one lacks them)."""
    out = [r.get(domain, {}).get("draws", {}).get(metric) for r in records]
    return None if any(d is None for d in out) or len({len(d) for d in out}) != 1 else out


def _paired(*groups: Sequence[Mapping[str, Any]], domain: str, metric: str) -> Optional[list[np.ndarray]]:
    """Per group of records (one row's, on the same seeds) the two-level draws of the seed mean [R], the seed picks
    shared; None when a record lacks draws or the draws were made on different splits (their fingerprints)."""
    draws = [_draws(g, domain, metric) for g in groups]
    prints = {r.get(domain, {}).get("fingerprint") for g in groups for r in g}
    if any(d is None for d in draws) or len(prints) != 1 or None in prints or len({len(d[0]) for d in draws}) != 1:
        return None
    return seed_scene_means(*draws)


def compare(rows: Sequence[Mapping[str, Any]], row: str, ref: str, metric: str, domain: str) -> Optional[Comparison]:
    """``row - ref`` on ``domain``'s ``metric`` over the seeds both labels have (None when they share none, or when a
    record lacks the metric: an older evaluation)."""
    seeds = _common_seeds(rows, (row, ref))
    if not seeds:
        return None
    a, b = _by_seed(rows, row, seeds), _by_seed(rows, ref, seeds)
    if any(x.get(domain, {}).get(metric) is None for x in (*a, *b)):
        return None  # a record without the metric (an older evaluation): the cell says "not run", not a wrong number
    per_seed = tuple(float(x[domain][metric]) - float(y[domain][metric]) for x, y in zip(a, b))
    means = _paired(a, b, domain=domain, metric=metric)
    two = None if means is None else percentile_interval(means[0] - means[1])
    groups = aggregate([*a, *b])
    by = {g["row"]: g for g in groups}
    scene = paired_difference(by[row], by[ref], domain, metric)
    return Comparison(tuple(seeds), per_seed, sum(per_seed) / len(per_seed), None if two is None else tuple(two),
                      None if scene is None else (scene[1], scene[2]), (row_steps(a), row_steps(b)))


def gap_comparison(rows: Sequence[Mapping[str, Any]], model: str, dt: str, oracle: str) -> Optional[Comparison]:
    """The Closed Gap (%) of ``model`` against ``dt`` and ``oracle`` on the target NDS*, over the seeds all three
    have: per seed its own gap, the gap of the seed means, and the two-level interval (per draw the gap of the three
    rows' two-level seed means, on shared seed picks); None when they share no seed or Oracle ties DT."""
    seeds = _common_seeds(rows, (model, dt, oracle))
    if not seeds:
        return None
    groups = [_by_seed(rows, label, seeds) for label in (model, dt, oracle)]
    nds = [[float(r["target"]["nds_star"]) for r in g] for g in groups]
    mean = [sum(v) / len(v) for v in nds]
    if mean[2] == mean[1] or any(o == d for d, o in zip(nds[1], nds[2])):
        return None
    per_seed = tuple(closed_gap(m, d, o) for m, d, o in zip(*nds))
    means = _paired(*groups, domain="target", metric="nds_star")
    two = None
    if means is not None:
        m, d, o = means
        ok = np.isfinite(m) & np.isfinite(d) & np.isfinite(o) & (o != d)
        two = percentile_interval((m[ok] - d[ok]) / (o[ok] - d[ok]) * 100.0)
    scene = closed_gap_intervals(aggregate([r for g in groups for r in g])).get(model)
    return Comparison(tuple(seeds), per_seed, closed_gap(*mean), None if two is None else tuple(two),
                      None if scene is None else tuple(scene), tuple(row_steps(g) for g in groups))
