"""Seeding of every random number generator the project uses."""

from __future__ import annotations

import os
import random

import numpy as np


def seed_everything(seed: int, deterministic: bool = False) -> int:
    """Seed Python, NumPy and PyTorch (CPU and every CUDA device).

    Args:
        seed: the seed.
        deterministic: also ask PyTorch for deterministic algorithms (slower).
    Returns:
        The seed, for logging.
    """
    import torch

    if not isinstance(seed, int) or isinstance(seed, bool):
        raise TypeError(f"seed must be an int, got {seed!r}")
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)  # seeds every CUDA device too
    os.environ["PYTHONHASHSEED"] = str(seed)
    if deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
    return seed


def seed_worker(worker_id: int) -> None:  # noqa: ARG001 - DataLoader worker_init_fn signature
    """``worker_init_fn`` of every DataLoader: seed Python and NumPy in a worker from its torch seed
    (which the loader's generator drew, so it follows the loader's seed)."""
    import torch

    seed = torch.initial_seed() % 2**32
    random.seed(seed)
    np.random.seed(seed)
