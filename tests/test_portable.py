"""UDGA_PORTABLE=1 (udga/portable.py): set at udga's import, before torch loads, it caps the kernels' instruction
set; off, nothing changes. The cross-CPU hash itself is scripts/portable_hash.sh (docs/benchmarks.md), not a test."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = ("import udga, torch, os; from udga.portable import apply_torch; apply_torch(torch); "
         "print(torch.backends.cpu.get_cpu_capability(), os.environ.get('MKL_CBWR'), torch.get_num_threads(), "
         "torch.are_deterministic_algorithms_enabled(), torch.backends.mkldnn.enabled)")


def probe(**env: str) -> list[str]:
    base = {k: v for k, v in os.environ.items() if k not in ("UDGA_PORTABLE", "ATEN_CPU_CAPABILITY", "MKL_CBWR")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_the_switch_caps_the_kernels_before_torch_loads() -> None:
    assert probe(UDGA_PORTABLE="1") == ["DEFAULT", "COMPATIBLE", "1", "True", "False"]


def test_without_the_switch_nothing_changes() -> None:
    got = probe()
    assert got[1:] == ["None", got[2], "False", "True"] and got[2] == str(int(got[2]))
