"""The frame index at nuScenes metadata scale (issue 26): the reader cold and warm against the devkit.

:func:`benchmark_metadata_scale` writes a schema-valid nuScenes root (tables only) at ``fraction`` of v1.0-trainval's
row counts (:func:`udga.benchmarks.reader.write_trainval_fraction`: sweeps of 6 cameras, LiDAR and 5 radars with
their ego poses) and measures, each in a fresh interpreter (importing only this module):

- ``cold``: ``read_frames`` of the official ``train`` and ``val`` splits with an empty index cache (the tables
  parsed, the index built and written);
- ``warm``: the same with the cache written by ``cold``;
- ``devkit``: ``nuscenes.nuscenes.NuScenes(version, dataroot)`` (only where the devkit is installed).

Each gives wall seconds and the process's peak resident memory (MiB, ``VmHWM``, the imports included, and the
resident baseline after the imports). ``*_full_*`` extrapolate linearly to the whole v1.0-trainval: seconds / fraction,
memory baseline + (peak - baseline) / fraction. The goals (issue 26, at full trainval): cold <= 25 s and <= 3 GB,
warm <= 3 s and <= 1 GB per process.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Optional

from udga.benchmarks.reader import write_trainval_fraction
from udga.data.formats import read_frames

__all__ = ["benchmark_metadata_scale", "GOALS"]

GOALS = {"cold_s": 25.0, "cold_mib": 3 * 1024.0, "warm_s": 3.0, "warm_mib": 1024.0}  # per process, full trainval
_VERSION = "v1.0-trainval"


def _status_mib(field: str) -> Optional[float]:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            line = next((ln for ln in f if ln.startswith(field + ":")), None)
    except OSError:
        return None
    return float(line.split()[1]) / 1024.0 if line else None  # kB


def _peak_mib() -> float:
    """This process's peak resident memory: ``VmHWM`` (reset at exec; ``ru_maxrss`` is not, on Linux it keeps the
    parent's size at the fork of a spawned child), else ``ru_maxrss``."""
    hwm = _status_mib("VmHWM")
    return hwm if hwm is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mib() -> float:
    rss = _status_mib("VmRSS")
    return rss if rss is not None else _peak_mib()


def _measure(kind: str, root: str, cache: str) -> dict[str, float]:
    """One case in this (fresh) process: wall seconds, peak and baseline MiB, frames read."""
    if kind == "devkit":
        from nuscenes.nuscenes import NuScenes
    base = _rss_mib()
    t0 = time.perf_counter()
    if kind == "devkit":
        frames = len(NuScenes(_VERSION, root, verbose=False).sample)
    else:
        frames = sum(len(read_frames("nuscenes", root, _VERSION, split, index_cache=cache)) for split in ("train", "val"))
    return {"s": time.perf_counter() - t0, "peak_mib": _peak_mib(), "base_mib": base, "frames": float(frames)}


_CHILD = "import json, sys; from udga.benchmarks.index import _measure; print(json.dumps(_measure(*sys.argv[1:])))"


def _isolated(kind: str, root: str, cache: str) -> dict[str, float]:
    """:func:`_measure` in a new interpreter that imports only this module (a spawned multiprocessing child would
    import the caller's ``__main__`` too, e.g. tools/benchmark.py and torch, into its baseline)."""
    repo = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH", "")) if p)}
    done = subprocess.run([sys.executable, "-c", _CHILD, kind, root, cache], capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"metadata-scale case {kind} failed: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _has_devkit() -> bool:
    try:
        import nuscenes.nuscenes  # noqa: F401 - only whether it imports
    except ImportError:
        return False
    return True


def benchmark_metadata_scale(fraction: float = 0.25, work_dir: Optional[str] = None, devkit: bool = True) -> dict[str, Any]:
    """The cold / warm / devkit cases at ``fraction`` of v1.0-trainval (see the module docstring), with the
    extrapolation to the full set and the goals."""
    out: dict[str, Any] = {"fraction": fraction}
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        root, cache = os.path.join(tmp, "nuscenes"), os.path.join(tmp, "index_cache")
        t0 = time.perf_counter()
        out.update({f"rows_{k}": float(v) for k, v in write_trainval_fraction(root, fraction).items()})
        out["write_s"] = time.perf_counter() - t0
        out["table_mib"] = sum(e.stat().st_size for e in os.scandir(os.path.join(root, _VERSION))) / 2**20
        cases = ["cold", "warm"] + (["devkit"] if devkit and _has_devkit() else [])
        for case in cases:
            r = _isolated("devkit" if case == "devkit" else "udga", root, cache)
            out[f"{case}_s"], out[f"{case}_peak_mib"], out[f"{case}_base_mib"] = r["s"], r["peak_mib"], r["base_mib"]
            out[f"{case}_frames"] = r["frames"]
            out[f"{case}_full_s"] = r["s"] / fraction
            out[f"{case}_full_mib"] = r["base_mib"] + (r["peak_mib"] - r["base_mib"]) / fraction
    for case in ("cold", "warm"):
        out[f"{case}_meets_goal"] = bool(out[f"{case}_full_s"] <= GOALS[f"{case}_s"] and out[f"{case}_full_mib"] <= GOALS[f"{case}_mib"])
    return out
