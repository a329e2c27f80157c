"""The one DataLoader builder (udga.data.build.build_dataloader) and its worker seeder: what the trainer and the
tests load with is a function of the seed alone."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch
from torch.utils.data import Dataset

from udga.data.build import build_dataloader
from udga.utils import seed_worker


class _Draws(Dataset):
    """Item i: (i, a Python draw, a NumPy draw, the worker's torch seed)."""

    def __len__(self) -> int:
        return 8

    def __getitem__(self, i: int) -> tuple[int, float, int, int]:
        return i, random.random(), int(np.random.randint(2**31)), torch.initial_seed()


def _epoch(seed: int, workers: int) -> list[tuple]:
    loader = build_dataloader(_Draws(), batch_size=1, num_workers=workers, seed=seed, shuffle=True, collate_fn=lambda b: b[0])
    return list(loader)


def test_order_and_worker_draws_follow_the_seed():
    a, b, c = _epoch(3, 2), _epoch(3, 2), _epoch(4, 2)
    assert a == b
    assert [x[0] for x in a] != [x[0] for x in c] and [x[2] for x in a] != [x[2] for x in c]
    assert sorted(x[0] for x in a) == list(range(8))


def test_workers_seed_python_and_numpy_from_their_torch_seed():
    first = _epoch(0, 1)[0]  # the worker's first draws
    seed = first[3] % 2**32
    assert first[1] == random.Random(seed).random()
    assert first[2] == np.random.RandomState(seed).randint(2**31)


def test_seed_worker_seeds_python_and_numpy_in_this_process():
    torch.manual_seed(12345)
    seed_worker(0)
    assert random.random() == random.Random(12345).random()
    assert np.random.randint(2**31) == np.random.RandomState(12345).randint(2**31)


def test_a_sampler_orders_alone():
    with pytest.raises(ValueError, match="shuffle=True with a sampler"):
        build_dataloader(_Draws(), batch_size=1, shuffle=True, sampler=range(8))
