"""The rig-keyed adapter bank: an adaptation run records its target rig in adapter.pt; --bank routes each
rig_log root of a mixed list to its own adapter, with the output of loading that adapter by hand; an
unknown rig runs the base model with a warning naming the nearest rig (an error with strict)."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from udga.adapters.bank import AdapterBank, RigFingerprint, Tolerance, rig_distance
from udga.data.formats.rig_log_write import convert_to_rig_log
from udga.data.synthetic import generate

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "synthetic" / "lyft2nusc_dg.yaml")
UDGA = str(ROOT / "configs" / "synthetic" / "lyft2nusc_udga.yaml")
BASE = str(ROOT / "results" / "synthetic" / "checkpoints" / "lyft2nusc_dg.pt")
FAST = ["data.num_workers=0", "data.batch_size=1"]
ADAPT = [*FAST, "train.max_iters=1", "train.eval_domains=[]", "train.tb_image_interval=0", "data.load_prev=false",
         "model.prev_depth=false", "loss.overlap_weight=0", "loss.photometric_weight=0"]
SHIFT = 0.3  # metres: the "unknown" rig is the nusc rig with every camera moved forward


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """rig_log roots ``nusc`` and ``lyft`` (labelled, 2 logs of 2 frames) and ``moved`` (nusc's cameras + 0.3 m)."""
    out = tmp_path_factory.mktemp("bank")
    roots = generate(str(out / "s"), ["nusc", "lyft"], scenes=2, frames=2, seed=0, width=192, height=108, val_scenes=1)["roots"]
    for rig, root in roots.items():
        convert_to_rig_log("nuscenes", root, "v1.0-trainval", ["train", "val"], str(out / rig))
    (out / "moved").mkdir()
    for name in ("frames.jsonl", "splits.yaml"):
        shutil.copy(out / "nusc" / name, out / "moved" / name)
    rig = yaml.safe_load((out / "nusc" / "rig.yaml").read_text())
    for cam in rig["cameras"]:
        cam["translation"][0] += SHIFT
    (out / "moved" / "rig.yaml").write_text(yaml.safe_dump(rig))
    return out


@pytest.fixture(scope="module")
def bank(world) -> Path:
    """Two adaptation runs (tools/adapt.py's function, 1 step each) on the nusc and lyft rig logs."""
    from udga.engine.run import adapt

    for rig in ("nusc", "lyft"):
        adapt(UDGA, "100pct", base=BASE, overrides=[*ADAPT, "data.target.format=rig_log",
                                                     f"data.target.root={world / rig}", f"train.work_dir={world / 'bank' / rig}"])
    return world / "bank"


def test_adaptation_records_the_target_rig_at_the_network_input(world, bank):
    import torch

    from udga.data.build import build_dataset
    from udga.engine.schema import load_config

    state = torch.load(bank / "nusc" / "adapter.pt", map_location="cpu", weights_only=True)
    fp = RigFingerprint.from_dict(state["rig_fingerprint"])
    cfg = load_config(CONFIG, [*FAST, "data.target.format=rig_log", f"data.target.root={world / 'nusc'}"])
    sample = build_dataset(cfg.data, "target", "train", train=False, depth_stride=8)[0]
    want_K = (sample["img_aug"].double() @ sample["intrinsics"].double()).numpy()  # the evaluation transform after K
    np.testing.assert_allclose(fp.K, want_K, atol=1e-4)
    np.testing.assert_allclose(fp.cam2ego, sample["cam2ego"].double().numpy(), atol=1e-6)
    assert fp.input_size == tuple(cfg.data.input_size) and len(fp) == 6 and fp.tolerance == Tolerance()
    assert RigFingerprint.from_dict(fp.to_dict()).to_dict() == fp.to_dict()


def test_distance_and_tolerance():
    K = np.tile(np.array([[100.0, 0, 80], [0, 100.0, 32], [0, 0, 1]]), (2, 1, 1))
    T = np.tile(np.eye(4), (2, 1, 1))
    ref = RigFingerprint(("a", "b"), K, T, (64, 160))
    near = RigFingerprint(("a", "b"), K + 0.5 * np.eye(3)[None], T.copy(), (64, 160))
    near.cam2ego[1, 0, 3] = 0.01
    far = RigFingerprint(("a", "b"), K.copy(), T.copy(), (64, 160))
    far.cam2ego[1, 1, 3] = 0.2
    assert rig_distance(near, ref).value <= 1.0
    d = rig_distance(far, ref)
    assert d.value == pytest.approx(0.2 / 0.05) and d.camera == "b" and "translation 0.2 m" in str(d)
    assert rig_distance(RigFingerprint(("a",), K[:1], T[:1], (64, 160)), ref).value == float("inf")


def _lines(out: Path, root: str) -> list[dict]:
    return [json.loads(line) for line in (out / root / "detections.jsonl").read_text().splitlines()]


def _same(a: list[dict], b: list[dict]) -> bool:
    drop = lambda rows: [{k: v for k, v in r.items() if k != "model"} for r in rows]  # noqa: E731
    return drop(a) == drop(b)


def test_mixed_logs_are_routed_to_their_own_adapters(world, bank, caplog):
    from udga.deploy.infer import infer

    roots = [str(world / r) for r in ("nusc", "lyft", "moved")]
    with caplog.at_level(logging.WARNING, logger="udga.engine.rig_bank"):
        summary = infer(CONFIG, roots, world / "o_bank", BASE, FAST, bank=str(bank), split="val", progress=False)
    assert summary.models == {"nusc": 2, "lyft": 2, "base": 2}
    for rig, model in (("nusc", "nusc"), ("lyft", "lyft"), ("moved", "base")):
        assert {r["model"] for r in _lines(world / "o_bank", rig)} == {model}
    (warning,) = [r.getMessage() for r in caplog.records if r.name == "udga.engine.rig_bank" and r.levelno == logging.WARNING]
    assert "moved: 2 frame(s)" in warning and "nearest rig nusc" in warning and f"translation {SHIFT:.3g} m" in warning
    assert "running the base model" in warning
    for rig in ("nusc", "lyft"):  # the same as loading that adapter by hand
        infer(CONFIG, [str(world / rig)], world / f"o_{rig}", str(bank / rig / "adapter.pt"), FAST, base=BASE,
              split="val", progress=False)
        assert _same(_lines(world / "o_bank", rig), _lines(world / f"o_{rig}", rig))
    infer(CONFIG, [str(world / "moved"), str(world / "nusc")], world / "o_base", BASE, FAST, split="val", progress=False)
    assert _same(_lines(world / "o_bank", "moved"), _lines(world / "o_base", "moved"))
    assert not _same(_lines(world / "o_bank", "nusc"), _lines(world / "o_base", "nusc"))  # the adapter changed something


def test_strict_refuses_an_unknown_rig(world, bank):
    from udga.data.formats import read_frames
    from udga.engine.rig_bank import UnknownRigError, route_frames
    from udga.utils.files import sha256_file

    frames = read_frames("rig_log", str(world / "moved"), "unused", "val")
    b = AdapterBank(bank, sha256_file(BASE))
    assert sorted(b.names()) == ["lyft", "nusc"]
    with pytest.raises(UnknownRigError, match="nearest rig nusc"):
        route_frames(frames, b, (64, 160), strict=True, where="moved")
    assert route_frames(read_frames("rig_log", str(world / "lyft"), "unused", None), b, (64, 160)) == {"lyft": [0, 1, 2, 3]}
    with pytest.raises(FileNotFoundError, match="no adapter.pt with a rig fingerprint"):
        AdapterBank(bank, "0" * 64)  # every entry was trained on another base: left out


def test_eval_with_a_bank_scores_what_the_hand_loaded_adapter_gives(world, bank):
    """tools/eval.py --bank: the nusc rig's val frames run with its adapter; the results file is the hand-loaded one's."""
    from udga.engine.evaluate import evaluate_checkpoint

    keys = [*FAST, "data.target.format=rig_log", f"data.target.root={world / 'nusc'}", "eval.bootstrap_draws=0",
            "eval.depth_metrics=false"]
    got = evaluate_checkpoint(CONFIG, BASE, keys, domains=["target"], out_dir=str(world / "e_bank"), bank=str(bank))
    want = evaluate_checkpoint(CONFIG, str(bank / "nusc" / "adapter.pt"), keys, domains=["target"],
                               out_dir=str(world / "e_hand"), base=BASE)
    assert got["target"]["models_target"] == {"nusc": 2} and got["target"]["nds_star"] == want["target"]["nds_star"]
    read = lambda d: json.loads((world / d / "results_target.json").read_text())["results"]  # noqa: E731
    assert read("e_bank") == read("e_hand")


def test_a_rig_held_twice_is_named(world, bank, tmp_path, caplog):
    from udga.data.formats import read_frames
    from udga.engine.rig_bank import route_frames

    for name in ("a_first", "b_second"):
        (tmp_path / name).mkdir()
        shutil.copy(bank / "nusc" / "adapter.pt", tmp_path / name / "adapter.pt")
    frames = read_frames("rig_log", str(world / "nusc"), "unused", "val")
    with caplog.at_level(logging.WARNING, logger="udga.engine.rig_bank"):
        assert route_frames(frames, AdapterBank(tmp_path), (64, 160)) == {"a_first": [0, 1]}
    assert "also within tolerance, not used: b_second" in caplog.text


def _reordered(world: Path, name: str, edit, renames: tuple[str, str] = ("", "")) -> Path:
    """A copy of the nusc rig_log root whose rig.yaml cameras went through ``edit`` (a list -> a list) and whose
    frames.jsonl names camera ``renames[0]`` ``renames[1]``."""
    out = world / name
    if not out.exists():
        out.mkdir()
        shutil.copy(world / "nusc" / "splits.yaml", out / "splits.yaml")
        text = (world / "nusc" / "frames.jsonl").read_text()
        (out / "frames.jsonl").write_text(text.replace(f'"{renames[0]}":', f'"{renames[1]}":') if renames[0] else text)
        rig = yaml.safe_load((world / "nusc" / "rig.yaml").read_text())
        rig["cameras"] = edit(rig["cameras"])
        (out / "rig.yaml").write_text(yaml.safe_dump(rig))
    return out


def test_the_bank_matches_rigs_by_camera_name_not_list_order(world, bank):
    from udga.data.formats import read_frames
    from udga.engine.rig_bank import frame_fingerprint, route_frames

    b = AdapterBank(bank)
    shuffled = _reordered(world, "shuffled", lambda cams: cams[::-1])
    frames = read_frames("rig_log", str(shuffled), "unused", "val")
    assert frames[0].cameras[0].name == "CAM_BACK_RIGHT"  # listed in another order
    assert route_frames(frames, b, (64, 160)) == {"nusc": [0, 1]}
    assert rig_distance(frame_fingerprint(frames[0], (64, 160)), b.entries[1].fingerprint).value < 1e-3

    def rename(cams):
        return [{**c, "name": "CAM_FRONT_WIDE"} if c["name"] == "CAM_FRONT" else c for c in cams]

    renamed = read_frames("rig_log", str(_reordered(world, "renamed", rename, ("CAM_FRONT", "CAM_FRONT_WIDE"))), "unused", "val")
    d = rig_distance(frame_fingerprint(renamed[0], (64, 160)), b.entries[1].fingerprint)
    assert d.value == float("inf") and "other cameras" in str(d) and "CAM_FRONT_WIDE" in str(d)
    assert route_frames(renamed, b, (64, 160)) == {None: [0, 1]}  # another rig: the base, with a warning


def test_an_unreadable_bank_file_is_one_line_naming_it(world, bank, tmp_path, capsys):
    import torch

    from udga.adapters.bank import BankFileError
    from udga.engine.cli import run_cli

    from tests.fixtures.tools import load_tool

    shutil.copytree(bank, tmp_path / "b")
    (tmp_path / "b" / "broken").mkdir()
    bad = tmp_path / "b" / "broken" / "adapter.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(BankFileError, match=rf"{bad} cannot be read"):
        AdapterBank(tmp_path / "b")
    torch.save([1, 2, 3], bad)
    with pytest.raises(BankFileError, match=rf"{bad} holds a list, not an adapter checkpoint"):
        AdapterBank(tmp_path / "b")
    with pytest.raises(SystemExit) as err:
        run_cli(load_tool("infer").main, [CONFIG, "--checkpoint", BASE, "--bank", str(tmp_path / "b"), "--root",
                                          str(world / "nusc"), "--out", str(tmp_path / "o"), "--no-progress", *FAST])
    lines = capsys.readouterr().err.strip().splitlines()
    assert err.value.code == 2 and str(bad) in lines[-1] and "Traceback" not in "\n".join(lines)


def _storage_bytes(models) -> int:
    """Bytes of the distinct tensor storages of ``models`` (parameters and buffers)."""
    seen: dict[int, int] = {}
    for m in models:
        for t in [*m.parameters(), *m.buffers()]:
            seen[t.untyped_storage().data_ptr()] = t.untyped_storage().nbytes()
    return sum(seen.values())


def test_one_base_stays_resident_for_ten_rigs(world, bank, tmp_path):
    import torch

    from udga.data.dataset import collate
    from udga.engine.evaluate import ModelSet
    from udga.deploy.infer import _root_dataset
    from udga.engine.schema import load_config

    for k in range(10):  # ten vehicles; the rigs alternate between the two adapters
        (tmp_path / f"rig{k}").mkdir()
        shutil.copy(bank / ("nusc" if k % 2 == 0 else "lyft") / "adapter.pt", tmp_path / f"rig{k}" / "adapter.pt")
    cfg = load_config(CONFIG, FAST)
    models = ModelSet(cfg, torch.device("cpu"), BASE, bank=str(tmp_path))
    base = models.get("base")
    batch = collate([_root_dataset(cfg, str(world / "nusc"), "val")[1][0]])
    with torch.no_grad():
        outs, returned = {}, []
        for name in [f"rig{k}" for k in range(10)] + ["rig0", "base"]:
            model = models.get(name)
            returned.append(model)
            outs.setdefault(name, []).append(model(batch)["task_outputs"][0]["heatmap"])
        held = _storage_bytes(returned)  # every model the ten rigs and the base were given
        hand = ModelSet(cfg, torch.device("cpu"), str(tmp_path / "rig0" / "adapter.pt"), BASE).get("checkpoint")(batch)
    one = _storage_bytes([base])
    adapters = sum(t.numel() * t.element_size() for t in torch.load(tmp_path / "rig0" / "adapter.pt",
                                                                     weights_only=True)["tensors"].values())
    # the base once, one set of adapters and the copy's BatchNorm statistics (ten separate models: 10x the base)
    assert one + adapters < held < one + adapters + 0.05 * one, (held, one, adapters)
    assert torch.equal(outs["rig0"][0], outs["rig0"][1])  # swapped out and back in: the same output
    assert torch.equal(outs["rig0"][0], hand["task_outputs"][0]["heatmap"])  # = loading adapter.pt into a fresh base
    assert torch.equal(outs["rig2"][0], outs["rig0"][0]) and not torch.equal(outs["rig1"][0], outs["rig0"][0])
    assert not torch.equal(outs["base"][0], outs["rig0"][0])
