"""The torch-free runtime (udga.deploy.runtime) of an exported file: its preprocessing is the dataset's to the pixel
(undistortion and reduced decoding included), importing and running it (and tools/infer.py --onnx) never imports
torch, its boxes are PyTorch's on the shipped checkpoint, tools/infer.py --onnx writes today's detections, and a
root whose calibration is not the exported one exits 2."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from udga.data.formats.rig_log_write import convert_to_rig_log  # noqa: E402
from udga.data.synthetic import generate  # noqa: E402
from udga.deploy.runtime import Runtime, preprocess_camera  # noqa: E402

from tests.fixtures.tools import load_tool  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "synthetic" / "lyft2nusc_dg.yaml")
CKPT = str(ROOT / "results" / "synthetic" / "checkpoints" / "lyft2nusc_dg.pt")
FAST = ["data.num_workers=0", "data.batch_size=1"]
THRESHOLD = 0.3
DISTORTED = {"CAM_FRONT": [-0.12, 0.03, 0.001, -0.002, 0.0], "CAM_BACK": [0.05, -0.01, 0.0, 0.0, 0.002],
             "CAM_FRONT_LEFT": [-0.3, 0.1, 0.0, 0.0, 0.0]}
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def _edited(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst)
    rig = yaml.safe_load((dst / "rig.yaml").read_text())
    rig["cameras"] = [edit(c) for c in rig["cameras"]]
    (dst / "rig.yaml").write_text(yaml.safe_dump(rig))
    return dst


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """rig_log roots: ``rl`` (the nusc rig, 1 log of 2 frames), ``distorted`` (three cameras with lens distortion),
    ``yawed`` (CAM_FRONT turned by 0.9 deg: within the adapter bank's tolerance) and the export ``dg.onnx`` of rl."""
    from udga.deploy.export import export_onnx

    out = tmp_path_factory.mktemp("deploy")
    root = generate(str(out / "s"), ["nusc"], scenes=1, frames=2, seed=0, width=192, height=108, val_scenes=0)["roots"]["nusc"]
    convert_to_rig_log("nuscenes", root, "v1.0-trainval", ["train"], str(out / "rl"))
    _edited(out / "rl", out / "distorted", lambda c: {**c, "distortion": DISTORTED.get(c["name"], c.get("distortion"))})

    def yaw(c: dict) -> dict:
        if c["name"] != "CAM_FRONT":
            return c
        a = np.radians(0.9)
        turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        R = np.asarray(c["rotation"]) if "rotation" in c else None
        assert R is not None, "the converter writes 3x3 rotations"
        return {**c, "rotation": (turn @ R).tolist()}

    _edited(out / "rl", out / "yawed", yaw)
    export_onnx(CONFIG, str(out / "rl"), out / "dg.onnx", CKPT, overrides=FAST)
    return out


def _dataset(root: Path, overrides=()):
    from udga.deploy.infer import _root_dataset
    from udga.engine.schema import load_config

    cfg = load_config(CONFIG, [*FAST, *overrides])
    return cfg, _root_dataset(cfg, str(root), None)[1]


@pytest.mark.parametrize("root, overrides", [("rl", ()), ("distorted", ()), ("rl", ("data.reduced_decode=true",)),
                                             ("rl", ("data.target.virtual_focal={CAM_FRONT:90.0,CAM_BACK:70.0}",))])
def test_preprocessing_equals_the_dataset_to_the_pixel(world, root, overrides):
    from udga.deploy.export import camera_recipes
    from udga.deploy.onnx_detector import input_images

    cfg, dataset = _dataset(world / root, overrides)
    for i in range(len(dataset)):
        recipes = camera_recipes(dataset, i)
        want = input_images(dataset[i]["imgs"][None], cfg.data.img_mean, cfg.data.img_std)[0]  # [N, H, W, 3] RGB
        got = np.stack([preprocess_camera(c.image_path, r, cfg.data.input_size)
                        for c, r in zip(dataset.frames[i].cameras, recipes)])
        assert got.dtype == np.uint8 and np.array_equal(got, want)
        # the normalised images are the dataset's bit for bit: the uint8 pixels are what it normalised
        norm = (got.astype(np.float32) / 255.0 - np.float32(cfg.data.img_mean)) / np.float32(cfg.data.img_std)
        assert np.array_equal(norm.transpose(0, 3, 1, 2), dataset[i]["imgs"].numpy())
    if root == "distorted":
        assert sum(r.distortion is not None for r in recipes) == 3


def _frames(root: Path):
    from udga.data.formats.rig_log import RigLogReader

    return RigLogReader(str(root)).frames(None)


def test_boxes_equal_pytorch_on_the_shipped_checkpoint(world):
    from udga.data.dataset import collate
    from udga.engine.evaluate import ModelSet
    from udga.engine.schema import load_config

    runtime = Runtime(world / "dg.onnx", threads=1)
    model = ModelSet(load_config(CONFIG, FAST), torch.device("cpu"), CKPT).get("checkpoint")
    _, dataset = _dataset(world / "rl")
    for i, fr in enumerate(dataset.frames):
        got = runtime.predict({c.name: c.image_path for c in fr.cameras})
        with torch.no_grad():
            (want,) = model.predict(collate([dataset[i]]))
        kg, kw = got["scores"] >= THRESHOLD, want["scores"].numpy() >= THRESHOLD
        assert kw.sum() > 0 and kg.sum() == kw.sum()  # the same boxes pass the threshold
        assert np.array_equal(got["labels"][kg], want["labels"].numpy()[kw])
        np.testing.assert_allclose(got["boxes"][kg], want["boxes"].numpy()[kw], atol=1e-4, rtol=0)
        np.testing.assert_allclose(got["scores"][kg], want["scores"].numpy()[kw], atol=1e-4, rtol=0)


def test_importing_and_running_it_never_imports_torch(world, tmp_path):
    """A fresh process: the runtime on the rig's images, then tools/infer.py --onnx as its __main__; no torch, and no
    module of udga's model code or of the torch side of udga.deploy is loaded."""
    fr = _frames(world / "rl")[0]
    images = {c.name: c.image_path for c in fr.cameras}
    script = (
        "import json, runpy, sys\n"
        "from udga.deploy.runtime import Runtime\n"
        f"det = Runtime({str(world / 'dg.onnx')!r}, threads=1).predict({images!r})\n"
        "assert 'torch' not in sys.modules, 'the runtime imported torch'\n"
        f"sys.argv = ['tools/infer.py', {CONFIG!r}, '--onnx', {str(world / 'dg.onnx')!r}, '--root', "
        f"{str(world / 'rl')!r}, '--out', {str(tmp_path / 'o')!r}, '--threads', '1']\n"
        "try:\n"
        f"    runpy.run_path({str(ROOT / 'tools' / 'infer.py')!r}, run_name='__main__')\n"
        "except SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        "model_code = ('udga.models', 'udga.losses', 'udga.adapters', 'udga.ops', 'udga.engine', 'udga.drawing',\n"
        "              'udga.deploy.infer', 'udga.deploy.export', 'udga.deploy.onnx_detector')\n"
        "print(json.dumps({'torch': 'torch' in sys.modules, 'boxes': int(len(det['boxes'])),\n"
        "                  'heavy': sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'torchvision', 'scipy', 'orjson')),\n"
        "                  'model_code': sorted(m for m in sys.modules if m.startswith(model_code) and\n"
        "                                       not m.startswith('udga.deploy.infer_onnx'))}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report == {"torch": False, "boxes": report["boxes"], "heavy": [], "model_code": []} and report["boxes"] > 0
    assert (tmp_path / "o" / "rl" / "detections.jsonl").is_file()


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_tools_infer_onnx_writes_todays_detections(world, tmp_path, capsys):
    from udga.engine.cli import run_cli
    from udga.deploy.infer import infer

    infer(CONFIG, [str(world / "rl")], tmp_path / "torch", CKPT, FAST, score_threshold=THRESHOLD, progress=False)
    tool = load_tool("infer")
    assert tool.main([CONFIG, "--onnx", str(world / "dg.onnx"), "--root", str(world / "rl"), "--out",
                      str(tmp_path / "onnx"), "--threads", "1"]) == 0
    assert "2 frames" in capsys.readouterr().out
    want, got = _lines(tmp_path / "torch/rl/detections.jsonl"), _lines(tmp_path / "onnx/rl/detections.jsonl")
    assert [r["frame"] for r in got] == [r["frame"] for r in want] and sum(len(r["boxes"]) for r in want) > 0
    for g, w in zip(got, want):
        assert g["model"] == "onnx" and (g["log"], g["timestamp"], g["labels"], g["classes"]) == (
            w["log"], w["timestamp"], w["labels"], w["classes"])
        np.testing.assert_allclose(g["boxes"], w["boxes"], atol=1e-4, rtol=0)
        np.testing.assert_allclose(g["scores"], w["scores"], atol=1e-4, rtol=0)
    res_t = json.loads((tmp_path / "torch/rl/results_nusc.json").read_text())["results"]
    res_o = json.loads((tmp_path / "onnx/rl/results_nusc.json").read_text())["results"]
    assert sorted(res_o) == sorted(res_t)
    record = json.loads((tmp_path / "onnx/infer.json").read_text())
    assert record["frames"] == 2 and record["roots"][str(world / "rl")]["models"] == {"onnx": 2}
    for root, message in (("yawed", r"camera CAM_FRONT: rotation by 0.9 deg"), ("distorted", r"another camera CAM_FRONT")):
        with pytest.raises(SystemExit) as err:
            run_cli(tool.main, [CONFIG, "--onnx", str(world / "dg.onnx"), "--root", str(world / root), "--out",
                                str(tmp_path / root)])
        line = capsys.readouterr().err.strip().splitlines()[-1]
        assert err.value.code == 2 and message in line, line
        assert not (tmp_path / root).exists()  # refused before anything is written


def test_a_file_of_another_format_is_refused(world, tmp_path):
    import onnx

    model = onnx.load(str(world / "dg.onnx"))
    for p in model.metadata_props:
        if p.key == "udga.format":
            p.value = "udga-onnx-v1"
    onnx.save(model, str(tmp_path / "old.onnx"))
    with pytest.raises(ValueError, match="not a udga export of format udga-onnx-v2.*export it again"):
        Runtime(tmp_path / "old.onnx")
