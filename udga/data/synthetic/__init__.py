"""The embedded synthetic multi-rig world, written in the real nuScenes format.

One seeded world per scene (``sample_world``) is rendered through any camera rig
(``load_rig``: ``rig_files/<name>.yaml``, package data) by a vectorised rasteriser and a 32-beam roof
LiDAR (``render_frame``, in memory) and written as one nuScenes ``v1.0-trainval`` root per
rig (``generate``), with identical scene/sample/instance/annotation tokens in every rig.
"""

from udga.data.synthetic.frame import boxes_in_ego, render_frame, render_lidar
from udga.data.synthetic.presets import PRESETS, Preset, get_preset
from udga.data.synthetic.rigs import Camera, Rig, available_rigs, lidar_to_ego, load_rig
from udga.data.synthetic.world import World, sample_world
from udga.data.synthetic.writer import VERSION, generate

__all__ = [
    "Camera", "Rig", "available_rigs", "load_rig", "lidar_to_ego",
    "World", "sample_world", "render_frame", "render_lidar", "boxes_in_ego",
    "Preset", "PRESETS", "get_preset", "generate", "VERSION",
]
