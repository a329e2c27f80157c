"""torchrun DDP: process-group setup from the environment, rank helpers, gathering.

``torchrun --nproc_per_node=K tools/train.py ...`` sets ``RANK``, ``LOCAL_RANK``,
``WORLD_SIZE``, ``MASTER_ADDR`` and ``MASTER_PORT``; without them everything runs in one
process and these helpers are no-ops. Under torchrun the process group is joined even with one
process (``--nproc_per_node 1``), so a one-GPU torchrun run takes the DDP / NCCL path of a
K-GPU run (``scripts/gpu_check.sh`` runs it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist

from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["DistContext", "init_distributed", "launched_by_torchrun", "resolve_device", "all_gather_objects", "barrier",
           "all_reduce_flag", "cleanup_distributed"]


@dataclass
class DistContext:
    """Where this process stands in the job."""

    rank: int = 0  # global rank
    local_rank: int = 0  # rank on this node (the CUDA device index)
    world_size: int = 1  # processes in the job
    device: torch.device = torch.device("cpu")  # this process's device
    group: bool = False  # a process group was joined (torchrun; also with one process)

    @property
    def is_main(self) -> bool:
        """Rank 0: the only process that logs and checkpoints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """More than one process, or a process group of one (torchrun): the DDP path."""
        return self.world_size > 1 or self.group


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> ``cuda:<local_rank>`` when CUDA exists else ``cpu``; ``cuda`` without CUDA is an error."""
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"device '{name}' was requested but CUDA is not available on this machine "
                             "(use train.device=cpu or train.device=auto)")
        if name == "cuda":
            return torch.device(f"cuda:{local_rank}")
        index = torch.device(name).index or 0
        if index >= torch.cuda.device_count():
            raise ValueError(f"device '{name}' does not exist: this machine has {torch.cuda.device_count()} CUDA device(s)")
        return torch.device(name)
    if name == "cpu":
        return torch.device("cpu")
    raise ValueError(f"unknown device '{name}' (auto, cpu, cuda or cuda:N)")


def launched_by_torchrun() -> bool:
    """Whether torchrun (``torch.distributed.run``) started this process: it sets ``TORCHELASTIC_RUN_ID``."""
    return "TORCHELASTIC_RUN_ID" in os.environ


def init_distributed(device: str = "auto", backend: str = "auto") -> DistContext:
    """Join the torchrun process group when the environment says so (``WORLD_SIZE`` > 1, or any
    world size under torchrun); pick this rank's device.

    Args:
        device: ``train.device``.
        backend: ``auto`` (NCCL on CUDA, gloo on CPU), ``nccl`` or ``gloo``.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    dev = resolve_device(device, local_rank)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    if (world > 1 or launched_by_torchrun()) and not dist.is_initialized():
        chosen = ("nccl" if dev.type == "cuda" else "gloo") if backend == "auto" else backend
        if chosen == "nccl" and dev.type != "cuda":
            raise ValueError("train.dist_backend=nccl needs CUDA devices; use gloo on CPU")
        kwargs = {"device_id": dev} if chosen == "nccl" else {}
        dist.init_process_group(backend=chosen, **kwargs)
        logger.info("rank %d/%d joined the %s process group on %s", rank, world, chosen, dev)
    return DistContext(rank=rank, local_rank=local_rank, world_size=world, device=dev, group=dist.is_initialized())


def barrier() -> None:
    """Wait for every rank (no-op in one process)."""
    if dist.is_available() and dist.is_initialized():
        dist.barrier()


def all_gather_objects(obj: Any) -> list[Any]:
    """Every rank's ``obj`` in rank order (``[obj]`` in one process)."""
    if not (dist.is_available() and dist.is_initialized()):
        return [obj]
    out: list[Any] = [None] * dist.get_world_size()
    dist.all_gather_object(out, obj)
    return out


def all_reduce_flag(flag: bool, device: torch.device) -> bool:
    """True on every rank when ``flag`` is true on any rank (so ranks take the same branch)."""
    if not (dist.is_available() and dist.is_initialized()):
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item() > 0)


def cleanup_distributed() -> None:
    """Leave the process group."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()
