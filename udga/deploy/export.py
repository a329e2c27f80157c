"""ONNX export of a BEVDepth checkpoint for one rig (``tools/export.py``): the lift-splat geometry of the rig
becomes graph constants (:mod:`udga.models.static_lift`), so the graph holds the normalisation, the convolutions,
the depth softmax and one scatter-add, and exports with PyTorch's TorchScript-based ONNX exporter (``dynamo=False``:
the torch.export one needs ``onnxscript``). Adapters (base + ``adapter.pt``) export with the base.

The graph (format ``udga-onnx-v2``): input ``imgs`` uint8 ``[1, N, H, W, 3]``, the rig's cameras at the network
input, RGB, as the evaluation's transform leaves them before normalising (:func:`input_images`); the graph
normalises (``(v / 255 - mean) / std`` as one multiply-add). Outputs: the head's maps ``task<t>.<map>``
``[1, c, Y, X]`` (BEV grid, ego frame). Preprocessing and post-processing stay outside, in the torch-free
:class:`udga.deploy.runtime.Runtime` (or :class:`udga.deploy.onnx_detector.OnnxDetector`, the head's decoding).

The file's metadata (``metadata_props``) holds what the runtimes need and check:

| key | value |
| --- | --- |
| ``udga.format`` | ``udga-onnx-v2`` |
| ``udga.rig_fingerprint`` | JSON, :meth:`udga.adapters.bank.RigFingerprint.to_dict` of the rig it was built for (intrinsics at the network input, cam2ego) |
| ``udga.preprocess`` | JSON, per camera the stored size, K, distortion, resize, crop warp and decode reduction (:class:`udga.deploy.runtime.CameraRecipe`) |
| ``udga.decode`` | JSON, the head's decoding: tasks, code heads, grid, top-k, threshold, centre range, NMS radii, classes |
| ``udga.config`` | JSON, the resolved config tree |
| ``udga.outputs`` | JSON list of the output names |
| ``udga.source`` | JSON: checkpoint, base, their SHA-256, the rig root and frame |
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch
from torch import nn

from udga.config import config_to_dict
from udga.data.augment import decode_reduction, sample_image_aug, virtual_camera_aug
from udga.data.dataset import DetectionDataset, collate
from udga.deploy.infer import _root_dataset
from udga.deploy.onnx_detector import OnnxDetector, calibration_fingerprint, input_images
from udga.deploy.runtime import (
    FORMAT, META_CONFIG, META_DECODE, META_FORMAT, META_OUTPUTS, META_PREPROCESS, META_RIG, META_SOURCE, CameraRecipe,
)
from udga.engine.build import check_consistency
from udga.engine.evaluate import CHECKPOINT_ROUTE, ModelSet
from udga.engine.schema import load_config
from udga.models.detector import BEVDepthDetector
from udga.models.static_lift import StaticBEVDepth
from udga.utils import get_logger
from udga.utils.files import sha256_file

logger = get_logger(__name__)

__all__ = ["ExportSummary", "ExportMismatchError", "NormalisedInput", "export_detector", "rig_batch", "write_onnx",
           "export_onnx", "max_difference", "keep_if_agrees", "camera_recipes", "decode_settings", "MAX_DIFF", "OPSET",
           "MIN_OPSET"]

INPUT_NAME = "imgs"
OPSET = 17  # the one default opset (tools/export.py --opset, the latency benchmark's export)
MIN_OPSET = 16  # ScatterND's reduction (the scatter-add)
MAX_DIFF = 1e-4  # the largest |ONNX Runtime - PyTorch| over the head maps an export may have (tools/export.py --max-diff)


class ExportMismatchError(ValueError):
    """The written file's ONNX Runtime outputs differ from PyTorch's by more than the threshold (no file kept)."""


@dataclass
class ExportSummary:
    """What :func:`export_onnx` wrote: the file, its rig, the graph's size and its agreement with PyTorch."""

    path: Path
    cameras: tuple[str, ...]
    input_shape: tuple[int, ...]  # the file's input, uint8 [B, N, H, W, 3]
    outputs: list[str]
    points: int  # frustum points inside the grid (the scatter-add's length)
    max_abs_diff: Optional[float] = None  # ONNX Runtime against PyTorch on the rig's frame (None: not checked)
    seconds: float = 0.0
    ops: dict[str, int] = field(default_factory=dict)  # ONNX op type -> count

    def line(self) -> str:
        """The one summary line of ``tools/export.py``."""
        check = "" if self.max_abs_diff is None else f"; ONNX Runtime vs PyTorch max |diff| {self.max_abs_diff:.2e}"
        ops = ", ".join(f"{k} {v}" for k, v in sorted(self.ops.items(), key=lambda kv: -kv[1])[:6])
        return (f"wrote {self.path} ({self.path.stat().st_size / 1e6:.1f} MB) for rig {', '.join(self.cameras)}: input "
                f"uint8 {'x'.join(map(str, self.input_shape))}, {len(self.outputs)} outputs, {self.points} lifted points "
                f"(ops: {ops}, ...){check} in {self.seconds:.1f} s")


class NormalisedInput(nn.Module):
    """``graph`` (normalised float images ``[1, N, 3, H, W]`` -> head maps) behind a uint8 ``[1, N, H, W, 3]`` RGB
    input: ``v * (1 / (255 std)) - mean / std``, the dataset's ``(v / 255 - mean) / std`` as one multiply-add."""

    def __init__(self, graph: nn.Module, mean: Sequence[float], std: Sequence[float]) -> None:
        super().__init__()
        self.graph = graph
        m, sd = torch.tensor(list(mean), dtype=torch.float64), torch.tensor(list(std), dtype=torch.float64)
        self.register_buffer("scale", (1.0 / (255.0 * sd)).float().view(1, 1, 3, 1, 1))
        self.register_buffer("shift", (-m / sd).float().view(1, 1, 3, 1, 1))

    def forward(self, imgs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = imgs.permute(0, 1, 4, 2, 3).float()
        return self.graph(x * self.scale + self.shift)


def camera_recipes(dataset: DetectionDataset, index: int = 0) -> list[CameraRecipe]:
    """How the evaluation pipeline of ``dataset`` (``train=False``) turns frame ``index``'s stored images into the
    network input, per camera (:class:`udga.deploy.runtime.CameraRecipe`): the parameters of
    ``DetectionDataset._sample`` / ``_views`` without augmentation, ``virtual_focal`` and ``reduced_decode``
    included."""
    if dataset.train:
        raise ValueError("camera_recipes: an evaluation dataset (train=False) has the transform an export runs")
    if dataset.camera_height is not None:
        raise ValueError("export: data.camera_height (the height normalisation's per-camera homography) is not in the "
                         "ONNX runtime's preprocessing yet; evaluate and infer such a model with PyTorch")
    out = []
    for cam in dataset.frames[index].cameras:
        hw = (int(cam.height), int(cam.width))
        focal = dataset.virtual_focal.get(cam.name, dataset.virtual_focal.get("*"))
        p = (sample_image_aug(np.random.default_rng(0), hw, dataset.input_size, None) if focal is None
             else virtual_camera_aug(hw, dataset.input_size, cam.K, focal))
        r = decode_reduction(hw, p) if dataset.reduced_decode and cam.distortion is None else 1
        nh, nw = round(hw[0] * p.scale), round(hw[1] * p.scale)
        shrink = p.scale < 1 if r == 1 else nw < hw[1] // r
        area = shrink and not (dataset.reduced_decode and 2 * nw >= hw[1] // r)
        if p.flip or p.rotation:
            raise ValueError(f"camera {cam.name}: the evaluation transform has a flip or rotation ({p})")
        out.append(CameraRecipe(cam.name, hw[1], hw[0], np.asarray(cam.K, np.float64),
                                None if cam.distortion is None else np.asarray(cam.distortion, np.float64), (nw, nh),
                                "area" if area else "linear", np.array([[1.0, 0, -p.crop[0]], [0, 1.0, -p.crop[1]]]), r))
    return out


def decode_settings(model: BEVDepthDetector, classes: Sequence[str]) -> dict[str, Any]:
    """The head's decoding as plain values (``udga.decode``; :func:`udga.deploy.runtime.decode_maps` reads them)."""
    head = model.head
    return {"tasks": [list(map(int, t)) for t in head.tasks], "heads": list(head.heads), "bev_range": head.bev_range,
            "res": head.res, "nms_radius": [float(r) for r in head.nms_radius], "max_per_sample": int(head.max_per_sample),
            "classes": list(classes), **{k: (list(v) if isinstance(v, tuple) else v) for k, v in head.decode_args.items()}}


def rig_batch(cfg: Any, root: str, split: Optional[str] = None) -> tuple[dict[str, Any], list[str], str, list[CameraRecipe]]:
    """One frame of the rig_log ``root`` through the evaluation pipeline (no augmentation): its batch of 1,
    the camera names, the frame id and the cameras' preprocessing. The frames of a root share one rig (``rig.yaml``)."""
    _, dataset = _root_dataset(cfg, root, split)
    if len(dataset) == 0:
        raise ValueError(f"rig log {root}: no frames{f' in split {split!r}' if split else ''} to take the calibration from")
    batch = collate([dataset[0]])
    return batch, [c.name for c in dataset.frames[0].cameras], dataset.frames[0].frame_id, camera_recipes(dataset)


def write_onnx(graph: nn.Module, path: str | os.PathLike, example: torch.Tensor, outputs: Sequence[str],
               metadata: dict[str, str], opset: int = OPSET) -> dict[str, int]:
    """Export ``graph`` (one input, ``example``) to ``path`` with ``metadata`` in its ``metadata_props``;
    returns the count of each ONNX op type."""
    try:
        import onnx
    except ImportError:
        raise ImportError("the ONNX export needs onnx: pip install -e \".[deploy]\" (onnx, onnxruntime)") from None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter says it is the legacy one
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # shape checks traced as constants: the shapes are fixed
        torch.onnx.export(graph.eval(), (example,), str(tmp), dynamo=False, opset_version=opset,
                          input_names=[INPUT_NAME], output_names=list(outputs), do_constant_folding=True)
    model = onnx.load(str(tmp))
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(tmp))
    os.replace(tmp, path)
    ops: dict[str, int] = {}
    for node in model.graph.node:
        ops[node.op_type] = ops.get(node.op_type, 0) + 1
    return ops


def export_detector(model: BEVDepthDetector, batch: dict[str, Any], cfg: Any, names: Sequence[str],
                    out: str | os.PathLike, source: Optional[dict[str, Any]] = None, opset: int = OPSET,
                    recipes: Optional[Sequence[CameraRecipe]] = None) -> tuple[StaticBEVDepth, dict[str, int]]:
    """``model`` (eval mode) for the calibration of ``batch`` (batch 1, no augmentation; ``names``: its cameras)
    as the ONNX file ``out`` with the metadata of the module docstring (``cfg``: the resolved config; ``source``:
    where the weights came from; ``recipes``: the cameras' preprocessing, :func:`camera_recipes`, None for a batch
    that does not come from image files). Returns the exported graph module and the count of each ONNX op type."""
    graph = StaticBEVDepth(model.eval(), batch).eval()
    fingerprint = calibration_fingerprint(batch["intrinsics"], batch["img_aug"], batch["cam2ego"], names, cfg.data.input_size)
    metadata = {META_FORMAT: FORMAT, META_RIG: json.dumps(fingerprint.to_dict()),
                META_PREPROCESS: json.dumps({"cameras": [r.to_dict() for r in recipes or ()]}),
                META_DECODE: json.dumps(decode_settings(model, cfg.data.classes)),
                META_CONFIG: json.dumps(config_to_dict(cfg)), META_OUTPUTS: json.dumps(graph.names),
                META_SOURCE: json.dumps(source or {})}
    wrapped = NormalisedInput(graph, cfg.data.img_mean, cfg.data.img_std).eval()
    example = torch.from_numpy(input_images(batch["imgs"], cfg.data.img_mean, cfg.data.img_std))
    return graph, write_onnx(wrapped, out, example, graph.names, metadata, opset)


def _sources(checkpoint: str, base: Optional[str], root: str, frame: str) -> dict[str, Any]:
    return {"checkpoint": str(checkpoint), "checkpoint_sha256": sha256_file(checkpoint), "base": base,
            "base_sha256": sha256_file(base) if base else None, "rig_root": str(root), "frame": frame}


def export_onnx(config: str, root: str, out: str | os.PathLike, checkpoint: str, base: Optional[str] = None,
                overrides: Sequence[str] = (), split: Optional[str] = None, ignore_base_mismatch: bool = False,
                check: bool = True, opset: Optional[int] = None, max_diff: Optional[float] = None) -> ExportSummary:
    """``tools/export.py``: the checkpoint (whole model, or ``adapter.pt`` with its ``base``) for the rig of the
    rig_log ``root`` as an ONNX file ``out`` (module docstring).

    ``check``: the file is written beside ``out`` first and run in ONNX Runtime on the rig's first frame; it
    becomes ``out`` only when its largest difference to the PyTorch model is <= ``max_diff``
    (:func:`keep_if_agrees`), else an :class:`ExportMismatchError` and no file (an older ``out`` is left as it was).
    ``opset`` / ``max_diff``: None for :data:`OPSET` / :data:`MAX_DIFF`; an opset below :data:`MIN_OPSET` is a ValueError.
    """
    start = time.perf_counter()
    opset, max_diff = OPSET if opset is None else int(opset), MAX_DIFF if max_diff is None else float(max_diff)
    if opset < MIN_OPSET:
        raise ValueError(f"opset {opset}: the scatter-add (ScatterND with reduction) needs opset {MIN_OPSET} or newer")
    cfg = load_config(config, overrides)
    check_consistency(cfg, training=False)
    batch, names, frame, recipes = rig_batch(cfg, root, split)  # a bad root fails before the model is loaded
    model = ModelSet(cfg, torch.device("cpu"), checkpoint, base, ignore_base_mismatch=ignore_base_mismatch).get(CHECKPOINT_ROUTE)
    if not isinstance(model, BEVDepthDetector):
        raise ValueError(f"ONNX export is for the BEVDepth family (model.detector: bevdepth); {config} builds "
                         f"{type(model).__name__}")
    out = Path(out)
    staging = out.with_name(out.name + ".unchecked") if check else out
    try:
        graph, ops = export_detector(model, batch, cfg, names, staging, _sources(checkpoint, base, root, frame), opset,
                                     recipes)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    B, N, _, H, W = batch["imgs"].shape
    summary = ExportSummary(out, tuple(names), (B, N, H, W, 3), graph.names, graph.lift.num_points, ops=ops)
    if check:
        summary.max_abs_diff = keep_if_agrees(staging, out, model, batch, max_diff, f"frame {frame} of {root}")
    summary.seconds = time.perf_counter() - start
    logger.info("export: %s", summary.line())
    return summary


def keep_if_agrees(staging: str | os.PathLike, out: str | os.PathLike, model: BEVDepthDetector,
                   batch: dict[str, Any], max_diff: float = MAX_DIFF, where: str = "the rig's frame") -> float:
    """Move the written file ``staging`` to ``out`` when ONNX Runtime agrees with ``model`` on ``batch`` to
    ``max_diff`` (:func:`max_difference`); returns the difference. Otherwise (a NaN included) ``staging`` is
    deleted and an :class:`ExportMismatchError` names the difference, the threshold and ``where``."""
    staging, out = Path(staging), Path(out)
    try:
        diff = max_difference(staging, model, batch)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    if not diff <= max_diff:
        staging.unlink(missing_ok=True)
        raise ExportMismatchError(f"the exported graph differs from the PyTorch model on {where}: max |ONNX Runtime - "
                                  f"PyTorch| {diff:.3g} over the head maps > --max-diff {max_diff:g}; {out} not written")
    os.replace(staging, out)
    return diff


@torch.no_grad()
def max_difference(path: str | os.PathLike, model: BEVDepthDetector, batch: dict[str, Any]) -> float:
    """The largest |ONNX Runtime - PyTorch| over the head maps of ``model`` on ``batch`` (eval mode)."""
    runtime = OnnxDetector(path)
    got = runtime.network(runtime.check_batch(batch))
    want = model.eval()(batch)["task_outputs"]
    return max(float((g[k] - w[k].float()).abs().max()) for g, w in zip(got, want) for k in w)

