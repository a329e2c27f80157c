"""The one scoring path shared by ``tools/eval.py`` (results mode) and the engine (model mode).

``load_ground_truth`` reads a split with the data readers; ``score`` evaluates ego-frame
predictions, adds Closed Gap, writes the metrics file and returns the metrics dict;
``score_results_file`` does the same for a nuScenes results JSON.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np

from udga.data.config import DataConfig
from udga.data.formats import read_frames
from udga.evaluation.bootstrap import bootstrap_record, bootstrap_table, paired_closed_gap, scene_draws
from udga.evaluation.boxes import NUSCENES_DETECTION_MAP, FrameBoxes, frames_from_records, scenes_from_records
from udga.evaluation.config import EvalConfig
from udga.evaluation.depth import DepthSums, depth_abs_rel_draws, summarize_depth
from udga.evaluation.metrics import EvalProtocol, MatchTable, add_closed_gap, evaluate_table, match_table
from udga.evaluation.results_io import DETECTION_NAMES, import_results, read_json
from udga.utils import get_logger
from udga.utils.files import write_json

__all__ = ["load_ground_truth", "score", "score_results_file", "BootstrapSettings"]

_LOG = get_logger(__name__)
PathLike = Union[str, Path]


def load_ground_truth(
    fmt: str, root: str, version: str, split: Optional[str],
    class_map: Optional[Mapping[str, str]] = None, **options: Any,
) -> tuple[dict[str, FrameBoxes], dict[str, np.ndarray], dict[str, str]]:
    """GT ``{frame_id: FrameBoxes}``, poses ``{frame_id: ego2global}`` and scenes ``{frame_id: scene_id}`` of one split.

    ``class_map`` maps raw categories to unified classes (default: the devkit's nuScenes
    mapping, identity for names that already are detection classes, and ``data.class_map``'s
    default, which adds e.g. Waymo's ``TYPE_VEHICLE`` -> ``car``).
    """
    records = read_frames(fmt, root, version, split, **options)
    if not records:
        raise ValueError(f"no frames in split {split!r} of {fmt} dataset {root} ({version})")
    if class_map is None:
        class_map = {**{n: n for n in DETECTION_NAMES}, **NUSCENES_DETECTION_MAP, **DataConfig().class_map}
    return (*frames_from_records(records, class_map), scenes_from_records(records))


def score(
    preds: Mapping[str, FrameBoxes],
    gt: Mapping[str, FrameBoxes],
    protocol: EvalProtocol,
    allow_missing: bool = False,
    dt: Optional[PathLike] = None,
    oracle: Optional[PathLike] = None,
    out: Optional[PathLike] = None,
    extra: Optional[Mapping[str, Any]] = None,
    allow_protocol_mismatch: bool = False,
    scenes: Optional[Mapping[str, str]] = None,
    depth: Optional[Mapping[str, DepthSums]] = None,
    depth_bins: int = 0,
    bootstrap: Optional[BootstrapSettings] = None,
) -> dict[str, Any]:
    """Evaluate, add the depth metrics, the scene-bootstrap intervals and Closed Gap, write ``out``.

    ``extra`` entries (e.g. the checkpoint or results path) are stored in the metrics too.
    Reference files scored under another protocol are an error unless ``allow_protocol_mismatch``.
    ``depth``: per-frame depth sums (model mode) over ``depth_bins`` bins. ``bootstrap``: draws
    and seed of the scene bootstrap, which needs ``scenes`` (frame id -> scene id); the
    metrics then hold ``bootstrap`` (draws and ``intervals``), and with both references whose
    draws match, ``bootstrap.intervals.closed_gap`` (paired).
    """
    if (dt is None) != (oracle is None):
        raise ValueError("Closed Gap needs both the Direct Transfer (--dt) and the Oracle (--oracle) metrics files")
    table = match_table(gt, preds, protocol, allow_missing=allow_missing)
    metrics = evaluate_table(table)
    if depth:
        metrics.update(summarize_depth({f: depth[f] for f in table.frames if f in depth}, depth_bins))
    if bootstrap is not None and bootstrap.draws > 0:
        _add_bootstrap(metrics, table, scenes, depth, bootstrap)
    if dt is not None:
        refs = read_json(dt, "Direct Transfer metrics file"), read_json(oracle, "Oracle metrics file")
        add_closed_gap(metrics, *refs, allow_protocol_mismatch=allow_protocol_mismatch, sources=(str(dt), str(oracle)))
        if "bootstrap" in metrics:
            _add_closed_gap_interval(metrics, *refs, sources=(str(dt), str(oracle)))
    metrics.update(extra or {})
    if out is not None:
        write_json(metrics, out)
        _LOG.info("metrics written to %s", out)
    return metrics


@dataclass(frozen=True)
class BootstrapSettings:
    """How to resample: ``draws`` scene resamples (0: none) from ``seed``, ``level`` intervals."""

    draws: int = 1000
    seed: int = 0
    level: float = 0.95

    @classmethod
    def from_config(cls, cfg: EvalConfig) -> "BootstrapSettings":
        return cls(draws=int(cfg.bootstrap_draws), seed=int(cfg.bootstrap_seed))


def _add_bootstrap(metrics: dict, table: MatchTable, scenes: Optional[Mapping[str, str]],
                   depth: Optional[Mapping[str, DepthSums]], settings: BootstrapSettings) -> None:
    if scenes is None:
        raise ValueError("scene bootstrap: the frames' scene ids are needed (pass scenes=, or set eval.bootstrap_draws=0)")
    draws = scene_draws(table.frames, scenes, settings.draws, settings.seed)
    samples = bootstrap_table(table, draws)
    if depth and all(f in depth for f in table.frames):
        samples["depth_abs_rel"] = depth_abs_rel_draws(table.frames, depth, draws.counts)
    metrics["bootstrap"] = bootstrap_record(samples, draws, settings.level)


def _add_closed_gap_interval(metrics: dict, dt: Mapping[str, Any], oracle: Mapping[str, Any], sources: tuple[str, str]) -> None:
    """Add the paired Closed Gap interval, or log why it cannot be formed (the references lack matching draws)."""
    try:
        metrics["bootstrap"]["intervals"]["closed_gap"] = paired_closed_gap(metrics, dt, oracle, metrics["bootstrap"]["level"])
    except ValueError as err:
        _LOG.warning("no Closed Gap interval (DT %s, Oracle %s): %s", sources[0], sources[1], err)


def score_results_file(
    results: PathLike,
    gt: Mapping[str, FrameBoxes],
    poses: Mapping[str, np.ndarray],
    protocol: EvalProtocol,
    **kwargs: Any,
) -> dict[str, Any]:
    """Score a nuScenes results JSON (global frame) against ego-frame GT; ``kwargs`` go to ``score``."""
    preds, meta = import_results(results, poses)
    return score(preds, gt, protocol, extra={"results": str(results), "results_meta": meta}, **kwargs)
