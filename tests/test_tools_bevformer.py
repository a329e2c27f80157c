"""The synthetic BEVFormer configs through the tools on a tiny world (CPU): DT trains 2 steps and evaluates; UDGA
adapts it for 2 steps with the LayerNorm adapters only (an adapter-only checkpoint) and the detection loss only."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from tests.test_tools_train import derive, run_tool

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["data.batch_size=1", "data.num_workers=0", "optim.warmup_iters=1", "train.log_interval=1"]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("syn_bevformer")
    from udga.data.synthetic import generate

    generate(str(out), ["nusc", "lyft"], scenes=2, frames=3, seed=0, width=192, height=108)
    data = {d: {"format": "nuscenes", "root": f"{out}/{rig}", "version": "v1.0-trainval", "train_split": "train",
                "val_split": "val"} for d, rig in (("source", "nusc"), ("target", "lyft"))}
    for name in ("dt", "udga"):
        derive(ROOT / f"configs/synthetic/nusc2lyft_bevformer_{name}.yaml", out / f"{name}.yaml", {"data": data})
    return out


def test_dt_trains_evaluates_and_udga_adapts_it(world):
    dt = world / "dt_run"
    run_tool("train.py", str(world / "dt.yaml"), *SMALL, f"train.work_dir={dt}", "train.max_iters=2")
    rows = [json.loads(line) for line in (dt / "log.jsonl").read_text().splitlines()]
    steps = [r for r in rows if "eval" not in r]
    assert [r["step"] for r in steps] == [1, 2]
    assert {"loss_cls", "loss_bbox", "loss_cls_d0", "loss_bbox_d0"} <= set(steps[0])
    assert not {"loss_depth", "loss_ov", "loss_p"} & set(steps[0])  # detection loss only
    assert "nds_star" in json.loads((dt / "metrics_target.json").read_text())
    run_tool("adapt.py", "--config", str(world / "udga.yaml"), "--split", "100pct", "--base", str(dt / "latest.pt"),
             *SMALL, f"train.work_dir={world / 'udga_run'}", "train.max_iters=2", "train.eval_domains=[]")
    adapter = torch.load(world / "udga_run" / "adapter.pt", weights_only=True)
    names = {k.rsplit(".adapter.", 1)[0] for k in adapter["tensors"]}
    assert names == {"encoder.layers.0.ffn", "decoder.layers.0.ffn", "decoder.layers.1.ffn"}


def test_input_probes(world):
    """tools/eval.py --probe: with black images every val frame of one rig gets the same boxes (the model's prior
    alone: the calibration is the rig's and the eval has no augmentation); rolled cameras move each calibration
    to the next camera, images untouched."""
    from udga.engine.evaluate import PROBES

    dt = world / "dt_run"
    if not (dt / "latest.pt").is_file():
        run_tool("train.py", str(world / "dt.yaml"), *SMALL, f"train.work_dir={dt}", "train.max_iters=2")
    run_tool("eval.py", "--config", str(world / "dt.yaml"), "--checkpoint", str(dt / "latest.pt"), "--domains", "source",
             "--probe", "zero_images", f"train.work_dir={dt}")
    out = dt / "eval_val_zero_images"
    assert json.loads((out / "metrics_source.json").read_text())["probe"] == "zero_images"
    frames = json.loads((out / "results_source.json").read_text())["results"]
    ego = [sorted((round(b["size"][0], 4), round(b["detection_score"], 4)) for b in boxes) for boxes in frames.values()]
    assert len(frames) >= 2 and ego[0] and all(e == ego[0] for e in ego)  # the same boxes, whatever the frame
    batch = {"imgs": torch.rand(1, 3, 3, 4, 5), "intrinsics": torch.arange(3.0).view(1, 3, 1, 1).expand(1, 3, 3, 3),
             "cam2ego": torch.arange(3.0).view(1, 3, 1, 1).expand(1, 3, 4, 4)}
    rolled = PROBES["roll_cameras"](batch)
    assert torch.equal(rolled["imgs"], batch["imgs"]) and rolled["cam2ego"][0, :, 0, 0].tolist() == [2.0, 0.0, 1.0]
    assert rolled["intrinsics"][0, :, 0, 0].tolist() == [2.0, 0.0, 1.0]
    assert not PROBES["zero_images"](batch)["imgs"].any()
