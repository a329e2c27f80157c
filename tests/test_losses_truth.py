"""The truth test: on real batches of the synthetic DG config, the trainer's own loss function scores the
rendered true depth below every wrong hypothesis (scaled x0.6-x1.6, flat 10/20/30 m, a random scale per
camera), for L_ov (the expected form of the synthetic configs, with configs/synthetic/methods/ovrobust.yaml)
and L_p, spatial and temporal pairs separately, with augmentation on and off. The distribution form is not
truth-minimal (docs/results.md, "L_ov's truth test"): its target, j's distributions mixed at p*, is blurred
wherever depth varies, so flat maps score lower.

The world is rendered at 352x198, 2.2x the cpu_tiny input (64x160), and the truth is sampled at the rays
of the depth-cell centres through each view's augmentation (udga.data.depth.true_depth_cells).
``python tools/depth_truth.py`` prints the same table on the demo world (docs/results.md has its margins).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from udga.data.build import build_dataset
from udga.data.depth import true_depth_cells
from udga.data.synthetic import generate
from udga.engine.depth_truth import encode_logits, truth_batches, truth_table
from udga.engine.schema import load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs/synthetic/lyft2nusc_dg_ovrobust.yaml"  # the paper-text DG recipe with the truth-minimal L_ov
BEFORE = ROOT / "configs/synthetic/lyft2nusc_dg.yaml"  # today's L_ov: the temporal pairs prefer a far flat map


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("truth")
    return generate(str(out), ["lyft", "nusc"], scenes=3, frames=3, seed=0, width=352, height=198, save_depth=True, val_scenes=1)["roots"]


def _batches(world: dict, config: Path, domain: str, augment: bool, extra: tuple = ()) -> tuple:
    cfg = load_config(config, [f"data.source.root={world['lyft']}", f"data.target.root={world['nusc']}", *extra])
    ds = build_dataset(cfg.data, domain, "train", train=augment, depth_stride=cfg.model.backbone.out_stride)
    usable = [i for i in range(len(ds)) if ds.prev_frame(i) is not None]
    assert len(usable) == 4  # 2 train scenes x (3 frames - the first)
    return cfg, truth_batches(ds, usable[::2] if augment else usable[1::2])


@pytest.mark.parametrize("domain,augment", [("source", True), ("source", False), ("target", True)])
def test_the_true_depth_minimises_every_term(world, domain, augment):
    cfg, batches = _batches(world, CONFIG, domain, augment)
    rows = truth_table(cfg, batches, "interp")
    report = {r.term: (round(r.margin, 3), r.worst) for r in rows}  # the margins, shown when it fails
    assert all(r.true_value > 0 for r in rows), report
    assert all(r.margin > 0 for r in rows), report


def test_todays_temporal_l_ov_prefers_a_far_flat_map(world):
    """The test can fail: without the static-scene and far-side masks the temporal L_ov scores a flat far
    depth below the truth (moving cars and the other view seeing behind the point)."""
    cfg, batches = _batches(world, BEFORE, "source", True)
    row = truth_table(cfg, batches, "interp", ["ov_temporal"])[0]
    assert row.margin < 0 and row.worst.startswith("flat"), (row.margin, row.worst)


def test_true_depth_cells_are_exact_on_a_plane_through_any_augmentation():
    """A tilted plane rendered at 2x: the cells' depth equals the plane's depth along the cell-centre rays."""
    K = np.array([[200.0, 0, 160], [0, 200.0, 90], [0, 0, 1]])
    n, c = np.array([0.0, -1.0, -0.3]), 1.5  # plane n . X = -c in the camera frame (ground-like, tilted)
    vv, uu = np.mgrid[0:180, 0:320].astype(np.float64)
    rays = np.linalg.inv(K) @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
    t = -c / (n @ rays)
    depth = np.where(t > 0, t, 0.0).reshape(180, 320)
    aug = np.array([[0.45, 0.02, -5.0], [-0.02, 0.45, -12.0], [0, 0, 1]])  # resize, a small rotation, a crop
    cells = true_depth_cells(depth, aug, (64, 160), 8)
    off = 3.5
    vc, uc = np.mgrid[0:8, 0:20].astype(np.float64) * 8 + off
    src = np.linalg.inv(aug) @ np.stack([uc.ravel(), vc.ravel(), np.ones(uc.size)])
    r = np.linalg.inv(K) @ (src / src[2])
    expect = (-c / (n @ r)).reshape(8, 20)
    ok = (cells > 0) & (expect > 0) & (expect < 100)
    assert ok.sum() > 40
    np.testing.assert_allclose(cells[ok], expect[ok], rtol=1e-3)


def test_encoded_logits_give_the_depth_back():
    bins = (2.0, 58.0, 1.0)
    d = torch.tensor([[[[3.2, 17.77], [0.0, 80.0]]]])
    centres = 2.0 + (torch.arange(56) + 0.5)
    for encoding in ("interp", "gaussian"):
        expected = (encode_logits(d, bins, encoding).softmax(2) * centres.view(1, 1, -1, 1, 1)).sum(2)
        torch.testing.assert_close(expected, torch.tensor([[[[3.2, 17.77], [57.5, 57.5]]]]), atol=0.02 if encoding == "gaussian" else 1e-3, rtol=0)


def test_truth_tables_render_margins_and_the_closest_hypothesis(tmp_path):
    import json

    from udga.results.truth import truth_markdown

    assert truth_markdown(tmp_path) == ""
    rows = [{"domain": "source", "augment": True, "encoding": "interp", "term": t, "true": 0.1, "margin": m, "worst": w,
             "ratios": {}} for t, m, w in (("ov", -0.128, "flat30m"), ("p", 0.329, "x1.1"))]
    (tmp_path / "a.json").write_text(json.dumps(rows))
    md = truth_markdown(tmp_path)
    assert "| domain | augmentation | encoding | L_ov | L_p |" in md
    assert "| source | on | interp | -0.128 (flat30m) | +0.329 (x1.1) |" in md
    rows += [dict(rows[0], augment=False, margin=0.05, kept=0.4), dict(rows[1], augment=False, margin=0.2)]
    (tmp_path / "a.json").write_text(json.dumps(rows))
    md = truth_markdown(tmp_path)  # the summary: the smallest margin, truth-minimal rows / rows, the mean kept fraction
    assert "| file | L_ov | L_p |" in md and "| `a` | -0.128 (1/2, kept 0.40) | +0.200 (2/2) |" in md
