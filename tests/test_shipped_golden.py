"""Refactors change no number: the shipped checkpoints (results/synthetic/checkpoints) evaluated on a
tiny synthetic world must give the stored golden metrics and box statistics.

A change that moves any number fails here. When the shipped checkpoints themselves are replaced
(``STAGES=ship bash scripts/reproduce_synthetic.sh``), or a change of the numbers is intended and
documented, rewrite the golden file with ``UDGA_WRITE_GOLDEN=1 python -m pytest tests/test_shipped_golden.py``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RELEASES = ROOT / "results" / "synthetic" / "checkpoints"
GOLDEN = Path(__file__).parent / "golden" / "shipped_metrics.json"
NAMES = ("lyft2nusc_dt", "lyft2nusc_oracle", "lyft2nusc_dg", "lyft2nusc_dg_official", "lyft2nusc_dg_ours")
KEYS = ("nds_star", "mAP", "mATE", "mASE", "mAOE", "depth_abs_rel", "depth_rmse", "depth_entropy")


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    from udga.data.synthetic import generate

    out = tmp_path_factory.mktemp("golden_world")
    generate(str(out), ["lyft", "nusc"], scenes=2, frames=3, seed=0, width=192, height=108)  # 1 train + 1 val scene of 3 frames per rig
    return out


def _box_stats(results_file: Path) -> dict[str, float]:
    """Count, score sum and mean centre and size of every box of a nuScenes results file."""
    boxes = [b for frame in json.loads(results_file.read_text())["results"].values() for b in frame]
    n = max(len(boxes), 1)
    stats = {"boxes": float(len(boxes)), "score_sum": sum(b["detection_score"] for b in boxes)}
    for key, dims in (("translation", 3), ("size", 3)):  # (cpu_tiny predicts no velocity)
        for d in range(dims):
            stats[f"{key}_{d}"] = sum(b[key][d] for b in boxes) / n
    return stats


def _measure(name: str, world: Path, out: Path) -> dict:
    from udga.engine.evaluate import evaluate_checkpoint
    from udga.results.release import verify_release

    ckpt = RELEASES / f"{name}.pt"
    verify_release(ckpt)
    roots = [f"data.source.root={world}/lyft", f"data.target.root={world}/nusc", "data.num_workers=0",
             "eval.bootstrap_draws=0"]
    metrics = evaluate_checkpoint(str(ROOT / "configs" / "synthetic" / f"{name}.yaml"), str(ckpt), roots, out_dir=str(out))
    return {d: {"metrics": {k: m[k] for k in KEYS if m.get(k) is not None},
                "boxes": _box_stats(out / f"results_{d}.json")} for d, m in metrics.items()}


@pytest.mark.parametrize("name", NAMES)
def test_shipped_checkpoint_gives_its_golden_numbers(name, world, tmp_path):
    got = _measure(name, world, tmp_path)
    if os.environ.get("UDGA_WRITE_GOLDEN") == "1":
        golden = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
        golden[name] = got
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
        pytest.skip(f"golden numbers of {name} written to {GOLDEN}")
    want = json.loads(GOLDEN.read_text())[name]
    assert set(got) == set(want)
    for domain in want:
        for k, v in want[domain]["metrics"].items():
            assert got[domain]["metrics"][k] == pytest.approx(v, abs=1e-4), (domain, k)  # thread counts move sums ~1e-6
        for k, v in want[domain]["boxes"].items():
            assert got[domain]["boxes"][k] == pytest.approx(v, rel=1e-4, abs=1e-5), (domain, k)
