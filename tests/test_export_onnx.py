"""ONNX export (tools/export.py) of the shipped DG checkpoint for a rig_log rig: ONNX Runtime gives the PyTorch
head maps (1e-4) and boxes, the graph holds the convolutions, one softmax and one scatter-add, the file refuses
another calibration, and a base + adapter checkpoint exports with its adapters."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from udga.data.dataset import collate  # noqa: E402
from udga.data.formats.rig_log_write import convert_to_rig_log  # noqa: E402
from udga.data.synthetic import generate  # noqa: E402
from udga.engine.cli import run_cli  # noqa: E402

from tests.fixtures.tools import load_tool  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "synthetic" / "lyft2nusc_dg.yaml")
UDGA = str(ROOT / "configs" / "synthetic" / "lyft2nusc_udga.yaml")
CKPT = str(ROOT / "results" / "synthetic" / "checkpoints" / "lyft2nusc_dg.pt")
FAST = ["data.num_workers=0", "data.batch_size=1"]
SHIFT = 0.3  # metres: the "other" rig is the nusc rig with every camera moved forward
THRESHOLD = 0.3  # tools/infer.py's default score threshold


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """rig_log roots ``rl`` (the nusc rig, 1 log of 2 frames) and ``moved`` (its cameras 0.3 m forward)."""
    out = tmp_path_factory.mktemp("export")
    root = generate(str(out / "s"), ["nusc"], scenes=1, frames=2, seed=0, width=192, height=108, val_scenes=0)["roots"]["nusc"]
    convert_to_rig_log("nuscenes", root, "v1.0-trainval", ["train"], str(out / "rl"))
    shutil.copytree(out / "rl", out / "moved")
    rig = yaml.safe_load((out / "rl" / "rig.yaml").read_text())
    rig["cameras"] = [{**cam, "translation": [cam["translation"][0] + SHIFT, *cam["translation"][1:]]} for cam in rig["cameras"]]
    (out / "moved" / "rig.yaml").write_text(yaml.safe_dump(rig))
    return out


def _batches(config: str, root: Path) -> list[dict]:
    from udga.deploy.infer import _root_dataset
    from udga.engine.schema import load_config

    _, dataset = _root_dataset(load_config(config, FAST), str(root), None)
    return [collate([dataset[i]]) for i in range(len(dataset))]


def _model(config: str, checkpoint: str, base: str | None = None) -> torch.nn.Module:
    from udga.engine.evaluate import ModelSet
    from udga.engine.schema import load_config

    return ModelSet(load_config(config, FAST), torch.device("cpu"), checkpoint, base).get("checkpoint")


@pytest.fixture(scope="module")
def exported(world):
    from udga.deploy.export import export_onnx
    from udga.deploy.onnx_detector import OnnxDetector

    summary = export_onnx(CONFIG, str(world / "rl"), world / "dg.onnx", CKPT, overrides=FAST)
    return summary, OnnxDetector(world / "dg.onnx", threads=1)


def _assert_same_outputs(runtime, model, batch) -> None:
    with torch.no_grad():
        preds = model.eval()(batch)
        want_dets = model.predict(batch, preds)
    got = runtime.network(runtime.check_batch(batch))
    for g, w in zip(got, preds["task_outputs"], strict=True):
        assert set(g) == set(w)
        for key in w:
            assert g[key].shape == w[key].shape
            assert float((g[key] - w[key]).abs().max()) <= 1e-4, key
    for g, w in zip(runtime.decode(got), want_dets, strict=True):
        kg, kw = g["scores"] >= THRESHOLD, w["scores"] >= THRESHOLD
        assert int(kw.sum()) > 0 and int(kg.sum()) == int(kw.sum())  # the same boxes pass the threshold
        assert torch.equal(g["labels"][kg], w["labels"][kw])
        torch.testing.assert_close(g["boxes"][kg], w["boxes"][kw], atol=1e-4, rtol=0)
        torch.testing.assert_close(g["scores"][kg], w["scores"][kw], atol=1e-4, rtol=0)


def test_onnx_runtime_equals_pytorch_on_the_shipped_checkpoint(world, exported):
    summary, runtime = exported
    model = _model(CONFIG, CKPT)
    for batch in _batches(CONFIG, world / "rl"):
        _assert_same_outputs(runtime, model, batch)
    assert summary.max_abs_diff is not None and summary.max_abs_diff <= 1e-4
    assert summary.input_shape == (1, 6, 64, 160, 3) and summary.outputs[0] == "task0.heatmap"


def test_graph_is_convolutions_a_softmax_and_one_scatter_add(exported):
    summary, _ = exported
    ops = summary.ops
    assert ops["ScatterND"] == 1 and ops["Softmax"] == 1 and ops["Conv"] >= 40
    # the geometry is constant: no projection, inverse or cell rounding left in the graph
    assert not {"Floor", "Inverse", "MatMul", "Div", "Less", "GreaterOrEqual"} & set(ops)
    assert 0 < summary.points < 6 * 56 * 8 * 20


def test_metadata_holds_the_rig_fingerprint_of_the_bank(world, exported):
    from udga.adapters.bank import rig_distance
    from udga.data.formats.rig_log import RigLogReader
    from udga.engine.rig_bank import frame_fingerprint

    _, runtime = exported
    frame = RigLogReader(str(world / "rl")).frames(None)[0]
    assert rig_distance(frame_fingerprint(frame, (64, 160)), runtime.fingerprint).value < 0.01  # float32 batch vs float64 records
    assert runtime.fingerprint.names[1] == "CAM_FRONT" and runtime.source["checkpoint"] == CKPT


def test_exported_file_refuses_another_calibration(world, exported):
    from udga.deploy.onnx_detector import RigMismatchError

    _, runtime = exported
    (moved,) = _batches(CONFIG, world / "moved")[:1]
    with pytest.raises(RigMismatchError, match=r"another calibration.*camera CAM_FRONT_LEFT: translation by 0\.3 m"):
        runtime.predict(moved)
    (batch,) = _batches(CONFIG, world / "rl")[:1]
    rotated = dict(batch, bev_aug=torch.tensor([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])[None])
    with pytest.raises(RigMismatchError, match="BEV augmentation"):
        runtime.predict(rotated)
    five = {k: (v[:, :5] if k in ("imgs", "intrinsics", "cam2ego", "img_aug") else v) for k, v in batch.items()}
    with pytest.raises(ValueError, match=r"takes \(1, 6, 3, 64, 160\)"):
        runtime.predict(five)


def _yawed(cam2ego: torch.Tensor, camera: int, degrees: float, shift: float) -> torch.Tensor:
    """``cam2ego`` [1, N, 4, 4] with one camera turned about the ego z axis (in place) and moved along x."""
    a = np.radians(degrees)
    turn = torch.tensor([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]], dtype=torch.float64)
    out = cam2ego.clone().double()
    out[0, camera, :3, :3] = turn @ out[0, camera, :3, :3]
    out[0, camera, 0, 3] += shift
    return out.float()


def test_a_calibration_within_the_bank_tolerance_is_still_refused(world, exported):
    from udga.adapters.bank import rig_distance
    from udga.deploy.onnx_detector import RigMismatchError, calibration_fingerprint

    _, runtime = exported
    (batch,) = _batches(CONFIG, world / "rl")[:1]
    runtime.check_batch(batch)  # its own calibration passes (the float32 batch against the float64 fingerprint)
    near = dict(batch, cam2ego=_yawed(batch["cam2ego"], 2, 0.9, 0.04))  # 0.9 deg and 4 cm: one rig to the bank
    fp = runtime.fingerprint
    query = calibration_fingerprint(near["intrinsics"], near["img_aug"], near["cam2ego"], fp.names, fp.input_size)
    assert rig_distance(query, fp).value <= 1.0
    with pytest.raises(RigMismatchError, match=rf"camera {fp.names[2]}: translation by 0\.04 m, rotation by 0\.9 deg") as err:
        runtime.predict(near)
    assert fp.names[0] not in str(err.value).split("calibration than")[1]  # only the camera that differs is named
    scaled = dict(batch, intrinsics=batch["intrinsics"] * torch.tensor([1.0, 1.0, 1.0 + 1e-5]).view(1, 1, 3, 1))
    with pytest.raises(RigMismatchError, match=r"intrinsics cy by"):  # a fraction of a pixel is refused too
        runtime.predict(scaled)


def test_an_export_that_disagrees_with_pytorch_keeps_no_file(world, exported, capsys):
    from udga.deploy.export import ExportMismatchError, keep_if_agrees

    summary, _ = exported
    assert summary.max_abs_diff > 0  # so a threshold below it is a disagreement
    out = world / "strict.onnx"
    with pytest.raises(SystemExit) as err:
        run_cli(load_tool("export").main, [CONFIG, "--checkpoint", CKPT, "--root", str(world / "rl"), "--out", str(out),
                                           "--max-diff", f"{summary.max_abs_diff / 10:g}", *FAST])
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.value.code == 2 and "differs from the PyTorch model" in line and "not written" in line
    assert not out.exists() and not list(world.glob("strict.onnx*"))
    # a large disagreement: the file against a model whose head was changed after the export
    model = _model(CONFIG, CKPT)
    with torch.no_grad():
        next(model.head.parameters()).add_(0.5)
    staging = world / "copy.onnx.unchecked"
    shutil.copy(summary.path, staging)
    (batch,) = _batches(CONFIG, world / "rl")[:1]
    with pytest.raises(ExportMismatchError, match=r"max \|ONNX Runtime - PyTorch\| \d"):
        keep_if_agrees(staging, world / "copy.onnx", model, batch)
    assert not staging.exists() and not (world / "copy.onnx").exists()


def test_adapters_export_with_the_base(world, exported, capsys):
    from udga.adapters.checkpoint import save_adapter_checkpoint
    from udga.adapters.inject import inject_adapters
    from udga.deploy.onnx_detector import OnnxDetector
    from udga.engine.schema import load_config

    model = _model(UDGA, CKPT)  # the DG base
    inject_adapters(model, load_config(UDGA, FAST).adapters)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():  # trained-looking adapters: their zero-initialised up projections made non-zero
        for name, p in model.named_parameters():
            if ".adapter." in name:
                p.copy_(torch.randn(p.shape, generator=gen) * 0.05)
    adapter = save_adapter_checkpoint(model, world / "ad" / "adapter.pt", base_checkpoint=CKPT)
    out = world / "adapted.onnx"
    rc = run_cli(load_tool("export").main, [UDGA, "--checkpoint", str(adapter), "--base", CKPT, "--root",
                                            str(world / "rl"), "--out", str(out), "--no-check", *FAST])
    assert rc == 0 and f"wrote {out}" in capsys.readouterr().out
    runtime = OnnxDetector(out, threads=1)
    loaded = _model(UDGA, str(adapter), CKPT)  # base + adapter.pt, as tools/infer.py loads it
    (batch,) = _batches(UDGA, world / "rl")[:1]
    _assert_same_outputs(runtime, loaded, batch)
    base_maps = exported[1].network(exported[1].check_batch(batch))[0]["heatmap"]
    assert float((runtime.network(runtime.check_batch(batch))[0]["heatmap"] - base_maps).abs().max()) > 1e-2  # the adapters are in
    assert json.loads(json.dumps(runtime.source))["base"] == CKPT


def test_bad_input_is_one_line_and_exit_2(world, capsys):
    tool = load_tool("export")
    for args, message in (([CONFIG, "--checkpoint", CKPT, "--root", str(world / "nope")], "rig log root not found"),
                          ([CONFIG, "--checkpoint", CKPT, "--root", str(world / "rl"), "--opset", "13"], "needs opset 16")):
        with pytest.raises(SystemExit) as err:
            run_cli(tool.main, [*args, "--out", str(world / "bad.onnx"), *FAST])
        assert err.value.code == 2 and message in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (world / "bad.onnx").exists()
