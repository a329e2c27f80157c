"""The train-rig x test-rig matrix of docs/results.md, from ``rigmatrix[_<tag>].json`` (the ``rigmatrix`` stage,
:mod:`udga.experiments.rigmatrix`): per train rig, each model's target NDS* and depth ratio on every test rig (means
over seeds), and per model its mean over the rigs, its worst rig and its Rig Variance (the sample sd of its rigs'
NDS*, as PCCR reports it). The rig-geometry issue's goal (:func:`goal_rows`): ours has the highest worst-rig NDS*
and the lowest Rig Variance of :data:`GOAL_MODELS`, compared on the seeds all of them have.
"""

from __future__ import annotations

import math
import statistics
from typing import Any, Mapping, Optional, Sequence

from udga.results.rows import DG_RELEASED, DT, DT_FOCAL_SCALED_LONG, OURS
from udga.utils.markdown import markdown_table

__all__ = ["GOAL_MODELS", "GOAL_SEEDS", "matrix", "summary", "goal_rows", "rigmatrix_markdown"]

GOAL_MODELS = (DT.label, DT_FOCAL_SCALED_LONG.label, DG_RELEASED.label, OURS.label)  # the goal's four; ours last
GOAL_SEEDS = 3  # seeds per model the goal needs; fewer give an indication


def _ratio(rec: Mapping[str, Any]) -> Optional[float]:
    """The cameras' median of a record's per-camera median depth ratio (predicted / LiDAR), None without one."""
    vals = [v for v in rec.get("target", {}).get("depth_median_ratio") or [] if v is not None]
    return statistics.median(vals) if vals else None


def matrix(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], dict[str, dict[str, Any]]]:
    """``{(train rig, model): {test rig: {"nds": mean NDS*, "ratio": mean depth ratio over the own rig's, "seeds": n}}}``
    over the records' seeds; the ratio is None where the own rig's cell or a ratio is missing."""
    own = {(r["train_rig"], r["model"], r.get("seed")): _ratio(r) for r in rows if r["rig"] == r["train_rig"]}
    cells: dict[tuple[str, str], dict[str, list]] = {}
    for r in rows:
        key = (r["train_rig"], r["model"])
        base, mine = own.get((r["train_rig"], r["model"], r.get("seed"))), _ratio(r)
        entry = cells.setdefault(key, {}).setdefault(r["rig"], [[], []])
        entry[0].append(float(r["target"]["nds_star"]))
        entry[1].append(None if base is None or mine is None else mine / base)
    out: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for key, per_rig in cells.items():
        out[key] = {}
        for rig, (nds, ratios) in per_rig.items():
            ok = [x for x in ratios if x is not None]
            out[key][rig] = {"nds": sum(nds) / len(nds), "ratio": sum(ok) / len(ok) if len(ok) == len(ratios) else None,
                             "seeds": len(nds)}
    return out


def summary(per_rig: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """A model's mean NDS* over its test rigs, its worst rig and NDS* there, and its Rig Variance (sample sd)."""
    nds = {rig: c["nds"] for rig, c in per_rig.items()}
    worst = min(nds, key=nds.get)
    sd = statistics.stdev(nds.values()) if len(nds) > 1 else 0.0
    return {"mean": sum(nds.values()) / len(nds), "worst_rig": worst, "worst": nds[worst], "rig_variance": sd}


def _full_seeds(rows: Sequence[Mapping[str, Any]], model: str, rigs: set[str]) -> set:
    """The seeds of ``model`` among ``rows`` that have a record on every rig of ``rigs``."""
    seeds = {r.get("seed") for r in rows if r["model"] == model}
    return {s for s in seeds if {r["rig"] for r in rows if r["model"] == model and r.get("seed") == s} >= rigs}


def goal_rows(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Per train rig: the model of :data:`GOAL_MODELS` with the highest worst-rig NDS* and the one with the lowest
    Rig Variance, each with its value, whether ours is both, and the seeds compared. Only the seeds every one of the
    four has on every test rig are read, so the models are compared on equal seeds; a train rig where they share
    none is "not run", with the models that have no full seed."""
    out = []
    rigs = {r["rig"] for r in rows}
    for train in sorted({r["train_rig"] for r in rows}):
        mine = [r for r in rows if r["train_rig"] == train and r["model"] in GOAL_MODELS]
        full = {m: _full_seeds(mine, m, rigs) for m in GOAL_MODELS}
        seeds = set.intersection(*full.values())
        if not seeds:
            missing = ", ".join(m for m, got in full.items() if not got) or "none: their seeds differ"
            out.append([train, "not run", "-", "-", f"no common seed (without one: {missing})"])
            continue
        stats = {m: summary(v) for (_, m), v in matrix([r for r in mine if r.get("seed") in seeds]).items()}
        worst = max(GOAL_MODELS, key=lambda m: stats[m]["worst"])
        steady = min(GOAL_MODELS, key=lambda m: stats[m]["rig_variance"])
        met = "yes" if worst == steady == OURS.label else "no"
        out.append([train, f"{worst} ({stats[worst]['worst']:.3f})", f"{steady} ({stats[steady]['rig_variance']:.3f})",
                    met if len(seeds) >= GOAL_SEEDS else f"indication: {met}", ", ".join(str(s) for s in sorted(seeds))])
    return out


def _cell(c: Optional[Mapping[str, Any]]) -> str:
    if c is None:
        return "-"
    return f"{c['nds']:.3f}" + ("" if c["ratio"] is None or not math.isfinite(c["ratio"]) else f" / {c['ratio']:.2f}")


def rigmatrix_markdown(tables: Sequence[Mapping[str, Any]], figures: Sequence[str] = ()) -> str:
    """The rig-matrix section of docs/results.md ("" without a ``rigmatrix`` table); ``figures``: the heatmaps'
    links, shown under it."""
    parts = []
    for t in (t for t in tables if t.get("kind") == "rigmatrix" and t["rows"]):
        m = matrix(t["rows"])
        rigs = list(dict.fromkeys(r["rig"] for r in t["rows"]))
        parts.append(f"## {t.get('title', t['table'])}\n")
        parts.append(f"Source file: `results/synthetic/{t['table']}.json` "
                     f"(`python tools/reproduce.py rigmatrix --seeds ...`). {t.get('note', '')}\n")
        parts.append("Each cell: target NDS* / depth ratio, means over the seeds. Mean, worst and Rig Variance (the "
                     "sd of NDS* across the test rigs) read every test rig, the model's own included.\n")
        body = []
        for (train, model), per_rig in sorted(m.items()):
            s = summary(per_rig)
            seeds = sorted({c["seeds"] for c in per_rig.values()})
            body.append([model, train, *(_cell(per_rig.get(rig)) for rig in rigs), f"{s['mean']:.3f}",
                         f"{s['worst']:.3f} ({s['worst_rig']})", f"{s['rig_variance']:.3f}",
                         "/".join(str(n) for n in seeds)])
        parts.append(markdown_table(["model", "trained on", *rigs, "mean", "worst", "Rig Variance", "seeds"], body) + "\n")
        parts.append(f"The goal: ours has the highest worst-rig NDS* and the lowest Rig Variance of the four models "
                     f"({'; '.join(GOAL_MODELS)}), on the seeds all four have ({GOAL_SEEDS} or more; fewer give an "
                     "indication).\n")
        parts.append(markdown_table(["trained on", "highest worst-rig NDS*", "lowest Rig Variance", "goal met",
                                     "seeds compared"], goal_rows(t["rows"])) + "\n")
    parts += [f"![{link.rsplit('/', 1)[-1].rsplit('.', 1)[0]}]({link})\n" for link in figures]
    return "\n".join(parts) + ("\n" if parts else "")
