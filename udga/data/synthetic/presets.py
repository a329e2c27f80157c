"""Named generation presets of the synthetic world.

- ``tiny``: for tests and CI. 2 scenes x 3 key frames at 192x108 (16:9, the native aspect of
  every rig, so the scaled pixels stay square); one scene lands in ``train``, one in ``val``.
- ``demo``: for the CPU quickstart. 36 scenes x 8 key frames (288 frames; 18 train / 18 val
  scenes, 144 frames each) at 352x198: the dataset resizes to the cpu_tiny input (64 x 160)
  with room for crop augmentation; 144 train frames x 10 epochs is what the cpu_tiny detector
  gets through in about 6 minutes on 2 CPU cores, and 144 val frames from 18 scenes give
  scene-bootstrap intervals that can separate rows (48 frames from 6 scenes could not).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = ["Preset", "PRESETS", "get_preset"]


@dataclass(frozen=True)
class Preset:
    """Default generation sizes; explicit arguments override them."""

    scenes: int  # scenes (each its own seeded world)
    frames: int  # key frames per scene (2 Hz)
    width: int  # image width, pixels
    height: int  # image height, pixels
    rigs: tuple[str, ...]  # rigs written when none are named
    val_scenes: Optional[int] = None  # scenes held out for val (the last ones); None: a quarter of them


PRESETS = {
    "tiny": Preset(scenes=2, frames=3, width=192, height=108, rigs=("nusc", "nusc_height")),
    "demo": Preset(scenes=36, frames=8, width=352, height=198, rigs=("nusc", "lyft"), val_scenes=18),
}


def get_preset(name: str) -> Preset:
    """The preset ``name``; unknown names are an error listing the available ones."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset '{name}'; available presets: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]
