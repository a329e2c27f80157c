"""NDS*, mAP, TP errors, full NDS and Closed Gap over per-frame GT and predictions.

The protocol (recorded as ``protocol`` in every metrics dict / file):

- **classes**: the configured unified classes (default ``car``); mAP is the mean over
  classes of the mean AP over the thresholds {0.5, 1, 2, 4} m, each TP error the NaN-mean
  over classes (devkit rules: traffic_cone has no AOE/AVE/AAE, barrier no AVE/AAE and a
  pi-periodic AOE).
- **range** on the ego-frame box centre, for GT and predictions alike: ``square``
  |x| <= d and |y| <= d (the paper's "x, y in [-50 m, 50 m]", default) or ``radial``
  sqrt(x^2 + y^2) < d (the devkit's ego distance); d = 50 m.
- **GT filter**: GT with ``num_lidar_pts == 0`` is dropped; -1 (unknown, e.g. Lyft) is kept.
- **predictions**: at most 500 per frame (the highest scores; a warning when the cap
  bites); predictions in frames without GT are false positives; frames missing from the
  results are an error unless ``allow_missing`` (then they have no predictions).
- **NDS*** = (3 mAP + sum_{ATE, ASE, AOE} (1 - min(1, err))) / 6; the full nuScenes NDS
  (5 mAP + sum over all five TP scores) / 10 is added when the GT has velocities and
  attributes. **Closed Gap** = (NDS*_model - NDS*_DT) / (NDS*_Oracle - NDS*_DT) * 100.

Not modelled from the devkit: its bike-rack filter for bicycles/motorcycles, and its use of
LiDAR + radar points for the GT filter (the frame record carries LiDAR counts only).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Mapping, Optional

import numpy as np

from udga.evaluation.algo import TP_METRICS, MatchRecords, MetricCurves, calc_ap, calc_tp, curves_from_records, match_records
from udga.evaluation.boxes import FlatBoxes, FrameBoxes, cap_mask, flatten, range_mask
from udga.evaluation.config import EvalConfig
from udga.evaluation.results_io import DETECTION_NAMES
from udga.utils import get_logger

__all__ = ["NUSCENES_CLASS_RANGE", "EvalProtocol", "build_protocol", "check_classes", "evaluate", "closed_gap",
           "add_closed_gap", "format_table", "MatchTable", "match_table", "table_summary", "nds_star", "evaluate_table"]

_LOG = get_logger(__name__)
_SHORT = {"trans_err": "mATE", "scale_err": "mASE", "orient_err": "mAOE", "vel_err": "mAVE", "attr_err": "mAAE"}
_NDS_STAR_METRICS = ("trans_err", "scale_err", "orient_err")
# the devkit's per-class exclusions (evaluate.py) and symmetric classes (algo.py)
_NAN_METRICS = {"traffic_cone": ("attr_err", "vel_err", "orient_err"), "barrier": ("attr_err", "vel_err")}
_PI_PERIOD_CLASSES = ("barrier",)
# the devkit's detection_cvpr_2019 class_range, for eval.class_max_dist when reproducing official 10-class numbers
NUSCENES_CLASS_RANGE = {"car": 50.0, "truck": 50.0, "bus": 50.0, "trailer": 50.0, "construction_vehicle": 50.0,
                        "pedestrian": 40.0, "motorcycle": 40.0, "bicycle": 40.0, "traffic_cone": 30.0, "barrier": 30.0}


@dataclass(frozen=True)
class EvalProtocol:
    """Everything that defines a score; written into every metrics file."""

    classes: tuple[str, ...] = ("car",)  # scored classes; metrics are means over them
    range: str = "square"  # square: |x|,|y| <= d; radial: ego distance < d (ego-frame centre)
    max_dist: float = 50.0  # d, metres
    class_max_dist: dict = field(default_factory=dict)  # per-class d overriding max_dist
    filter_empty_gt: bool = True  # drop GT with num_lidar_pts == 0 (-1 unknown is kept)
    max_boxes_per_frame: int = 500  # predictions kept per frame (highest scores)
    dist_ths: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)  # matching thresholds, metres
    dist_th_tp: float = 2.0  # threshold whose matches give the TP errors
    min_recall: float = 0.1  # recall below which AP / TP errors ignore the curve
    min_precision: float = 0.1  # precision subtracted before averaging AP

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError("eval protocol: classes is empty")
        if self.range not in ("square", "radial"):
            raise ValueError(f"eval protocol: unknown range {self.range!r}; expected 'square' or 'radial'")
        if float(self.dist_th_tp) not in [float(t) for t in self.dist_ths]:
            raise ValueError(f"eval protocol: dist_th_tp {self.dist_th_tp} must be one of dist_ths {list(self.dist_ths)}")
        if self.max_boxes_per_frame < 1 or self.max_dist <= 0:
            raise ValueError("eval protocol: max_boxes_per_frame and max_dist must be positive")
        extra = sorted(set(self.class_max_dist) - set(self.classes))
        if extra:
            raise ValueError(f"eval protocol: eval.class_max_dist names {extra}, which are not in eval.classes "
                             f"{list(self.classes)}")
        bad = {k: v for k, v in self.class_max_dist.items() if not float(v) > 0}
        if bad:
            raise ValueError(f"eval protocol: eval.class_max_dist distances must be positive, got {bad}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["classes"], d["dist_ths"] = list(self.classes), list(self.dist_ths)
        d["matching"] = "nuscenes-devkit greedy xy centre distance"
        return d


def check_classes(classes: Iterable[str], gt_classes: Iterable[str], source: str) -> None:
    """Raise for scored classes that are neither nuScenes detection names nor in ``gt_classes``.

    ``gt_classes``: the unified names the GT can carry (the values of its class mapping, or
    the names found in the GT); ``source`` says where they come from, for the message.
    """
    gt_classes = {str(c) for c in gt_classes}
    unknown = [c for c in classes if c not in DETECTION_NAMES and c not in gt_classes]
    if unknown:
        raise ValueError(
            f"eval.classes {unknown} are neither nuScenes detection names {list(DETECTION_NAMES)} nor classes of "
            f"{source} {sorted(gt_classes)}; check eval.classes and the GT class mapping (data.class_map / --class-map)"
        )


def build_protocol(cfg: EvalConfig, class_map: Optional[Mapping[str, str]] = None) -> EvalProtocol:
    """The one translation of the ``eval`` config section into an ``EvalProtocol``.

    With ``class_map`` (the GT's raw category -> unified class) the classes are checked against it.
    """
    if class_map is not None:
        check_classes(cfg.classes, class_map.values(), "the GT class mapping")
    return EvalProtocol(
        classes=tuple(cfg.classes), range=cfg.range, max_dist=float(cfg.max_dist),
        class_max_dist=dict(cfg.class_max_dist), filter_empty_gt=cfg.filter_empty_gt,
        max_boxes_per_frame=cfg.max_boxes_per_frame, dist_ths=tuple(float(t) for t in cfg.dist_ths),
        dist_th_tp=float(cfg.dist_th_tp), min_recall=cfg.min_recall, min_precision=cfg.min_precision,
    )


def _check_frames(gt: Mapping[str, FrameBoxes], preds: Mapping[str, FrameBoxes], allow_missing: bool) -> list[str]:
    """Frame ids in devkit list order (results order, then missing frames); raise on mismatch."""
    extra = [f for f in preds if f not in gt]
    if extra:
        raise ValueError(f"results contain {len(extra)} frame(s) that are not in the evaluated split, e.g. {extra[:3]}")
    missing = [f for f in gt if f not in preds]
    if missing and not allow_missing:
        raise ValueError(
            f"results miss {len(missing)} of {len(gt)} frames of the split, e.g. {missing[:3]}; "
            "use --allow-missing (allow_missing=True) to score them as frames without predictions"
        )
    if missing:
        _LOG.warning("%d frames have no results; scored as frames without predictions", len(missing))
    return list(preds) + missing


def _prepare(gt: Mapping[str, FrameBoxes], preds: Mapping[str, FrameBoxes], order: list[str],
             p: EvalProtocol) -> tuple[FlatBoxes, FlatBoxes]:
    """Validated, filtered GT and capped, filtered predictions of all frames in ``order``."""
    fg = flatten([gt[f] for f in order], is_pred=False, frame_ids=order)
    fg.validate(order, is_pred=False)
    keep = range_mask(fg.boxes.xy, fg.names, p.range, p.max_dist, p.class_max_dist)
    if p.filter_empty_gt:
        keep &= fg.num_lidar_pts != 0
    fp = flatten([preds.get(f) for f in order], is_pred=True, frame_ids=order)
    fp.validate(order, is_pred=True)
    cap = cap_mask(fp.boxes.frame, fp.boxes.score, p.max_boxes_per_frame)
    if not cap.all():
        over = np.unique(fp.boxes.frame[~cap])
        _LOG.warning("%d frame(s) had more than %d predictions; kept the highest scores (e.g. frame %s lost %d)",
                     len(over), p.max_boxes_per_frame, order[over[0]], int((fp.boxes.frame[~cap] == over[0]).sum()))
    fp = fp.select(cap)
    return fg.select(keep), fp.select(range_mask(fp.boxes.xy, fp.names, p.range, p.max_dist, p.class_max_dist))


def _class_metrics(curves: dict[float, MetricCurves], name: str, p: EvalProtocol) -> dict[str, Any]:
    ap = {str(t): calc_ap(curves[float(t)], p.min_recall, p.min_precision) for t in p.dist_ths}
    out: dict[str, Any] = {"ap": ap, "mean_ap": float(np.mean(list(ap.values())))}
    tp_curves = curves[float(p.dist_th_tp)]
    for m in TP_METRICS + ("orient_err_pi",):
        nan = (m if m != "orient_err_pi" else "orient_err") in _NAN_METRICS.get(name, ())
        out[m] = math.nan if nan else calc_tp(tp_curves, p.min_recall, m)
    return out


def _score(err: float) -> float:
    return max(0.0, 1.0 - err)  # NaN -> 0, like the devkit


@dataclass
class MatchTable:
    """The scored frames of one evaluation and every class's matching outcome (``match_records``):
    what a scene bootstrap needs to rescore any resample of the frames without matching again."""

    frames: list[str]  # F frame ids, in devkit list order (``MatchRecords.frame`` indexes them)
    records: dict[str, MatchRecords]  # class -> records
    protocol: EvalProtocol
    gt_has_vel_attr: bool  # the filtered GT of the scored classes carries velocities and attributes (full NDS)


def match_table(gt: Mapping[str, FrameBoxes], preds: Mapping[str, FrameBoxes], protocol: EvalProtocol,
                allow_missing: bool = False) -> MatchTable:
    """Validate, filter and match (every class, every threshold); arguments as :func:`evaluate`."""
    p = protocol
    order = _check_frames(gt, preds, allow_missing)
    check_classes(p.classes, {n for g in gt.values() for n in g.names}, "the GT boxes of the evaluated frames")
    fg, fp = _prepare(gt, preds, order, p)
    records = {}
    for name in p.classes:
        period = np.pi if name in _PI_PERIOD_CLASSES else 2 * np.pi
        records[name] = match_records(fg.of_class(name), fp.of_class(name), len(order), p.dist_ths, period)
    gcls = np.isin(fg.names, list(p.classes))
    full = bool(np.isfinite(fg.boxes.vel[gcls]).any() and (fg.boxes.attr[gcls] != "").any())
    return MatchTable(order, records, p, full)


def _mean_errors(per_class: Mapping[str, Mapping[str, Any]], keys: Iterable[str]) -> dict[str, float]:
    """NaN-mean over classes of each TP error (NaN when every class has NaN)."""
    errs = {}
    for m in keys:
        vals = np.array([c[m] for c in per_class.values()], dtype=float)
        errs[m] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
    return errs


def nds_star(m_ap: float, errs: Mapping[str, float]) -> float:
    """NDS* = (3 mAP + sum over ATE, ASE, AOE of (1 - min(1, err))) / 6 (Eq. 9 of the paper)."""
    return (3 * m_ap + sum(_score(errs[m]) for m in _NDS_STAR_METRICS)) / 6


def table_summary(table: MatchTable, frame_count: Optional[np.ndarray] = None) -> dict[str, float]:
    """``nds_star``, ``mAP``, ``mATE``, ``mASE``, ``mAOE`` of the frames weighted by ``frame_count``
    ([F] ints, a resample; None: each frame once, the values of :func:`evaluate`)."""
    per_class = {name: _class_metrics(curves_from_records(rec, frame_count), name, table.protocol)
                 for name, rec in table.records.items()}
    m_ap = float(np.mean([c["mean_ap"] for c in per_class.values()]))
    errs = _mean_errors(per_class, _NDS_STAR_METRICS)
    return {"nds_star": nds_star(m_ap, errs), "mAP": m_ap, **{_SHORT[m]: errs[m] for m in _NDS_STAR_METRICS}}


def evaluate(gt: Mapping[str, FrameBoxes], preds: Mapping[str, FrameBoxes], protocol: EvalProtocol,
             allow_missing: bool = False, return_curves: bool = False) -> dict[str, Any]:
    """Score predictions against GT (both ``{frame_id: FrameBoxes}``, ego frame).

    Returns a JSON-ready dict: ``nds_star``, ``mAP``, ``mATE``, ``mASE``, ``mAOE``
    (+ ``mAVE``, ``mAAE``, ``nds`` when the GT has velocities and attributes), ``mAOE_pi``
    (the pi-periodic AOE: a diagnostic of whether the heading *axis* is right, not part of
    NDS*), ``ap`` (threshold -> mean AP over classes), ``num_gt``, ``num_pred``, ``per_class``
    and ``protocol``. With ``return_curves`` the ``MetricCurves`` are under ``"curves"``
    (``{class: {threshold: curves}}``, not JSON-ready).
    """
    return evaluate_table(match_table(gt, preds, protocol, allow_missing), return_curves)


def evaluate_table(table: MatchTable, return_curves: bool = False) -> dict[str, Any]:
    """:func:`evaluate` from an already matched :class:`MatchTable`."""
    p = table.protocol
    per_class, all_curves = {}, {}
    for name, rec in table.records.items():
        curves = curves_from_records(rec)
        all_curves[name] = curves
        per_class[name] = _class_metrics(curves, name, p) | {"num_gt": len(rec.gt_frame), "num_pred": len(rec.frame)}
    m_ap = float(np.mean([c["mean_ap"] for c in per_class.values()]))
    errs = _mean_errors(per_class, TP_METRICS + ("orient_err_pi",))
    out: dict[str, Any] = {
        "nds_star": nds_star(m_ap, errs),
        "mAP": m_ap,
        **{_SHORT[m]: errs[m] for m in _NDS_STAR_METRICS},
        "mAOE_pi": errs["orient_err_pi"],
        "ap": {str(t): float(np.mean([c["ap"][str(t)] for c in per_class.values()])) for t in p.dist_ths},
        "num_gt": int(sum(c["num_gt"] for c in per_class.values())),
        "num_pred": int(sum(c["num_pred"] for c in per_class.values())),
        "num_frames": len(table.frames),
    }
    if table.gt_has_vel_attr:
        out["mAVE"], out["mAAE"] = errs["vel_err"], errs["attr_err"]
        out["nds"] = (5 * m_ap + sum(_score(errs[m]) for m in TP_METRICS)) / 10
    out["per_class"] = per_class
    out["protocol"] = p.to_dict()
    if return_curves:
        out["curves"] = all_curves
    return out


def closed_gap(nds_model: float, nds_dt: float, nds_oracle: float) -> float:
    """Closed Gap % = (NDS*_model - NDS*_DT) / (NDS*_Oracle - NDS*_DT) * 100."""
    if nds_oracle == nds_dt:
        raise ValueError(f"Closed Gap is undefined: Oracle and Direct Transfer NDS* are equal ({nds_dt})")
    return (nds_model - nds_dt) / (nds_oracle - nds_dt) * 100.0


def _protocol_diff(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    """{key: (a value, b value)} where two protocol dicts differ (compared as JSON)."""
    a, b = json.loads(json.dumps(a)), json.loads(json.dumps(b))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def add_closed_gap(metrics: dict, dt: Mapping[str, Any], oracle: Mapping[str, Any],
                   allow_protocol_mismatch: bool = False, sources: Optional[tuple[str, str]] = None) -> dict:
    """Add ``closed_gap`` (and the two references) to a metrics dict.

    The references must have been scored under this run's protocol: a difference is an error
    showing both protocols, unless ``allow_protocol_mismatch`` (then a warning). References
    without a recorded protocol are used with a warning. ``sources``: where the (DT, Oracle)
    metrics come from (file paths), for the messages.
    """
    labels = ("Direct Transfer", "Oracle")
    if sources is not None:
        labels = tuple(f"{w} ({src})" for w, src in zip(labels, sources))
    for what, ref in zip(labels, (dt, oracle)):
        if "nds_star" not in ref:
            raise ValueError(f"{what} metrics have no 'nds_star' key")
        if "protocol" not in ref or "protocol" not in metrics:
            _LOG.warning("%s metrics record no protocol; Closed Gap assumes it is this run's", what)
            continue
        diff = _protocol_diff(metrics["protocol"], ref["protocol"])
        if not diff:
            continue
        text = "; ".join(f"{k}: this run {v[0]!r}, {what} {v[1]!r}" for k, v in diff.items())
        if not allow_protocol_mismatch:
            raise ValueError(
                f"{what} metrics were scored under a different protocol ({text}); this run's protocol: "
                f"{metrics['protocol']}; {what} protocol: {ref['protocol']}. Re-score them under this protocol, "
                "or pass allow_protocol_mismatch=True (--allow-protocol-mismatch) to compute Closed Gap anyway"
            )
        _LOG.warning("%s metrics were scored under a different protocol (%s); Closed Gap computed anyway", what, text)
    metrics["closed_gap"] = closed_gap(metrics["nds_star"], float(dt["nds_star"]), float(oracle["nds_star"]))
    metrics["closed_gap_refs"] = {"dt_nds_star": float(dt["nds_star"]), "oracle_nds_star": float(oracle["nds_star"])}
    return metrics


def format_table(metrics: Mapping[str, Any]) -> str:
    """A plain-text table: per-class AP per threshold and TP errors, then the summary."""
    ths = list(metrics["ap"].keys())
    head = ["class", "#gt", "#pred"] + [f"AP@{t}" for t in ths] + ["ATE", "ASE", "AOE", "AVE", "AAE"]
    rows = [head]
    for name, c in metrics["per_class"].items():
        rows.append([name, str(c["num_gt"]), str(c["num_pred"])] + [f"{c['ap'][t]:.4f}" for t in ths]
                    + [f"{c[m]:.4f}" for m in TP_METRICS])
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(r, widths)) for r in rows]
    intervals = metrics.get("bootstrap", {}).get("intervals", {})

    def value(key: str, label: str, fmt: str = ".4f", unit: str = "") -> str:
        ci = intervals.get(key)
        text = f"{label} {metrics[key]:{fmt}}{unit}"
        return text + (f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]" if ci else "")

    summary = [value("nds_star", "NDS*"), value("mAP", "mAP")]
    summary += [f"{k} {metrics[k]:.4f}" for k in ("mATE", "mASE", "mAOE", "mAVE", "mAAE", "nds") if k in metrics]
    if "mAOE_pi" in metrics:
        summary.append(f"(mAOE mod pi {metrics['mAOE_pi']:.4f})")
    if "closed_gap" in metrics:
        summary.append(value("closed_gap", "Closed Gap", ".2f", "%"))
    lines += ["", "  ".join(summary)]
    if "depth_abs_rel" in metrics:
        lines.append("  ".join([value("depth_abs_rel", "depth AbsRel"), f"RMSE {metrics['depth_rmse']:.3f} m",
                                f"delta1 {metrics['depth_delta1']:.4f}",
                                f"entropy {metrics['depth_entropy']:.3f} (uniform {metrics['depth_entropy_uniform']:.3f})",
                                f"cells {metrics['depth_num_cells']}"]))
        lines.append("  ".join(f"{name} m: AbsRel {b['depth_abs_rel']:.4f} ({b['depth_num_cells']} cells)"
                               for name, b in metrics.get("depth_buckets", {}).items()))
    if intervals:
        boot = metrics["bootstrap"]
        lines.append(f"[..]: {boot['level']:.0%} scene-bootstrap intervals ({boot['draws']} draws over "
                     f"{boot['num_scenes']} scenes, seed {boot['seed']})")
    prot = metrics.get("protocol", {})
    lines += [
              f"protocol: classes={prot.get('classes')} range={prot.get('range')} {prot.get('max_dist')} m "
              f"filter_empty_gt={prot.get('filter_empty_gt')} max_boxes={prot.get('max_boxes_per_frame')}"]
    return "\n".join(lines)
