"""Result tables of the synthetic reproduction: rows collected from run directories into
``results/synthetic/<table>.json``, aggregated over seeds, and rendered as text (the
quickstart's table), as ``docs/results.md`` and as PNG plots (cv2 only, no matplotlib).

A results file is ``{"table", "kind", "task", "title", "rows": [record, ...], "pending": [...]}``;
a record is one evaluated model (one seed): ``{"row", "seed", "config", "commit", "wall_s", "steps",
"params": {"total", "trainable"}, "source": metrics, "target": metrics,
"source_no_adapters": metrics (adapted models), "work_dir"}`` where ``metrics`` holds NDS*, mAP
and the TP errors of one domain's val split. ``kind`` is ``main`` (Closed Gap against the rows
named ``Direct Transfer`` and ``Oracle``), ``carla`` (one model on several target rigs),
``ablation``, ``study`` (variants of one model on the target only) or ``selection`` (candidate
recipes, source val first: the model-selection protocol). Metrics carry, where the
evaluation made them, the depth metrics and the scene-bootstrap intervals and draws.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import yaml

from udga.evaluation.bootstrap import BOOTSTRAP_METRICS, percentile_interval
from udga.evaluation.metrics import closed_gap
from udga.engine.workdir import read_status as _read_status
from udga.results.store import read_results_file, write_results_file
from udga.utils import get_logger
from udga.utils.markdown import markdown_table

logger = get_logger(__name__)

__all__ = ["METRIC_KEYS", "read_metrics", "run_record", "add_record", "load_tables", "aggregate",
           "closed_gaps", "closed_gap_intervals", "format_text_table", "releases_markdown", "render_markdown",
           "budget_columns", "curve_points"]

METRIC_KEYS = ("nds_star", "mAP", "mATE", "mASE", "mAOE", "num_frames")
DEPTH_RANGES = ("0-15", "15-30", "30-60")  # the depth metrics' distance buckets (m), udga.evaluation.depth
OPTIONAL_KEYS = ("mAOE_pi", "depth_abs_rel", "depth_rmse", "depth_delta1", "depth_entropy",
                 *(f"depth_abs_rel_{r}" for r in DEPTH_RANGES))  # newer metrics files only
DT, ORACLE = "Direct Transfer", "Oracle"
ROW_ORDER = (DT, ORACLE, "DG", "DT + recal", "UDGA 1%", "UDGA 5%", "UDGA 5% + recal", "UDGA 10%", "Full FT 5%", "Adapter 1%", "Adapter 5%", "SSF 1%", "SSF 5%",
             "L_d", "L_d + L_ov + L_p", "L_ov", "L_ov + L_p", "L_ov + L_p + ext aug", "nusc", "nusc_pitch", "nusc_height", "nusc_all")
KIND_ORDER = ("main", "carla", "ablation", "budget", "study", "selection")


def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    return json.loads(path.read_text(encoding="utf-8"))


def read_metrics(folder: str | os.PathLike, domain: str) -> dict[str, Any]:
    """The summary metrics of ``<folder>/metrics_<domain>.json``: ``METRIC_KEYS`` (non-finite values
    are an error naming the file), the ``OPTIONAL_KEYS`` it has (depth metrics, mAOE mod pi; None
    where not finite), the per-camera ``depth_median_ratio`` where it has one, and with a scene bootstrap its
    ``ci`` intervals, ``draws`` (4 digits) and ``fingerprint`` (for paired and seed-mean intervals)."""
    path = Path(folder) / f"metrics_{domain}.json"
    full = _read_json(path, f"metrics of domain '{domain}'")
    missing = [k for k in METRIC_KEYS if k not in full]
    if missing:
        raise ValueError(f"{path} lacks {missing}")
    out: dict[str, Any] = {k: float(full[k]) for k in METRIC_KEYS}
    bad = [k for k, v in out.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"{path}: non-finite {bad}")
    flat = dict(full)
    for r, b in (full.get("depth_buckets") or {}).items():  # {"0-15": {"depth_abs_rel": ...}, ...}
        flat[f"depth_abs_rel_{r}"] = b.get("depth_abs_rel")
    for k in OPTIONAL_KEYS:
        if k in flat:
            out[k] = float(flat[k]) if flat[k] is not None and math.isfinite(float(flat[k])) else None
    if isinstance(full.get("depth_median_ratio"), list):  # per camera, in the rig's camera order
        out["depth_median_ratio"] = [None if v is None else round(float(v), 4) for v in full["depth_median_ratio"]]
        if isinstance(full.get("cameras"), list) and len(full["cameras"]) == len(full["depth_median_ratio"]):
            out["cameras"] = list(full["cameras"])
    boot = full.get("bootstrap")
    if boot:
        out["ci"] = {k: v for k, v in boot["intervals"].items() if v is not None and k != "closed_gap"}
        out["draws"] = {k: [None if v is None else round(v, 4) for v in vals] for k, vals in boot["samples"].items()}
        out["fingerprint"] = boot["fingerprint"]
    return out


def _run_seed(path: Path) -> int:
    """``train.seed`` of a run's resolved ``config.yaml``, read as plain YAML: a long-lived stage process then reads
    runs written by a newer schema (a key added while it ran) without failing on the key it does not know."""
    raw = yaml.safe_load(path.read_text())
    try:
        return int(raw["train"]["seed"])
    except (KeyError, TypeError) as e:
        raise ValueError(f"{path}: a resolved run config without train.seed") from e


def run_record(row: str, run_dir: str | os.PathLike, metrics_dir: Optional[str] = None,
               no_adapters_dir: Optional[str] = None, wall_s: Optional[float] = None,
               domains: Sequence[str] = ("source", "target")) -> dict[str, Any]:
    """One table record from a run directory (``env.json``, ``config.yaml``'s seed) and the
    metrics of ``metrics_dir`` (default: the run's own final evaluation)."""
    run_dir = Path(run_dir)
    env = _read_json(run_dir / "env.json", "run environment (env.json)")
    seed = None
    if (run_dir / "config.yaml").is_file():
        seed = _run_seed(run_dir / "config.yaml")
    config = next((a for a in env.get("argv", []) if a.endswith(".yaml")), None)
    rec: dict[str, Any] = {
        "row": row, "seed": seed, "config": config, "argv": env.get("argv"), "commit": env.get("git_commit"),
        "git_dirty": env.get("git_dirty"), "time": env.get("time"), "platform": env.get("platform"),
        "wall_s": None if wall_s is None else round(float(wall_s), 1), "params": env.get("parameters"),
        "work_dir": str(run_dir), "steps": (_read_status(run_dir) or {}).get("total_iters"),  # optimizer steps
    }
    for domain in domains:
        rec[domain] = read_metrics(metrics_dir or run_dir, domain)
    if no_adapters_dir:
        rec["source_no_adapters"] = read_metrics(no_adapters_dir, "source")
    return rec


def load_tables(folder: str | os.PathLike) -> list[dict]:
    """Every ``*.json`` results file of ``folder``: main tables, then CARLA, then ablations (by name within)."""
    tables = [read_results_file(p) for p in sorted(Path(folder).glob("*.json"))]
    kind = lambda t: KIND_ORDER.index(t["kind"]) if t.get("kind") in KIND_ORDER else len(KIND_ORDER)  # noqa: E731
    return sorted(tables, key=lambda t: (kind(t), t["table"]))


def _mean_spread(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1) of ``values`` (0 for one value)."""
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, 0.0
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))


def _seed_draws(have: Sequence[Mapping[str, Any]], key: str) -> Optional[list[float]]:
    """Per bootstrap draw the mean over seeds of ``key`` (None without draws or when the seeds'
    draws were made on different splits: their fingerprints differ)."""
    if not have or any(key not in m.get("draws", {}) for m in have) or len({m.get("fingerprint") for m in have}) != 1:
        return None
    cols = zip(*(m["draws"][key] for m in have))
    return [math.nan if any(v is None for v in col) else sum(col) / len(col) for col in cols]


def aggregate(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Group records by ``row`` (the paper's row order): per metric ``(mean, std)`` over seeds, and
    per domain ``ci`` {metric: [lo, hi]}, the 95 % scene-bootstrap interval of the seed mean, and
    ``draws`` {metric: per-draw seed mean} where the records hold bootstrap draws.

    Returns ``[{"row", "seeds", "params", "wall_s", "<domain>": {metric: (mean, std), "ci", "draws"}}]``.
    """
    order: list[str] = []
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        if r["row"] not in groups:
            order.append(r["row"])
        groups.setdefault(r["row"], []).append(r)
    out = []
    rank = {name: i for i, name in enumerate(ROW_ORDER)}
    for name in sorted(order, key=lambda n: (rank.get(n, len(rank)), order.index(n))):  # the paper's row order
        recs = groups[name]
        agg: dict[str, Any] = {"row": name, "seeds": sorted(r.get("seed") for r in recs if r.get("seed") is not None),
                               "params": (recs[0].get("params") or {}).get("trainable"),
                               "wall_s": sum(r.get("wall_s") or 0.0 for r in recs) / len(recs),
                               "series": recs[0].get("series"), "x": recs[0].get("x"), "records": list(recs)}
        for domain in ("source", "target", "source_no_adapters"):
            have = [r[domain] for r in recs if domain in r]
            if not have:
                continue
            agg[domain] = {k: _mean_spread([m[k] for m in have]) for k in METRIC_KEYS[:5]}
            for k in OPTIONAL_KEYS:
                if all(m.get(k) is not None for m in have):
                    agg[domain][k] = _mean_spread([m[k] for m in have])
            draws = {k: _seed_draws(have, k) for k in BOOTSTRAP_METRICS}
            agg[domain]["draws"] = {k: v for k, v in draws.items() if v is not None}
            agg[domain]["fingerprint"] = have[0].get("fingerprint") if len({m.get("fingerprint") for m in have}) == 1 else None
            agg[domain]["ci"] = {k: percentile_interval(v) for k, v in agg[domain]["draws"].items()}
        out.append(agg)
    return out


def paired_difference(row: Mapping[str, Any], ref: Mapping[str, Any], domain: str = "target",
                      metric: str = "nds_star") -> Optional[tuple[float, float, float]]:
    """``row`` minus ``ref`` (two :func:`aggregate` groups) on ``metric``: the difference of their seed
    means and its paired 95 % interval (per bootstrap draw, both seed means on the same resampled
    scenes, so the val scenes' shared difficulty cancels). None without draws of the same split."""
    a, b = row.get(domain, {}), ref.get(domain, {})
    da, db = a.get("draws", {}).get(metric), b.get("draws", {}).get(metric)
    if da is None or db is None or len(da) != len(db) or a.get("fingerprint") is None or a["fingerprint"] != b.get("fingerprint"):
        return None
    interval = percentile_interval([x - y for x, y in zip(da, db)])
    return None if interval is None else (a[metric][0] - b[metric][0], interval[0], interval[1])


def closed_gaps(groups: Sequence[Mapping[str, Any]]) -> dict[str, Optional[float]]:
    """Closed Gap % of every row's mean target NDS* against the DT and Oracle rows' means."""
    by = {g["row"]: g for g in groups}
    if DT not in by or ORACLE not in by:
        return {g["row"]: None for g in groups}
    dt, oracle = by[DT]["target"]["nds_star"][0], by[ORACLE]["target"]["nds_star"][0]
    if oracle == dt:
        return {g["row"]: None for g in groups}
    return {g["row"]: (g["target"]["nds_star"][0] - dt) / (oracle - dt) * 100.0 for g in groups}


def closed_gap_intervals(groups: Sequence[Mapping[str, Any]]) -> dict[str, Optional[list[float]]]:
    """The paired 95 % interval of every row's Closed Gap: per bootstrap draw the rows' seed-mean
    target NDS* give ``(m - dt) / (oracle - dt)`` (None where a row lacks draws)."""
    by = {g["row"]: g for g in groups}
    draws = lambda row: by[row].get("target", {}).get("draws", {}).get("nds_star") if row in by else None  # noqa: E731
    dt, oracle = draws(DT), draws(ORACLE)
    out: dict[str, Optional[list[float]]] = {}
    for g in groups:
        m = draws(g["row"])
        if m is None or dt is None or oracle is None or len(m) != len(dt) or len(m) != len(oracle):
            out[g["row"]] = None
            continue
        gaps = [closed_gap(a, b, c) for a, b, c in zip(m, dt, oracle) if c != b]
        out[g["row"]] = percentile_interval(gaps)
    return out


def _fmt(ms: Optional[tuple[float, float]], digits: int = 3, ci: Optional[Sequence[float]] = None) -> str:
    """``mean``, ``mean ± std`` over seeds, then ``[lo, hi]`` (the scene-bootstrap interval) when given."""
    if ms is None:
        return "-"
    mean, spread = ms
    text = f"{mean:.{digits}f}" if spread == 0 else f"{mean:.{digits}f} ± {spread:.{digits}f}"
    return text + (f" [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]" if ci else "")


def _params(n: Optional[int]) -> str:
    return "-" if n is None else (f"{n / 1e6:.2f}M" if n >= 1e5 else f"{n / 1e3:.1f}K")


def _by_range(domain: Mapping[str, Any]) -> str:
    """``a / b / c``: the depth AbsRel per distance bucket (``DEPTH_RANGES``), ``-`` where missing."""
    vals = [domain.get(f"depth_abs_rel_{r}") for r in DEPTH_RANGES]
    return "-" if all(v is None for v in vals) else " / ".join("-" if v is None else f"{v[0]:.2f}" for v in vals)


def ablation_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """A main table's columns plus the target depth AbsRel per distance (which range a depth loss gets wrong)."""
    head, cells = main_columns(groups)
    at = head.index("Target depth entropy")
    head.insert(at, "Target AbsRel 0-15 / 15-30 / 30-60 m")
    for g, row in zip(groups, cells):
        row.insert(at, _by_range(g.get("target", {})))
    return head, cells


def main_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of a main table (Closed Gap against DT and Oracle, with its paired interval)."""
    gaps, gap_ci = closed_gaps(groups), closed_gap_intervals(groups)
    head = ["Method", "Source NDS*", "Source mAP", "Target NDS*", "Target mAP", "Closed Gap", "Target mAOE",
            "Target depth AbsRel", "Target depth entropy", "Trainable params", "Source NDS* / mAP, adapters removed", "seeds"]
    cells = []
    for g in groups:
        src, tgt, base = g.get("source", {}), g.get("target", {}), g.get("source_no_adapters")
        sci, tci = src.get("ci", {}), tgt.get("ci", {})
        gap, gci = gaps.get(g["row"]), gap_ci.get(g["row"])
        gap_text = "-" if gap is None or g["row"] in (DT, ORACLE) else f"{gap:+.1f}%" + (
            f" [{gci[0]:+.1f}, {gci[1]:+.1f}]" if gci else "")
        cells.append([g["row"], _fmt(src.get("nds_star"), ci=sci.get("nds_star")), _fmt(src.get("mAP")),
                      _fmt(tgt.get("nds_star"), ci=tci.get("nds_star")), _fmt(tgt.get("mAP"), ci=tci.get("mAP")), gap_text,
                      _fmt(tgt.get("mAOE")), _fmt(tgt.get("depth_abs_rel"), ci=tci.get("depth_abs_rel")),
                      _fmt(tgt.get("depth_entropy"), 2), _params(g["params"]),
                      f"{_fmt(base['nds_star'])} / {_fmt(base['mAP'])}" if base else "-", str(len(g["seeds"]) or 1)])
    return head, cells


def carla_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """One model on several rigs: each metric and its difference to the first row (the source rig)."""
    head = ["Evaluated on", "NDS*", "mAP", "mATE", "mASE", "mAOE", "ΔNDS*", "ΔmAP"]
    ref = groups[0]["target"] if groups else None
    cells = []
    for g in groups:
        t = g["target"]
        cells.append([g["row"], *(_fmt(t[k]) for k in ("nds_star", "mAP", "mATE", "mASE", "mAOE")),
                      f"{t['nds_star'][0] - ref['nds_star'][0]:+.3f}", f"{t['mAP'][0] - ref['mAP'][0]:+.3f}"])
    return head, cells


def study_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Variants of one model on the target val split: detection, orientation and depth, with intervals."""
    head = ["Variant", "Target NDS*", "Target mAP", "mATE", "mAOE", "mAOE mod pi", "depth AbsRel", "depth entropy", "seeds"]
    cells = []
    for g in groups:
        t = g["target"]
        ci = t.get("ci", {})
        cells.append([g["row"], _fmt(t["nds_star"], ci=ci.get("nds_star")), _fmt(t["mAP"], ci=ci.get("mAP")),
                      _fmt(t["mATE"]), _fmt(t["mAOE"]), _fmt(t.get("mAOE_pi")),
                      _fmt(t.get("depth_abs_rel"), ci=ci.get("depth_abs_rel")), _fmt(t.get("depth_entropy"), 2),
                      str(len(g["seeds"]) or 1)])
    return head, cells


def selection_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Candidate recipes: the source val columns that choose (NDS*, depth) first, the target after them."""
    head = ["Candidate", "Source NDS*", "Source depth AbsRel", "Source depth entropy", "Target NDS*",
            "Target depth AbsRel", "seeds"]
    cells = []
    for g in groups:
        src, tgt = g.get("source", {}), g.get("target", {})
        sci, tci = src.get("ci", {}), tgt.get("ci", {})
        cells.append([g["row"], _fmt(src.get("nds_star"), ci=sci.get("nds_star")),
                      _fmt(src.get("depth_abs_rel"), ci=sci.get("depth_abs_rel")), _fmt(src.get("depth_entropy"), 2),
                      _fmt(tgt.get("nds_star"), ci=tci.get("nds_star")), _fmt(tgt.get("depth_abs_rel"), ci=tci.get("depth_abs_rel")),
                      str(len(g["seeds"]) or 1)])
    return head, cells


def _matched_difference(row: Mapping[str, Any], ref: Mapping[str, Any]) -> Optional[tuple[float, float, float, int]]:
    """:func:`paired_difference` of the target NDS* on the seeds both groups have (seed for seed), and their count."""
    common = set(row["seeds"]) & set(ref["seeds"])
    if not common:
        return None
    pick = lambda g: aggregate([r for r in g["records"] if r.get("seed") in common])[0]  # noqa: E731
    diff = paired_difference(pick(row), pick(ref))
    return None if diff is None else (*diff, len(common))


def budget_columns(groups: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """A curve table (kind ``budget``): each method (``series``) at each training budget (``x``, times the
    main table's), target then source detection and depth, with intervals; and each method's target NDS*
    minus the first series' (the reference, e.g. DT) at the same budget, with its paired interval."""
    base = next((g.get("series") for g in groups if g.get("series")), None)  # the first series: the reference
    ref = {g.get("x"): g for g in groups if g.get("series") == base}
    head = ["Method", "Budget", "Target NDS*", f"Target NDS* - {base}, paired", "Target depth AbsRel",
            "Target AbsRel 0-15 / 15-30 / 30-60 m", "Target mAOE", "Source NDS*", "Source depth AbsRel", "Wall (min)", "seeds"]
    cells = []
    for g in groups:
        src, tgt = g.get("source", {}), g.get("target", {})
        sci, tci = src.get("ci", {}), tgt.get("ci", {})
        diff = _matched_difference(g, ref[g.get("x")]) if g.get("series") != base and g.get("x") in ref else None
        cells.append([g.get("series") or g["row"], "-" if g.get("x") is None else f"{g['x']:g}x",
                      _fmt(tgt.get("nds_star"), ci=tci.get("nds_star")),
                      "-" if diff is None else f"{diff[0]:+.3f} [{diff[1]:+.3f}, {diff[2]:+.3f}] ({diff[3]} seeds)",
                      _fmt(tgt.get("depth_abs_rel"), ci=tci.get("depth_abs_rel")),
                      _by_range(tgt), _fmt(tgt.get("mAOE")), _fmt(src.get("nds_star"), ci=sci.get("nds_star")),
                      _fmt(src.get("depth_abs_rel"), ci=sci.get("depth_abs_rel")), f"{g['wall_s'] / 60:.0f}",
                      str(len(g["seeds"]) or 1)])
    return head, cells


def curve_points(groups: Sequence[Mapping[str, Any]], domain: str, metric: str) -> dict[str, list[tuple[float, float, float, float]]]:
    """``{series: [(x, mean, lo, hi), ...]}`` sorted by x, from groups with ``series`` and ``x`` (lo = hi =
    mean where a row has no interval)."""
    out: dict[str, list[tuple[float, float, float, float]]] = {}
    for g in groups:
        m = g.get(domain, {}).get(metric)
        if g.get("series") is None or g.get("x") is None or m is None:
            continue
        lo, hi = g[domain].get("ci", {}).get(metric) or (m[0], m[0])
        out.setdefault(g["series"], []).append((float(g["x"]), m[0], lo, hi))
    return {k: sorted(v) for k, v in out.items()}


def table_cells(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of a results file by its ``kind``."""
    groups = aggregate(table["rows"])
    columns = {"carla": carla_columns, "study": study_columns, "selection": selection_columns,
               "budget": budget_columns, "ablation": ablation_columns}.get(table.get("kind"), main_columns)
    head, cells = columns(groups)
    return paper_column(table.get("paper"), head, cells, [g["row"] for g in groups])


def paper_column(paper: Optional[Mapping[str, Any]], head: list[str], cells: list[list[str]],
                 rows: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """Add the paper's numbers beside a table: ``paper`` is ``{"source": "Tab. ...", "columns": [...],
    "rows": {row: [value, ...]}}`` (a results file's ``paper`` field); rows the paper has not are ``-``.
    No ``paper``: ``head`` and ``cells`` unchanged."""
    if not paper:
        return head, cells
    columns, values = list(paper["columns"]), paper["rows"]
    for row, vals in values.items():
        if len(vals) != len(columns):
            raise ValueError(f"paper numbers of row '{row}': {len(vals)} values for the columns {columns}")
    head = [*head, f"Paper ({paper['source']}): {' / '.join(columns)}"]
    return head, [[*c, " / ".join(str(v) for v in values[r]) if r in values else "-"] for c, r in zip(cells, rows)]


def format_text_table(table: Mapping[str, Any]) -> str:
    """A fixed-width text table (the quickstart's printout)."""
    head, cells = table_cells(table)
    widths = [max(len(r[i]) for r in [head, *cells]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(head), "  ".join("-" * w for w in widths), *(line(r) for r in cells)])


def _camera_ratios(domain: Mapping[str, Any]) -> dict[str, float]:
    """Camera name (or ``cam i``) -> median depth ratio of one record's domain (cameras without cells left out)."""
    ratios = domain.get("depth_median_ratio") or []
    names = domain.get("cameras") or [f"cam {i}" for i in range(len(ratios))]
    return {n: v for n, v in zip(names, ratios) if v is not None}


def depth_ratio_means(groups: Sequence[Mapping[str, Any]]) -> list[tuple[str, dict[str, float], int]]:
    """Per row of :func:`aggregate`'s ``groups`` that has depth ratios: (row, camera -> the mean over seeds of the
    target's median depth ratio (predicted / LiDAR) over the source's, seeds). 1 when the depth scale carries over
    from the source rig to the target rig; cameras in the source rig's order."""
    out = []
    for g in groups:
        per_cam: dict[str, list[float]] = {}
        for r in g["records"]:
            src, tgt = _camera_ratios(r.get("source", {})), _camera_ratios(r.get("target", {}))
            for name in (n for n in src if n in tgt):  # the source rig's camera order
                per_cam.setdefault(name, []).append(tgt[name] / src[name])
        if per_cam:
            out.append((g["row"], {c: sum(v) / len(v) for c, v in per_cam.items()}, len(g["records"])))
    return out


def depth_ratio_columns(groups: Sequence[Mapping[str, Any]]) -> Optional[tuple[list[str], list[list[str]]]]:
    """:func:`depth_ratio_means` as a table (header, rows): per row and camera the mean ratio. None without such
    records."""
    cells = depth_ratio_means(groups)
    if not cells:
        return None
    cams: list[str] = []
    for _, per, _ in cells:
        cams += [c for c in per if c not in cams]
    head = ["Method", *(c.replace("CAM_", "") for c in cams), "seeds"]
    rows = [[row, *(f"{per[c]:.2f}" if c in per else "-" for c in cams), str(n)] for row, per, n in cells]
    return head, rows


def results_markdown(table: Mapping[str, Any]) -> str:
    """A results file as a GitHub markdown table, then its pending rows (row name and command), then the per-camera
    depth ratios where its records have them."""
    head, cells = table_cells(table)
    pending = [[p["row"], f"pending: `{p['command']}`"] for p in table.get("pending", [])]
    out = markdown_table(head, cells + pending)
    ratios = depth_ratio_columns(aggregate(table["rows"]))
    if ratios:
        out += ("\n\nPer camera, the target's median depth ratio (predicted / LiDAR) over the source's, mean over seeds "
                "(1: the source rig's depth scale carries over):\n\n" + markdown_table(*ratios))
    return out


def _provenance(table: Mapping[str, Any]) -> str:
    commits = sorted({(r.get("commit") or "?")[:10] + (" (dirty)" if r.get("git_dirty") else "") for r in table["rows"]})
    wall = sum(r.get("wall_s") or 0.0 for r in table["rows"])
    configs = sorted({r.get("config") or "?" for r in table["rows"]})
    return (f"Commit(s): {', '.join(commits) or '-'}; {len(table['rows'])} runs, {wall / 60:.1f} min wall in all; "
            f"configs: {', '.join(f'`{c}`' for c in configs) or '-'}.")


def releases_markdown(manifest: Mapping[str, Any], folder: str) -> str:
    """The shipped checkpoints of a release manifest (``udga.results.release``) as a markdown section."""
    files = manifest.get("files") or {}
    if not files:
        return ""
    total = sum(e["bytes"] for e in files.values())
    lines = [f"## Shipped checkpoints ({total / 1e6:.1f} MB in all, in `{folder}`)\n",
             "Made by `scripts/reproduce_synthetic.sh` (stage `ship`) from the runs of the tables above; "
             "`scripts/quickstart.sh` adapts and evaluates from them unless given `--from-scratch`, and "
             "checks every file against this SHA-256 first.\n"]
    rows = []
    for name in sorted(files):
        e = files[name]
        commit = (e.get("commit") or "?")[:10] + (" (dirty)" if e.get("git_dirty") else "")
        rows.append([name, f"`{e['file']}`", f"{e['bytes'] / 1e6:.1f}", f"`{e['sha256']}`", e.get("step"), e.get("seed"), commit,
                     f"`{e.get('command')}`"])
    head = ["Name", "File", "MB", "SHA-256", "Step", "Seed", "Commit", "Command"]
    return "\n".join(lines + [markdown_table(head, rows)]) + "\n"


def render_markdown(tables: Sequence[Mapping[str, Any]], header: str = "", img_links: Sequence[str] = (),
                    releases: str = "", extra: str = "") -> str:
    """``docs/results.md`` from the results files: each table with its provenance and pending rows,
    then ``extra`` (the truth test's section), ``releases`` (:func:`releases_markdown`) and the images."""
    parts = [header.rstrip() + "\n"] if header else []
    for t in tables:
        parts.append(f"## {t.get('title', t['table'])}\n")
        parts.append(f"Source file: `results/synthetic/{t['table']}.json`. {_provenance(t)}\n")
        if t.get("note"):
            parts.append(t["note"].rstrip() + "\n")
        parts.append(results_markdown(t) + "\n")
    if extra:
        parts.append(extra)
    if releases:
        parts.append(releases)
    for link in img_links:
        parts.append(f"![{Path(link).stem}]({link})\n")
    return "\n".join(parts)
