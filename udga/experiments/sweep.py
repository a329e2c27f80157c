"""Multirun sweeps: ``python tools/train.py CONFIG -m loss.overlap_weight=1,5,30 optim.lr=1e-3,2e-3``.

Every point of the grid (hydra's sweep grammar, :func:`udga.config.overrides.expand_sweeps`) is
trained in turn into ``<work_dir>/<point>/`` (``train.work_dir``, or the config's default work
dir, is the sweep's root), then one table of the points' **source val** metrics is written to
``<root>/sweep.json`` (a results file of kind ``selection``, readable by ``tools/make_results.py
print``) and ``<root>/sweep.md``. The table holds no target column: λ, epochs and learning rates
are chosen on the source val split, never on the target val that the paper's tables report.
Points that differ only in ``train.seed`` are one row, averaged over the seeds.

Under torchrun every process walks the same grid (each point re-joins the process group); the
table is written by rank 0.
"""

from __future__ import annotations

import logging
import os
import re
import time
from pathlib import Path
from typing import Sequence

from udga.config import ConfigError
from udga.config.overrides import expand_sweeps, parse_override, quote, sweep_keys
from udga.results.report import format_text_table, results_markdown, run_record
from udga.results.store import add_record
from udga.engine.run import train
from udga.engine.schema import load_config
from udga.engine.workdir import resolve_work_dir

logger = logging.getLogger(__name__)

__all__ = ["run_sweep", "point_name"]

SEED_KEY = "train.seed"


def _swept_items(point: Sequence[str], swept: Sequence[str]) -> list[tuple[str, str]]:
    """``(key, "key=value")`` of the items of ``point`` whose key is swept, in order."""
    keyed = [(parse_override(item)[0], item) for item in point]
    return [(key, item) for key, item in keyed if key in swept]


def point_name(point: Sequence[str], swept: Sequence[str]) -> str:
    """The folder name of one grid point: its swept ``key=value`` pairs joined by ``_``, with every
    character outside ``[A-Za-z0-9._=-]`` replaced by ``-`` (``optim.lr=0.001_train.seed=1``)."""
    return re.sub(r"[^A-Za-z0-9._=-]", "-", "_".join(item for _, item in _swept_items(point, swept)))


def _row_name(point: Sequence[str], swept: Sequence[str]) -> str:
    """The table row of a point: its swept overrides except the seed (seeds are averaged)."""
    return " ".join(item for key, item in _swept_items(point, swept) if key != SEED_KEY) or "(seeds only)"


def run_sweep(config: str, overrides: Sequence[str], resume: bool | str = False, dry_run: bool = False) -> str:
    """Train every point of the sweep in ``overrides`` and write the source-val table.

    Args:
        config: the YAML config of every point.
        overrides: fixed ``key=value`` overrides and at least one sweep (``key=a,b``,
            ``key=choice(a,b)``, ``key=range(1,4)``).
        resume: as :func:`udga.engine.run.train`, per point (``"auto"`` reuses finished points).
        dry_run: resolve and check every point's config, train nothing, write no table.
    Returns:
        The table as fixed-width text ('' for a dry run).
    Raises:
        ConfigError: a bad sweep, or ``train.eval_domains`` without ``source``.
    """
    grid = expand_sweeps(overrides)
    swept = sweep_keys(overrides)
    if "train.work_dir" in swept:
        raise ConfigError("train.work_dir cannot be swept: it is the sweep's root; every point gets its own folder in it")
    first = load_config(config, grid[0])
    if "source" not in first.train.eval_domains:
        raise ConfigError(f"a sweep chooses on the source val split: train.eval_domains must include source "
                          f"(it is {list(first.train.eval_domains)})")
    root = resolve_work_dir(first, config)
    logger.info("sweep of %d points over %s into %s", len(grid), ", ".join(swept), root)
    main_rank = os.environ.get("RANK", "0") == "0"
    table = {"kind": "selection", "task": Path(config).stem,
             "title": f"Sweep of {Path(config).name} over {', '.join(swept)}: source val",
             "note": "Chosen on the source val split (the target val is never read by the sweep)."}
    data: dict = {}
    if main_rank and not dry_run:
        (root / "sweep.json").unlink(missing_ok=True)  # the table of this grid only (finished points are re-read)
    for i, point in enumerate(grid):
        work = root / point_name(point, swept)
        logger.info("sweep point %d/%d: %s", i + 1, len(grid), " ".join(point))
        start = time.perf_counter()
        train(config, [*point, f"train.work_dir={quote(str(work))}"], resume=resume, dry_run=dry_run)
        if dry_run or not main_rank:
            continue
        record = run_record(_row_name(point, swept), work, wall_s=time.perf_counter() - start, domains=("source",))
        data = add_record(root / "sweep.json", record, table if i == 0 else None)
    if dry_run or not main_rank:
        return ""
    (root / "sweep.md").write_text(f"# {data['title']}\n\n{data['note']}\n\n{results_markdown(data)}\n", encoding="utf-8")
    text = format_text_table(data)
    logger.info("sweep table written to %s and %s", root / "sweep.json", root / "sweep.md")
    return text
