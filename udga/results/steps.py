"""The optimizer steps of a results record: read from the run's ``status.json`` when it is added
(:func:`udga.results.report.run_record`), or, for a record made before records held them, recomputed from the command
it ran (its ``argv``) as the trainer counts them (:func:`udga.engine.build.planned_steps`).

The claims compare rows at equal steps (:mod:`udga.results.claims`), so every record they read needs its steps:
``python tools/make_results.py steps results/synthetic/released_*.json`` fills in the missing ones.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Optional

from udga.engine.build import planned_steps
from udga.engine.schema import load_config
from udga.results.store import read_results_file, write_results_file
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["command_steps", "fill_steps", "row_steps"]


def _command(argv: list[str]) -> tuple[str, list[str], Optional[str]]:
    """(config, overrides, few-label split) of a ``tools/train.py`` or ``tools/adapt.py`` command line; the work dir,
    the base checkpoint and ``--auto-resume`` do not change the steps and are left out.

    Raises:
        ValueError: another tool, or a command line without its config.
    """
    tool, args = Path(argv[0]).name if argv else "", list(argv[1:])
    if tool == "train.py" and args:
        config, rest, split = args[0], args[1:], None
    elif tool == "adapt.py":
        named, rest = {}, []
        it = iter(args)
        for a in it:
            if a in ("--config", "--split", "--base"):
                named[a] = next(it, None)
            else:
                rest.append(a)
        if not named.get("--config") or not named.get("--split"):
            raise ValueError(f"an adaptation command without --config / --split: {argv}")
        config, split, rest = named["--config"], named["--split"], ["data.train_domain=target", *rest]
    else:
        raise ValueError(f"not a tools/train.py or tools/adapt.py command: {argv}")
    keep = [a for a in rest if not a.startswith("train.work_dir=") and not a.startswith("--")]
    return config, keep, split


def command_steps(argv: list[str]) -> int:
    """The optimizer steps the command ``argv`` (a record's) trains, on the data roots it names.

    Raises:
        ValueError: not a training or adaptation command; FileNotFoundError: its config or data is not here.
    """
    config, overrides, split = _command(argv)
    return planned_steps(load_config(config, overrides), split)


def fill_steps(path: str | os.PathLike) -> int:
    """Add ``steps`` to every record of the results file ``path`` that lacks it (from its command, computed once
    per distinct command up to the seed); returns how many were added."""
    data = read_results_file(Path(path))
    cache: dict[tuple[str, ...], int] = {}
    added = 0
    for rec in data["rows"]:
        if rec.get("steps") is not None:
            continue
        config, overrides, split = _command(list(rec.get("argv") or []))
        key = (config, str(split), *(o for o in overrides if not o.startswith("train.seed=")))
        if key not in cache:
            cache[key] = command_steps(list(rec.get("argv") or []))
        rec["steps"] = cache[key]
        added += 1
    write_results_file(Path(path), data)
    logger.info("%s: steps added to %d records", path, added)
    return added


def row_steps(records: list[Mapping[str, Any]]) -> Optional[int]:
    """The steps shared by ``records`` (one row's, on the seeds compared); None when unknown or when they differ."""
    steps = {r.get("steps") for r in records}
    return steps.pop() if len(steps) == 1 and None not in steps else None
