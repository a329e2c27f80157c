"""Camera-vector z-scores: a feature constant on the source rig is far out on another rig, and
the numbers equal the hand-computed BatchNorm normalisation."""

from __future__ import annotations

import pytest
import torch

from udga.data.synthetic import generate
from udga.diagnostics import bn_zscores, camera_zscores
from udga.engine.schema import load_config
from udga.models.depthnet import CAMERA_VECTOR_DIM, CAMERA_VECTOR_NAMES


def test_bn_zscores_by_hand() -> None:
    x = torch.tensor([[1.0, 10.0], [3.0, 12.0]])
    z = bn_zscores(x, torch.tensor([2.0, 10.0]), torch.tensor([4.0, 0.0]), eps=1e-4)
    torch.testing.assert_close(z, torch.tensor([0.5, 2.0 / 0.01]))
    assert len(CAMERA_VECTOR_NAMES) == CAMERA_VECTOR_DIM


def test_camera_zscores_on_two_synthetic_rigs(tmp_path) -> None:
    roots = generate(str(tmp_path), ["lyft", "nusc"], scenes=2, frames=2, seed=0, width=96, height=54)["roots"]
    cfg = load_config("configs/synthetic/lyft2nusc_dg.yaml", [f"data.source.root={roots['lyft']}",
                                                                f"data.target.root={roots['nusc']}"])
    from udga.data.build import build_dataset
    from udga.data.dataset import collate
    from udga.models.depthnet import camera_vector

    ds = build_dataset(cfg.data, "source", "val", train=False, depth_stride=cfg.model.backbone.out_stride)
    b = collate([ds[i] for i in range(min(4, len(ds)))])
    vec = camera_vector(b["intrinsics"], b["img_aug"], torch.eye(4).expand(b["imgs"].shape[0], 4, 4), b["cam2ego"]).flatten(0, 1)
    # BatchNorm statistics of the source rig's own camera vectors
    state = {"depthnet.cam_bn.running_mean": vec.mean(0), "depthnet.cam_bn.running_var": vec.var(0, unbiased=False)}
    out = camera_zscores(cfg, state)
    assert out["source"]["max"] < 10.0  # within the source's own spread
    # the synthetic lyft rig has cx = 960 px on every camera: zero variance, so nusc's cx is far out
    assert out["target"]["max"] > 100.0 and {"cx", "cy"} & set(out["target"]["largest"])
    with pytest.raises(ValueError, match="no depthnet.cam_bn statistics"):
        camera_zscores(cfg, {"depthnet.reduce.0.weight": torch.zeros(1)})


def test_photometric_scale_probe_finds_more_signal_at_the_full_input():
    from udga.diagnostics import photometric_scale_probe

    out = photometric_scale_probe(scales=(0.25, 1.0), factors=(0.85, 1.0, 1.15), frames=2)
    assert set(out) == {0.25, 1.0} and all(0 < v["valid_frac"] < 1 for v in out.values())
    assert out[1.0]["contrast"] > out[0.25]["contrast"] and out[1.0]["contrast"] > 0.2
