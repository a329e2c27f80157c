"""The GPU throughput levers as config switches, checked on the CPU: strict fields with their defaults
off, channels_last / compile / fused AdamW keep the numbers, the loader switches refuse what they
cannot do, the real detector's whole step under CPU bf16 autocast, one-process torchrun joins a
process group (DDP), and no tensor in udga/ is put on a hard-coded device."""

from __future__ import annotations

import ast
import copy
import socket
from pathlib import Path

import pytest
import torch
from torch import nn

from udga.config import ConfigError
from udga.benchmarks.rows import DG
from udga.engine.config import OptimConfig, TrainConfig
from udga.engine.distributed import DistContext, cleanup_distributed, init_distributed
from udga.engine.levers import apply_loss_levers, apply_model_levers, loader_options
from udga.engine.optim import build_optimizer
from udga.engine.schema import load_config
from udga.engine.trainer import Trainer
from udga.benchmarks.model import random_batch
from udga.models.build import build_detector

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "model" / "cpu_tiny.yaml"
# every loss term of Eq. 8 on: L_det, L_d, L_ov (edge mask off: at 8x20 cells it removes all of L_ov), L_p
ALL_TERMS = [*DG, "loss.depth_weight=3.0", "loss.overlap.edge_tolerance=0.0"]


def tiny_detector(overrides=()):
    cfg = load_config(TINY, [*ALL_TERMS, *overrides])
    torch.manual_seed(0)
    return build_detector(cfg.model, cfg.data.input_size), cfg


def outputs(model: nn.Module, batch: dict) -> dict[str, torch.Tensor]:
    with torch.no_grad():
        preds = model.eval()(batch)
    out = {k: v for k, v in preds.items() if isinstance(v, torch.Tensor)}
    out.update({f"head.{k}": v for k, v in preds["task_outputs"][0].items()})
    return out


def test_levers_are_strict_config_fields_off_by_default():
    cfg = load_config(TINY)
    assert (cfg.train.channels_last, cfg.train.compile_backbone, cfg.train.compile_losses, cfg.train.pin_memory,
            cfg.train.persistent_workers, cfg.optim.fused) == (False, "off", "off", "auto", False, False)
    on = load_config(TINY, ["train.channels_last=true", "train.compile_backbone=inductor", "train.pin_memory=off",
                            "train.persistent_workers=true", "optim.fused=true"])
    assert (on.train.channels_last, on.train.compile_backbone, on.train.pin_memory, on.optim.fused) == (True, "inductor", "off", True)
    with pytest.raises(ConfigError, match="compile_backbone"):
        load_config(TINY, ["train.compile_backbone=yes"])
    with pytest.raises(ConfigError, match="channels_last"):  # a typo is an error that suggests the key
        load_config(TINY, ["train.channel_last=true"])


def test_channels_last_converts_the_convolutions_and_keeps_outputs_and_gradients():
    model, cfg = tiny_detector()
    batch = random_batch(cfg.model, cfg.data.input_size, 1)
    want = outputs(model, batch)
    apply_model_levers(model, load_config(TINY, ["train.channels_last=true"]).train)
    convs = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
    assert convs and all(c.weight.is_contiguous(memory_format=torch.channels_last) for c in convs)
    assert model.lift_splat.frustum.is_contiguous()  # buffers are left alone
    got = outputs(model, batch)
    for key in want:
        torch.testing.assert_close(got[key], want[key], rtol=1e-4, atol=1e-4, msg=key)
    losses = model.train().loss(model(batch), batch)
    sum(losses.values()).backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_compile_backbone_compiles_the_image_encoder_in_place():
    model, cfg = tiny_detector()
    batch = random_batch(cfg.model, cfg.data.input_size, 1)
    want, names = outputs(model, batch), list(model.state_dict())
    apply_model_levers(model, TrainConfig(compile_backbone="eager"))  # eager: dynamo without a compiler
    assert model.image_encoder._compiled_call_impl is not None and list(model.state_dict()) == names
    got = outputs(model, batch)
    for key in want:
        torch.testing.assert_close(got[key], want[key], msg=key)
    with pytest.raises(ValueError, match="compile_backbone=eager: Sequential has no 'image_encoder'"):
        apply_model_levers(nn.Sequential(nn.Linear(2, 2)), TrainConfig(compile_backbone="eager"))


def test_compile_losses_traces_the_dg_losses_to_the_same_terms_and_refuses_a_config_without_them():
    from udga.losses.dg import build_dg_losses

    model, cfg = tiny_detector()
    batch = random_batch(cfg.model, cfg.data.input_size, 1)
    preds = model.train()(batch)
    images = (batch["imgs"] - batch["imgs"].amin()) / (batch["imgs"].amax() - batch["imgs"].amin())  # in [0, 1]

    def terms(compiled: bool) -> tuple[dict, torch.Tensor]:
        dg = build_dg_losses(cfg.loss, tuple(cfg.model.depth_bins))
        apply_loss_levers(dg, TrainConfig(compile_losses="eager" if compiled else "off"))  # eager: dynamo without a compiler
        assert ("_compute" in vars(dg)) is compiled  # the compiled wrapper shadows the method
        out = dg.forward_batch(batch, preds["depth"], images=images, depth_logits=preds.get("depth_logits"))
        grad, = torch.autograd.grad(out["loss_ov"] + out["loss_p"], preds["depth"], retain_graph=True)
        return out, grad

    (eager, eager_grad), (traced, traced_grad) = terms(False), terms(True)
    assert float(eager["loss_ov"].detach()) > 0 and float(eager["loss_p"].detach()) > 0
    for name in ("loss_ov", "loss_p", "ov_valid_frac", "p_valid_frac"):
        torch.testing.assert_close(traced[name], eager[name], rtol=0, atol=0, msg=name)
    torch.testing.assert_close(traced_grad, eager_grad, rtol=0, atol=0)
    none = build_dg_losses(load_config(TINY).loss, tuple(cfg.model.depth_bins))  # λ_ov = λ_p = 0
    with pytest.raises(ValueError, match="train.compile_losses=inductor: this config has no DG loss to compile"):
        apply_loss_levers(none, TrainConfig(compile_losses="inductor"))


def test_fused_adamw_takes_the_same_steps_and_refuses_params_it_has_no_kernel_for():
    torch.manual_seed(0)
    plain = nn.Sequential(nn.Linear(8, 16), nn.ReLU(), nn.Linear(16, 1))
    fused = copy.deepcopy(plain)
    x = torch.randn(32, 8)
    opts = [build_optimizer(m, 1e-2, 1e-2, fused=f) for m, f in ((plain, False), (fused, True))]
    assert opts[1].defaults["fused"] and not opts[0].defaults.get("fused")
    for _ in range(3):
        for model, opt in zip((plain, fused), opts):
            opt.zero_grad()
            model(x).square().mean().backward()
            opt.step()
    for a, b in zip(plain.parameters(), fused.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    with torch.device("meta"):
        meta = nn.Linear(2, 2)
    with pytest.raises(ValueError, match=r"optim.fused=true: no fused AdamW for parameters on meta torch.float32"):
        build_optimizer(meta, 1e-3, 0.0, fused=True)


class Pairs(torch.utils.data.Dataset):
    def __len__(self) -> int:
        return 8

    def __getitem__(self, i: int) -> dict:
        return {"x": torch.full((1, 4, 4), float(i)), "y": torch.tensor(float(i))}


class ConvNet(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(1, 4, 3, padding=1)

    def forward(self, batch: dict) -> torch.Tensor:
        return self.conv(batch["x"]).mean((1, 2, 3))


def mse(model: nn.Module, batch: dict) -> dict:
    return {"loss": (model(batch) - batch["y"]).square().mean()}


def make_trainer(tmp_path, ctx: DistContext = DistContext(), num_workers: int = 0, optim: OptimConfig = OptimConfig(),
                 **train_kw) -> Trainer:
    tcfg = TrainConfig(work_dir=str(tmp_path), epochs=2, log_interval=1, progress="lines", **train_kw)
    return Trainer(ConvNet(), mse, Pairs(), None, tmp_path, tcfg, optim, ctx, batch_size=2, num_workers=num_workers)


def test_the_trainer_applies_the_levers_and_refuses_loader_switches_it_cannot_honour(tmp_path):
    plain = make_trainer(tmp_path / "a")
    assert not plain.loader.pin_memory and not plain.loader.persistent_workers  # the defaults on CPU: as before
    on = make_trainer(tmp_path / "b", num_workers=1, persistent_workers=True, channels_last=True,
                      optim=OptimConfig(fused=True, warmup_iters=0))
    assert on.loader.persistent_workers and on.optimizer.defaults["fused"]
    assert on.model.conv.weight.is_contiguous(memory_format=torch.channels_last)
    on.fit()  # two epochs through the same (persistent) worker
    assert on.state.step == 8 and on.state.epoch == 2
    with pytest.raises(ValueError, match=r"train.persistent_workers=true needs data.num_workers > 0"):
        make_trainer(tmp_path / "c", persistent_workers=True)
    with pytest.raises(ValueError, match=r"train.pin_memory=on needs a CUDA device \(this run is on cpu\)"):
        make_trainer(tmp_path / "d", pin_memory="on")
    assert loader_options(TrainConfig(), torch.device("cuda", 0), 4) == {"pin_memory": True, "persistent_workers": False}
    assert loader_options(TrainConfig(pin_memory="off"), torch.device("cuda", 0), 4)["pin_memory"] is False


def _step(model: nn.Module, cfg, batch: dict, autocast: bool) -> tuple[dict, torch.Tensor]:
    from udga.benchmarks.training import _loss_fn

    for m in model.modules():
        if isinstance(m, nn.Dropout):
            m.eval()  # no dropout (its masks may be drawn differently per dtype); BatchNorm keeps batch statistics
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
        terms = _loss_fn(cfg, cfg.loss)(model, batch)
    losses = {k: v for k, v in terms.items() if k.startswith("loss")}
    sum(losses.values()).backward()
    return losses, torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])


def test_the_whole_detector_step_under_cpu_bf16_autocast_is_finite_and_close_to_fp32():
    base, cfg = tiny_detector()
    batch = random_batch(cfg.model, cfg.data.input_size, 1)
    ref, ref_grad = _step(copy.deepcopy(base).train(), cfg, batch, autocast=False)
    model = copy.deepcopy(base).train()
    amp, amp_grad = _step(model, cfg, batch, autocast=True)
    assert set(amp) == {"loss_heatmap", "loss_bbox", "loss_depth", "loss_ov", "loss_p"} and float(ref["loss_ov"].detach()) > 0
    for name, value in amp.items():
        assert value.dtype == torch.float32 and torch.isfinite(value), name
        assert float(value.detach()) == pytest.approx(float(ref[name].detach()), rel=0.05, abs=1e-3), name
    assert torch.isfinite(amp_grad).all() and amp_grad.dtype == torch.float32
    assert float(nn.functional.cosine_similarity(amp_grad, ref_grad, dim=0)) > 0.9
    opt = build_optimizer(model, 1e-3, 1e-2)
    opt.step()
    assert all(torch.isfinite(p).all() for p in model.parameters())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_one_process_under_torchrun_joins_a_group_and_trains_through_ddp(tmp_path, monkeypatch):
    for key, value in {"RANK": "0", "LOCAL_RANK": "0", "WORLD_SIZE": "1", "MASTER_ADDR": "127.0.0.1",
                       "MASTER_PORT": str(_free_port())}.items():
        monkeypatch.setenv(key, value)
    assert not init_distributed("cpu").group  # the variables alone (no torchrun): one plain process, as before
    monkeypatch.setenv("TORCHELASTIC_RUN_ID", "test")
    ctx = init_distributed("cpu")
    try:
        assert ctx.group and ctx.distributed and ctx.world_size == 1 and torch.distributed.get_backend() == "gloo"
        trainer = make_trainer(tmp_path, ctx=ctx, max_iters=3)
        assert isinstance(trainer.model, nn.parallel.DistributedDataParallel)
        trainer.fit()
        assert trainer.state.step == 3 and (tmp_path / "latest.pt").is_file()
    finally:
        cleanup_distributed()


# ---------------------------------------------------------------- no hard-coded device

DEVICE_SELECTION = {"udga/engine/distributed.py"}  # resolve_device: the one place that names devices


def hard_coded_devices(source: str, where: str) -> list[str]:
    """``.cuda(...)``, ``.to("cuda")``, ``device="cuda..."`` and ``torch.device("cuda...")`` with a literal."""
    def cuda_literal(node: ast.AST) -> bool:
        return isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("cuda")

    bad = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        func, name = node.func, getattr(node.func, "attr", getattr(node.func, "id", ""))
        hit = (isinstance(func, ast.Attribute) and name == "cuda"
               or any(k.arg == "device" and cuda_literal(k.value) for k in node.keywords)
               or name in ("device", "to") and bool(node.args) and cuda_literal(node.args[0]))
        if hit:
            bad.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
    return bad


def test_no_tensor_is_created_on_a_hard_coded_device():
    bad = []
    for path in sorted((ROOT / "udga").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel not in DEVICE_SELECTION:
            bad += hard_coded_devices(path.read_text(encoding="utf-8"), rel)
    assert not bad, "hard-coded devices (take a device= argument instead):\n" + "\n".join(bad)


def test_the_device_checker_catches_every_form():
    source = "x = t.cuda()\ny = t.to('cuda:1')\nz = torch.zeros(3, device='cuda')\nd = torch.device('cuda')\n" \
             "ok = torch.zeros(3, device=dev)\nok2 = t.to(dev)\nif dev.type == 'cuda': pass\ntorch.cuda.synchronize()\n"
    assert [line.split(":")[1] for line in hard_coded_devices(source, "probe")] == ["1", "2", "3", "4"]
