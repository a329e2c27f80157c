"""An exported ONNX detector (:mod:`udga.deploy.export`) on udga's batches: the file through the torch-free
:class:`udga.deploy.runtime.Runtime` (session, metadata), the PyTorch head's decoding for the boxes, and the rig
check of a batch (the benchmarks and the export's own check use it; a vehicle runs ``udga.deploy.runtime``).

An exported graph is only right for the calibration it was built for (its lift-splat geometry is constant),
so :meth:`OnnxDetector.check_calibration` compares every batch's calibration (intrinsics at the network input
``img_aug @ K``, ``cam2ego``) with the rig fingerprint in the file's metadata **exactly**
(:func:`udga.deploy.rig.calibration_mismatch`: every entry to 1e-6 relative; not the adapter bank's tolerance,
which chooses adapters), and refuses another calibration with a :class:`RigMismatchError` naming the camera and
the difference. ``bev_aug`` must be the identity (no augmentation).

``onnxruntime`` is the ``deploy`` extra (``pip install -e ".[deploy]"``); it is imported when a file is opened.
The graph takes uint8 images (:func:`input_images`: a batch's normalised ``imgs`` back to the pixels they were
made from).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from udga.adapters.bank import RigFingerprint, Tolerance
from udga.deploy.rig import calibration_mismatch
from udga.deploy.runtime import META_CONFIG, META_RIG, RigMismatchError, Runtime, import_onnxruntime
from udga.engine.schema import config_from_dict
from udga.models.build import build_detector
from udga.models.detector import undo_bev_aug
from udga.models.static_lift import maps_by_task
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["RigMismatchError", "OnnxDetector", "calibration_fingerprint", "import_onnxruntime", "input_images"]


def calibration_fingerprint(intrinsics: torch.Tensor, img_aug: torch.Tensor, cam2ego: torch.Tensor, names: Sequence[str],
                            input_size: Sequence[int], tolerance: Optional[Tolerance] = None) -> RigFingerprint:
    """The calibration of the first sample of a batch as the network sees it: ``img_aug @ K`` [N, 3, 3] and
    ``cam2ego`` [N, 4, 4] (key-frame ego frame), float64, from ``intrinsics`` / ``img_aug`` [B, N, 3, 3] and
    ``cam2ego`` [B, N, 4, 4]; ``names``: the N cameras in order, ``input_size``: (H, W)."""
    return RigFingerprint.of(names, intrinsics[0].double().cpu().numpy(), img_aug[0].double().cpu().numpy(),
                             cam2ego[0].double().cpu().numpy(), input_size, tolerance)


def input_images(imgs: torch.Tensor, mean: Sequence[float], std: Sequence[float]) -> np.ndarray:
    """A batch's normalised network-input images ``[1, N, 3, H, W]`` (``data.img_mean`` / ``data.img_std``) -> the
    uint8 ``[1, N, H, W, 3]`` RGB pixels they were made from (the exported graph's input; exact for images of the
    dataset, which normalises uint8 pixels)."""
    m = torch.tensor(list(mean), dtype=torch.float64).view(1, 1, 3, 1, 1)
    sd = torch.tensor(list(std), dtype=torch.float64).view(1, 1, 3, 1, 1)
    pixels = ((imgs.detach().double().cpu() * sd + m) * 255.0).round().clamp(0, 255).to(torch.uint8)
    return np.ascontiguousarray(pixels.permute(0, 1, 3, 4, 2).numpy())


class OnnxDetector:
    """An exported detector file in ONNX Runtime (CPU by default).

    Args:
        path: the ``.onnx`` file of ``tools/export.py``.
        threads: ONNX Runtime's intra-op threads (None: its default, one per core).
        providers: execution providers (default ``["CPUExecutionProvider"]``).
    """

    def __init__(self, path: str | os.PathLike, threads: Optional[int] = None,
                 providers: Optional[list[str]] = None) -> None:
        self.runtime = Runtime(path, threads, providers)
        self.path, self.session, self.source = self.runtime.path, self.runtime.session, self.runtime.source
        meta = self.session.get_modelmeta().custom_metadata_map
        self.fingerprint = RigFingerprint.from_dict(json.loads(meta[META_RIG]))
        self.cfg = config_from_dict(json.loads(meta[META_CONFIG]), origin=f"{self.path} metadata")
        self.outputs, self.input_name = self.runtime.outputs, self.runtime.input_name
        self.head = build_detector(self.cfg.model, self.cfg.data.input_size).head.eval()  # decoding only
        self.threads = threads

    # ------------------------------------------------------------------ the rig check
    def check_calibration(self, intrinsics: torch.Tensor, img_aug: torch.Tensor, cam2ego: torch.Tensor,
                          bev_aug: Optional[torch.Tensor] = None, where: str = "the batch") -> None:
        """Refuse a calibration other than the file's rig (:class:`RigMismatchError`).

        Args:
            intrinsics [1, N, 3, 3] of the stored images, img_aug [1, N, 3, 3] stored -> input pixels,
            cam2ego [1, N, 4, 4] camera -> key-frame ego frame, bev_aug [1, 4, 4] (must be the identity).
        """
        fp = self.fingerprint
        if intrinsics.shape[1] != len(fp):
            raise RigMismatchError(f"{self.path} was built for a rig of {len(fp)} cameras ({', '.join(fp.names)}); "
                                   f"{where} has {intrinsics.shape[1]}")
        query = calibration_fingerprint(intrinsics, img_aug, cam2ego, fp.names, fp.input_size, fp.tolerance)
        problem = calibration_mismatch((query.names, query.K, query.cam2ego), (fp.names, fp.K, fp.cam2ego))
        if problem is not None:
            raise RigMismatchError(f"{self.path} was built for another calibration than {where}'s: {problem}; "
                                   f"export it for this rig: tools/export.py --root <its rig log>")
        if bev_aug is not None and not torch.allclose(bev_aug.double().cpu(), torch.eye(4, dtype=torch.float64), atol=1e-6):
            raise RigMismatchError(f"{self.path}: {where} has a BEV augmentation (bev_aug is not the identity); the "
                                   f"exported graph's geometry is for unaugmented frames")

    def check_batch(self, batch: dict[str, Any]) -> np.ndarray:
        """The batch's images as the graph's input uint8 [1, N, H, W, 3] (:func:`input_images`), after checking
        their shape and :meth:`check_calibration`."""
        imgs = batch["imgs"]
        want = (1, len(self.fingerprint), 3, *self.fingerprint.input_size)
        if tuple(imgs.shape) != want:
            raise ValueError(f"batch['imgs'] is {tuple(imgs.shape)}; {self.path} takes {want} (batch 1, its rig's "
                             f"{len(self.fingerprint)} cameras at the network input)")
        self.check_calibration(batch["intrinsics"], batch["img_aug"], batch["cam2ego"], batch.get("bev_aug"))
        return input_images(imgs, self.cfg.data.img_mean, self.cfg.data.img_std)

    # ------------------------------------------------------------------ network and post-processing
    def network(self, imgs: np.ndarray) -> list[dict[str, torch.Tensor]]:
        """The graph on images uint8 [1, N, H, W, 3] (no check): per task ``{heatmap, reg, ...}`` [1, c, Y, X] tensors."""
        values = self.session.run(self.outputs, {self.input_name: imgs})
        return maps_by_task(self.outputs, [torch.from_numpy(v) for v in values])

    def decode(self, outputs: list[dict[str, torch.Tensor]]) -> list[dict[str, torch.Tensor]]:
        """The head's decoding (top-k, score threshold, circle NMS), as ``BEVDepthDetector.predict``: per sample
        ``{boxes [M, 7], scores [M], labels [M]}`` in the key-frame ego frame (bev_aug is the identity)."""
        eye = torch.eye(4)
        return [{"boxes": undo_bev_aug(d["boxes"], eye), "scores": d["scores"], "labels": d["labels"]}
                for d in self.head.decode(outputs)]

    def predict(self, batch: dict[str, Any]) -> list[dict[str, torch.Tensor]]:
        """:meth:`check_batch`, :meth:`network` and :meth:`decode` of one frame's batch."""
        return self.decode(self.network(self.check_batch(batch)))
