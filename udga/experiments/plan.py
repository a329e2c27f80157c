"""What a reproduction runs and where: seeds, tasks, rows, the output files and the runs' folders."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from udga.experiments.steps import Steps

__all__ = ["Plan", "CMD"]

CMD = "bash scripts/reproduce_synthetic.sh"  # how the pending rows and the releases name this reproduction


@dataclass
class Plan:
    """What to reproduce and where. ``rows``: ``all``, ``headline`` (DT, Oracle, DG, UDGA 5 % only)
    or a comma list of the other main-table rows; ``works``: the runs' folder (``<task>_seed<s>/``),
    except lyft2nusc seed 0, which lives in ``qs_work`` (the quickstart makes the same four);
    ``budgets``: training-frame multiples; ``budget_runs``: which of dt, dg, dg_ov;
    ``train_scenes``: the preset's train scenes (a budget of m adds (m - 1) x this many); ``tag``: see the field."""

    steps: Steps
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    tasks: list[str] = field(default_factory=lambda: ["lyft2nusc", "nusc2nusc_height"])
    rows: str = "all"
    out: Path = Path("results/synthetic")
    md: Path = Path("docs/results.md")
    img: Path = Path("docs/img")
    works: Path = Path("work_dirs/synthetic")
    qs_work: Path = Path("work_dirs/quickstart")
    recal_frames: int = 36
    budgets: list[int] = field(default_factory=lambda: [1, 2, 4])
    budget_runs: list[str] = field(default_factory=lambda: ["dt", "dg", "dg_ov"])
    train_scenes: int = 18
    tag: str = ""  # the released stage's files get "_<tag>" (a second machine's rows, which pair only among themselves)

    @property
    def first(self) -> int:
        return self.seeds[0]

    def work_of(self, task: str, seed: int) -> Path:
        return self.qs_work if (task, seed) == ("lyft2nusc", 0) else self.works / f"{task}_seed{seed}"

    def want(self, row: str) -> bool:
        return self.rows == "all" or row in self.rows.split(",")
