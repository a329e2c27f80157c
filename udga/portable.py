"""``UDGA_PORTABLE=1``: one switch that asks for the same weights on any x86 CPU (exploratory; docs/benchmarks.md
records whether the hash held across CPU kinds).

It caps the CPU kernels' instruction set, runs one thread and asks for deterministic algorithms:

- before torch is imported (:func:`apply_environment`, from ``udga/__init__.py``, so at every tool's entry):
  ``ATEN_CPU_CAPABILITY=default`` (ATen's vectorised kernels without AVX2 / AVX-512), ``ONEDNN_MAX_CPU_ISA=SSE41``,
  ``MKL_CBWR=COMPATIBLE`` (MKL's conditional numerical reproducibility), ``OMP_NUM_THREADS=1``,
  ``MKL_NUM_THREADS=1``; a value the environment already sets is kept;
- after (:func:`apply_torch`, from the tools' ``run_cli``): ``torch.use_deterministic_algorithms(True)``, one
  intra-op thread, and oneDNN (mkldnn) off, so convolutions take ATen's own kernels.

This module imports nothing but the standard library: it must run before torch is loaded.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["ENV", "enabled", "apply_environment", "apply_torch"]

ENV = {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41", "MKL_CBWR": "COMPATIBLE",
       "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}  # set before torch loads (it reads them once)


def enabled() -> bool:
    """Whether ``UDGA_PORTABLE`` is set to 1 (or true / yes)."""
    return os.environ.get("UDGA_PORTABLE", "").strip().lower() in ("1", "true", "yes")


def apply_environment() -> bool:
    """With the switch on, :data:`ENV` into ``os.environ`` (existing values kept). Returns whether torch had been
    imported already (then its kernels' choice is made, and only :func:`apply_torch` takes effect)."""
    if not enabled():
        return False
    for key, value in ENV.items():
        os.environ.setdefault(key, value)
    return "torch" in sys.modules


def apply_torch(torch: Any) -> None:
    """With the switch on: deterministic algorithms, one intra-op thread, oneDNN off (``torch``: the module)."""
    if not enabled():
        return
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)
    torch.backends.mkldnn.enabled = False
