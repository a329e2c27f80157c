"""The ``optim`` and ``train`` config sections (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional


@dataclass
class OptimConfig:
    """Optimiser (AdamW over the trainable parameters) and learning-rate schedule."""

    lr: float = 2e-4  # peak learning rate (AdamW)
    weight_decay: float = 1e-2  # AdamW weight decay (not applied to biases and norm weights)
    betas: tuple[float, float] = (0.9, 0.999)  # AdamW betas
    schedule: Literal["step", "cosine", "constant"] = "cosine"  # decay after warm-up
    warmup_iters: int = 500  # linear warm-up iterations (optimizer steps)
    warmup_ratio: float = 0.001  # learning-rate factor at iteration 0 of the warm-up
    min_lr_ratio: float = 0.001  # cosine: final learning rate as a fraction of lr
    step_milestones: list[float] = field(default_factory=lambda: [0.8, 0.95])  # step: fractions of the run where lr is multiplied by step_gamma
    step_gamma: float = 0.1  # step: decay factor at each milestone
    grad_clip: float = 5.0  # max gradient norm (0 disables)
    fused: bool = False  # fused AdamW kernel (torch's fused=True: one kernel per step); an error naming the device where torch has none (docs/training.md)


@dataclass
class TrainConfig:
    """The training loop."""

    work_dir: Optional[str] = None  # output folder (default work_dirs/<config stem>)
    epochs: int = 24  # passes over the training split
    max_iters: Optional[int] = None  # stop after this many iterations (overrides epochs when set)
    seed: int = 0  # global seed
    deterministic: bool = False  # ask PyTorch for deterministic algorithms (slower)
    device: str = "auto"  # auto, cpu, cuda or cuda:N (under torchrun each rank uses cuda:LOCAL_RANK)
    amp: Literal["off", "fp16", "bf16"] = "off"  # mixed precision: fp16 / bf16 on CUDA, bf16 on the CPU (fp16 there: ignored with a warning)
    accumulate_steps: int = 1  # micro-batches per optimizer step (gradient accumulation)
    ema_decay: float = 0.0  # exponential moving average of the weights (0 disables; e.g. 0.999)
    log_interval: int = 50  # iterations between log.jsonl records / log lines
    grad_share_module: str = "depthnet"  # at log steps, split this module's gradient norm by loss term (grad_share_det/_d/_ov/_p); "" disables
    depth_collapse_frac: float = 0.9  # warn at each epoch end (from the first) whose mean depth entropy is above this share of uniform (log D); 0 disables
    progress: Literal["auto", "bar", "lines"] = "auto"  # auto: tqdm bar on a TTY, periodic log lines otherwise
    tb_image_interval: int = 0  # iterations between visualisation images in TensorBoard (0 disables)
    checkpoint_interval: int = 1000  # iterations between checkpoints (latest.pt and a kept copy)
    keep_checkpoints: int = 3  # kept iter_*.pt copies besides latest.pt (0 keeps none)
    eval_interval: int = 0  # iterations between evaluations (0: at the end only)
    eval_domains: list[str] = field(default_factory=lambda: ["source", "target"])  # domains evaluated (each must be configured)
    eval_max_frames: Optional[int] = None  # evaluate on the first N val frames only (None: all)
    nan_policy: Literal["stop", "skip"] = "stop"  # non-finite loss: stop the run (naming term and step) or skip the step
    init_checkpoint: Optional[str] = None  # model weights to start from (adaptation: the DG run's latest.pt)
    init_config: Optional[str] = None  # the config whose run writes init_checkpoint (named when that file is missing)
    overwrite: bool = False  # allow reusing a work dir that holds a run
    dist_backend: Literal["auto", "nccl", "gloo"] = "auto"  # torchrun process group backend (auto: NCCL on CUDA, gloo on CPU)
    find_unused_parameters: bool = False  # DDP: allow parameters without gradient in a step
    # GPU throughput levers (docs/training.md, "Speed levers"); the defaults leave the run as it was
    channels_last: bool = False  # the model's 4-D weights (and so its conv activations) in channels-last memory format
    compile_backbone: Literal["off", "inductor", "aot_eager", "eager"] = "off"  # torch.compile the image backbone (model.image_encoder) with this backend; off keeps it eager
    compile_losses: Literal["off", "inductor", "aot_eager", "eager"] = "off"  # torch.compile the DG losses' body (L_ov, L_p: udga.losses.dg.DGLosses.compile) with this backend; changes the last bits
    pin_memory: Literal["auto", "on", "off"] = "auto"  # training DataLoader pinned host memory (auto: on when the device is CUDA; on without CUDA is an error)
    persistent_workers: bool = False  # keep the training DataLoader's workers alive between epochs (needs data.num_workers > 0)
