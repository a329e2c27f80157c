"""The CUDA checks of ``pytest -m gpu`` (``scripts/gpu_check.sh``; skipped without a CUDA device):
the real detector's training step under AMP fp16 and bf16 against fp32, the speed levers on CUDA,
adapters on the detector on CUDA, model-mode evaluation on CUDA against the CPU, and a checkpoint
written by a CUDA run loaded and resumed on the CPU. voxel_pool on CUDA is in test_voxel_pool.py."""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torch import nn

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "configs" / "model"
# every loss term of Eq. 8: L_det, L_d, L_ov (edge mask off: at cpu_tiny's 8x20 cells it removes all of L_ov), L_p
ALL_TERMS = ["loss.depth_weight=3.0", "loss.overlap_weight=30.0", "loss.photometric_weight=2.0",
             "loss.overlap.form=distribution", "loss.overlap.edge_tolerance=0.0"]
CUDA = torch.device("cuda", 0)


def detector(preset: str, overrides=()):
    from udga.engine.schema import load_config
    from udga.models.build import build_detector

    cfg = load_config(MODELS / f"{preset}.yaml", [*ALL_TERMS, *overrides])
    torch.manual_seed(0)
    return build_detector(cfg.model, cfg.data.input_size).to(CUDA), cfg


def train_without_dropout(model: nn.Module) -> nn.Module:
    """Train mode (BatchNorm on batch statistics) without dropout, whose masks depend on the dtype and the
    memory format (they are drawn in memory order), so that two runs differ by their numerics only."""
    model.train()
    for m in model.modules():
        if isinstance(m, nn.Dropout):
            m.eval()
    return model


def amp_step(model: nn.Module, cfg, batch: dict, dtype, tries: int = 24) -> tuple[dict[str, float], torch.Tensor]:
    """The trainer's step: forward + Eq. 8 under autocast, scaled backward, unscale, AdamW step. fp16:
    while the scaled gradients overflow, the scaler skips the step and halves its scale (the first
    steps of a run), and the step is taken again; the gradients returned are the applied ones."""
    from udga.benchmarks.training import _loss_fn
    from udga.engine.optim import build_optimizer

    opt = build_optimizer(model, 1e-4, 1e-2)
    scaler = torch.amp.GradScaler("cuda", enabled=dtype is torch.float16)
    train_without_dropout(model)
    for _ in range(tries):
        with torch.autocast("cuda", dtype=dtype or torch.float16, enabled=dtype is not None):
            terms = _loss_fn(cfg, cfg.loss)(model, batch)
        losses = {k: v for k, v in terms.items() if k.startswith("loss")}
        assert all(v.dtype == torch.float32 and torch.isfinite(v) for v in losses.values()), losses
        opt.zero_grad(set_to_none=True)
        scaler.scale(sum(losses.values())).backward()
        scaler.unscale_(opt)
        grad = torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])
        applied = bool(torch.isfinite(grad).all())
        scaler.step(opt)  # skipped by the fp16 scaler when the gradients overflowed
        scaler.update()
        if applied:
            return {k: float(v.detach()) for k, v in losses.items()}, grad
    raise AssertionError(f"{dtype}: the gradients overflowed in {tries} tries (scale now {scaler.get_scale()})")


# (preset, AMP dtype) -> (relative tolerance of each loss term, least cosine of the whole gradient or None).
# On the CPU (bf16 autocast, dropout on with the same seed) cpu_tiny's terms were within 1 % and its
# gradient at cosine 0.96; bevdepth_r50's terms moved by up to 14 % and its gradient's direction did
# not survive (cosine 0.05), so there only its size per module is compared. fp16 keeps 3 more bits.
AMP_TOLERANCE = {("cpu_tiny", "bf16"): (0.05, 0.9), ("cpu_tiny", "fp16"): (0.02, 0.95),
                 ("bevdepth_r50", "bf16"): (0.25, None), ("bevdepth_r50", "fp16"): (0.1, None)}
DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def module_norms(model: nn.Module, grad: torch.Tensor) -> dict[str, float]:
    """The gradient's norm per top-level module (``grad`` in ``model.parameters()`` order)."""
    sizes = [(n.split(".")[0], p.numel()) for n, p in model.named_parameters() if p.grad is not None]
    out: dict[str, float] = {}
    for (name, _), part in zip(sizes, grad.split([k for _, k in sizes])):
        out[name] = out.get(name, 0.0) + float(part.float().square().sum())
    return {k: v ** 0.5 for k, v in out.items()}


@pytest.mark.parametrize("preset, amp", sorted(AMP_TOLERANCE), ids=lambda v: str(v))
def test_amp_training_step_of_the_real_detector_is_finite_and_close_to_fp32(preset, amp):
    from udga.benchmarks.model import random_batch

    rel, min_cos = AMP_TOLERANCE[(preset, amp)]
    base, cfg = detector(preset)
    batch = random_batch(cfg.model, cfg.data.input_size, 1, device=CUDA)
    ref, ref_grad = amp_step(copy.deepcopy(base).train(), cfg, batch, None)
    model = copy.deepcopy(base).train()
    got, grad = amp_step(model, cfg, batch, DTYPES[amp])
    assert set(got) == {"loss_heatmap", "loss_bbox", "loss_depth", "loss_ov", "loss_p"} and ref["loss_ov"] > 0
    for name, value in got.items():
        assert value == pytest.approx(ref[name], rel=rel, abs=1e-3), name
    assert torch.isfinite(grad).all() and all(torch.isfinite(p).all() for p in model.parameters())
    if min_cos is not None:
        assert float(nn.functional.cosine_similarity(grad.float(), ref_grad, dim=0)) > min_cos
    want = module_norms(model, ref_grad)
    for name, norm in module_norms(model, grad).items():
        assert 0.5 < norm / want[name] < 2.0, (name, norm, want[name])


def test_channels_last_and_fused_adamw_on_cuda_take_the_same_steps():
    from udga.engine.levers import apply_model_levers
    from udga.benchmarks.model import random_batch

    base, cfg = detector("cpu_tiny", ["train.channels_last=true"])
    batch = random_batch(cfg.model, cfg.data.input_size, 2, device=CUDA)
    fast = apply_model_levers(copy.deepcopy(base), cfg.train)
    assert all(m.weight.is_contiguous(memory_format=torch.channels_last) for m in fast.modules() if isinstance(m, nn.Conv2d))
    runs = []
    for model, fused in ((copy.deepcopy(base), False), (fast, True)):
        from udga.engine.optim import build_optimizer

        opt = build_optimizer(train_without_dropout(model), 1e-3, 1e-2, fused=fused)
        losses = []
        for _ in range(3):
            out = model.loss(model(batch), batch)
            total = sum(out.values())
            opt.zero_grad()
            total.backward()
            opt.step()
            losses.append(float(total.detach()))
        runs.append(losses)
    assert runs[1][0] == pytest.approx(runs[0][0], rel=1e-4)
    assert runs[1] == pytest.approx(runs[0], rel=2e-2)


def test_adapters_on_the_detector_on_cuda_start_as_identity_and_train_alone_under_autocast():
    from udga.adapters.config import AdapterConfig
    from udga.adapters.freeze import setup_adaptation, trainable_parameters
    from udga.benchmarks.model import random_batch

    base, cfg = detector("cpu_tiny")
    batch = random_batch(cfg.model, cfg.data.input_size, 2, device=CUDA)
    with torch.no_grad():
        want = base.eval()(batch)["task_outputs"][0]["heatmap"]
    model = copy.deepcopy(base)
    setup_adaptation(model, AdapterConfig(method="adapter"))
    model.to(CUDA)
    assert all(p.is_cuda for p in model.parameters())
    with torch.no_grad():
        got = model.eval()(batch)["task_outputs"][0]["heatmap"]
    assert (got - want).abs().max() <= 1e-5
    model.train()
    with torch.autocast("cuda", dtype=torch.bfloat16):
        losses = model.loss(model(batch), batch)
    sum(losses.values()).backward()
    trainable = {id(p) for p in trainable_parameters(model)}
    assert trainable and all(torch.isfinite(p.grad).all() for p in trainable_parameters(model))
    assert all(p.grad is None for p in model.parameters() if id(p) not in trainable)


@pytest.fixture(scope="module")
def cuda_run(tmp_path_factory) -> dict:
    """A tiny synthetic root, its config, and a 2-step AMP run of cpu_tiny on CUDA (its work dir)."""
    from udga.data.synthetic import generate
    from udga.engine.run import train

    out = tmp_path_factory.mktemp("cuda_world")
    generate(str(out), ["nusc"], scenes=2, frames=3, seed=0, width=192, height=108)  # one train and one val scene of 3 frames
    config = out / "tiny.yaml"
    config.write_text(f"base: {MODELS / 'cpu_tiny.yaml'}\ndata:\n  source: {{format: nuscenes, root: {out / 'nusc'}}}\n"
                      "  num_workers: 0\n  batch_size: 1\n", encoding="utf-8")
    work = out / "run"
    overrides = [f"train.work_dir={work}", "train.device=cuda", "train.amp=bf16", "train.max_iters=2",
                 "train.eval_domains=[]", "optim.warmup_iters=1", "train.log_interval=1", "train.checkpoint_interval=1"]
    train(str(config), overrides)
    return {"config": str(config), "work": work, "root": out}


def test_a_cuda_checkpoint_loads_on_the_cpu_and_predicts_the_same(cuda_run):
    from udga.data.build import build_dataset
    from udga.data.dataset import collate
    from udga.engine.checkpoint import load_checkpoint, load_model_state
    from udga.engine.build import build_model
    from udga.engine.schema import config_from_dict
    from udga.engine.trainer import move_to_device

    ckpt = load_checkpoint(cuda_run["work"] / "latest.pt")  # map_location cpu
    assert ckpt["step"] == 2 and all(v.device.type == "cpu" for v in ckpt["model"].values())
    cfg = config_from_dict(ckpt["config"])
    models = {}
    for key, dev in (("cpu", torch.device("cpu")), ("cuda", CUDA)):
        models[key] = build_model(cfg, dev, init=False)
        load_model_state(models[key], ckpt, "latest.pt")
    batch = collate([build_dataset(cfg.data, "source", "val", train=False, depth_stride=cfg.model.backbone.out_stride)[0]])
    with torch.no_grad():
        cpu = models["cpu"].eval()(batch)
        gpu = models["cuda"].eval()(move_to_device(batch, CUDA))
    torch.testing.assert_close(gpu["depth"].cpu(), cpu["depth"], rtol=1e-3, atol=1e-3)
    torch.testing.assert_close(gpu["task_outputs"][0]["heatmap"].cpu(), cpu["task_outputs"][0]["heatmap"], rtol=1e-3, atol=1e-3)


def test_a_cuda_run_resumes_on_a_machine_without_cuda(cuda_run, tmp_path):
    """Step 1 of the CUDA run (weights, AdamW state, schedule, RNG) continued to step 3 where no CUDA is visible."""
    work = tmp_path / "resumed"
    work.mkdir()
    shutil.copyfile(cuda_run["work"] / "iter_0000001.pt", work / "latest.pt")
    env = {**os.environ, "CUDA_VISIBLE_DEVICES": "", "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "4"}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "train.py"), cuda_run["config"], f"train.work_dir={work}",
                           "train.device=cpu", "train.max_iters=3", "train.eval_domains=[]", "optim.warmup_iters=1",
                           "train.log_interval=1", "--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(work / "latest.pt", weights_only=True)
    assert ckpt["step"] == 3 and ckpt["finished"]
    steps = [json.loads(line)["step"] for line in (work / "log.jsonl").read_text().splitlines()]
    assert steps == [2, 3]


def test_model_mode_evaluation_on_cuda_agrees_with_the_cpu(cuda_run, tmp_path):
    from udga.engine.evaluate import evaluate_checkpoint

    ckpt = str(cuda_run["work"] / "iter_0000002.pt")  # the CUDA run's own file (latest.pt may be the resumed one)
    res = {dev: evaluate_checkpoint(cuda_run["config"], ckpt, [f"train.device={dev}", "eval.bootstrap_draws=0"],
                                    domains=["source"], out_dir=str(tmp_path / dev))["source"] for dev in ("cuda", "cpu")}
    assert res["cuda"]["num_frames"] == res["cpu"]["num_frames"] == 3
    assert (tmp_path / "cuda" / "results_source.json").is_file() and (tmp_path / "cuda" / "metrics.json").is_file()
    for key in ("depth_abs_rel", "depth_rmse", "depth_entropy"):
        assert res["cuda"][key] == pytest.approx(res["cpu"][key], rel=1e-3), key
    assert 0.0 <= res["cuda"]["nds_star"] <= 1.0
