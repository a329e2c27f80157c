"""Rig fingerprints of frame records, the routing of frames to an adapter bank's adapters
(:mod:`udga.adapters.bank` compares and reads; the records and the image transform are here), and
:class:`ResidentBank`: one base model resident for the whole bank, the adapters swapped in.

The fingerprint of a frame is, per camera in the frame's order, the intrinsics at the network
input (``img_aug @ K`` with the evaluation-time transform of :func:`udga.data.augment.sample_image_aug`)
and ``cam2ego`` of the record (key-frame ego frame, z = 0 on the road). It is the plain transform, also
where ``data.<domain>.virtual_focal`` resamples the evaluated images: the rig an adapter was trained on
(with training augmentation about that transform) stays the rig it is matched with.
"""

from __future__ import annotations

import copy
import functools
from typing import Any, Optional, Sequence

import numpy as np
import torch
from torch import nn

from udga.adapters.bank import AdapterBank, BankMatch, RigFingerprint, Tolerance, camera_differences
from udga.adapters.checkpoint import load_adapter_state_dict
from udga.adapters.inject import config_from_dict, inject_adapters
from udga.adapters.recal import SOURCE_ATTR, bn_statistics, load_bn_statistics
from udga.data.augment import image_aug_matrix, sample_image_aug
from udga.data.records import CameraRecord, FrameRecord
from udga.engine.build import build_model
from udga.engine.checkpoint import load_checkpoint, load_model_state
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["network_intrinsics", "frame_fingerprint", "rig_fingerprint", "route_frames", "UnknownRigError", "ResidentBank"]


class UnknownRigError(ValueError):
    """``strict`` routing: a rig that no adapter of the bank was trained on."""


@functools.lru_cache(maxsize=256)
def _eval_aug(height: int, width: int, input_h: int, input_w: int) -> np.ndarray:
    """The evaluation transform [3, 3] (stored -> network-input pixels) of an image size; read-only."""
    hw, out_hw = (height, width), (input_h, input_w)
    aug = image_aug_matrix(hw, out_hw, sample_image_aug(None, hw, out_hw, None))  # cfg None: no randomness drawn
    aug = np.asarray(aug, dtype=np.float64)
    aug.flags.writeable = False
    return aug


def network_intrinsics(cam: CameraRecord, input_size: Sequence[int]) -> np.ndarray:
    """K [3, 3] at the network input of ``input_size`` (H, W): the evaluation transform after the stored K."""
    return _eval_aug(int(cam.height), int(cam.width), int(input_size[0]), int(input_size[1])) @ np.asarray(cam.K, np.float64)


def frame_fingerprint(frame: FrameRecord, input_size: Sequence[int], tolerance: Optional[Tolerance] = None) -> RigFingerprint:
    """The rig of one frame record (:meth:`RigFingerprint.of`, its cameras in the record's order)."""
    cams = frame.cameras
    aug = [_eval_aug(int(c.height), int(c.width), int(input_size[0]), int(input_size[1])) for c in cams]
    return RigFingerprint.of([c.name for c in cams], np.stack([np.asarray(c.K, np.float64) for c in cams]), np.stack(aug),
                             np.stack([np.asarray(c.cam2ego, np.float64) for c in cams]), input_size, tolerance)


def _distinct(frames: Sequence[FrameRecord], input_size: Sequence[int]) -> dict[bytes, tuple[RigFingerprint, list[int]]]:
    """Distinct calibrations: key -> (fingerprint, indices of its frames), in first-appearance order."""
    out: dict[bytes, tuple[RigFingerprint, list[int]]] = {}
    for i, fr in enumerate(frames):
        fp = frame_fingerprint(fr, input_size)
        out.setdefault(fp.key(), (fp, []))[1].append(i)
    return out


def rig_fingerprint(frames: Sequence[FrameRecord], input_size: Sequence[int],
                    tolerance: Optional[Tolerance] = None) -> RigFingerprint:
    """The fingerprint of the rig of ``frames`` (an adaptation run's target train frames).

    The most frequent calibration is the reference; when the frames hold several (nuScenes logs of
    different cars of one rig type), the tolerance is widened by their largest deviation from it.
    Frames with different camera counts are an error.
    """
    if not frames:
        raise ValueError("rig_fingerprint: no frames")
    groups = sorted(_distinct(frames, input_size).values(), key=lambda g: -len(g[1]))
    ref = groups[0][0]
    spread = np.zeros(3)  # pixels, metres, degrees
    for fp, idx in groups[1:]:
        if sorted(fp.names) != sorted(ref.names):
            raise ValueError(f"frame {frames[idx[0]].frame_id} has cameras {', '.join(fp.names)}, frame "
                             f"{frames[groups[0][1][0]].frame_id} {', '.join(ref.names)}: not one rig")
        fp = fp.ordered(ref.names)
        for n in range(len(ref)):
            spread = np.maximum(spread, camera_differences(fp.K[n], fp.cam2ego[n], ref.K[n], ref.cam2ego[n]))
    ref.tolerance = tolerance or Tolerance()
    if len(groups) > 1:
        ref.tolerance = ref.tolerance.widened(*spread.tolist())
        logger.info("rig fingerprint over %d calibrations: tolerance widened by %.3g px, %.3g m, %.3g deg",
                    len(groups), *spread.tolist())
    return ref


def route_frames(frames: Sequence[FrameRecord], bank: AdapterBank, input_size: Sequence[int], strict: bool = False,
                 where: str = "") -> dict[Optional[str], list[int]]:
    """Indices of ``frames`` per bank entry name (None: no rig within tolerance, the base model).

    An unknown rig is a warning naming the nearest rig of the bank and how far it is (``strict``:
    an :class:`UnknownRigError`). ``where``: what the frames are (a root, a split), for the messages.
    """
    routes: dict[Optional[str], list[int]] = {}
    for fp, idx in _distinct(frames, input_size).values():
        match: BankMatch = bank.match(fp)
        first = frames[idx[0]]
        label = f"{where + ': ' if where else ''}{len(idx)} frame(s) of one rig (first {first.frame_id})"
        if match.entry is None:
            message = f"{label}: the rig is not in the adapter bank {bank.root}; {match.describe()}"
            if strict:
                raise UnknownRigError(message + " (--strict)")
            logger.warning("%s; running the base model", message)
        elif match.also:
            logger.warning("%s: %s", label, match.describe())
        else:
            logger.info("%s: %s", label, match.describe())
        routes.setdefault(match.entry.name if match.entry else None, []).extend(idx)
    return {k: sorted(v) for k, v in routes.items()}


class ResidentBank:
    """The models of an adapter bank with one base resident: memory grows with the adapters, not the bases.

    The base model is loaded once. Each adapter configuration of the bank gets one injected copy of it whose
    base parameters and constant buffers *are* the base's (shared tensors; only the BatchNorm statistics, which a
    recalibrated entry replaces, are copied), and an entry's
    adapters (and recalibrated statistics, if it has them) are copied into that copy when it is asked for; the
    previous entry's statistics are put back to the base's first. The adapter files are read once and kept
    (CPU tensors, a few MB each). The outputs are those of loading each ``adapter.pt`` into a fresh base.

    Args:
        cfg: the run config (the model is built for it). base: the base checkpoint the bank's entries were
        trained on (the bank checked their file hashes). ignore_base_mismatch: a base fingerprint mismatch warns.
    """

    def __init__(self, cfg: Any, device: torch.device, base: str, bank: AdapterBank, ignore_base_mismatch: bool = False) -> None:
        self.cfg, self.device, self.base_path, self.bank, self.ignore = cfg, device, str(base), bank, ignore_base_mismatch
        model = build_model(cfg, torch.device("cpu"), init=False)
        load_model_state(model, load_checkpoint(self.base_path), self.base_path)
        self.base = model.to(device).eval()
        self._source = bn_statistics(self.base)  # the base's own statistics, by wrapper-free name
        self._states: dict[str, dict[str, Any]] = {}  # entry name -> its adapter checkpoint
        self._copies: dict[str, nn.Module] = {}  # adapter config (JSON-like key) -> the injected copy
        self._loaded: dict[str, str] = {}  # adapter config key -> the entry whose adapters the copy holds

    def _copy_for(self, config: dict[str, Any]) -> tuple[str, nn.Module]:
        key = repr(sorted(config.items()))
        if key not in self._copies:
            shared = {id(t): t for t in self.base.parameters()}  # deepcopy leaves these as they are: shared ...
            for module in self.base.modules():  # ... and the constant buffers (frustum, bins); BatchNorm's are copied
                if not isinstance(module, nn.modules.batchnorm._BatchNorm):
                    shared.update({id(b): b for b in module.buffers(recurse=False)})
            model = copy.deepcopy(self.base, memo=shared)
            inject_adapters(model, config_from_dict(config))
            self._copies[key] = model.to(self.device).eval()
        return key, self._copies[key]

    def get(self, name: Optional[str]) -> nn.Module:
        """The base (``name`` None) or the base with entry ``name``'s adapters, in eval mode on the device."""
        if name is None:
            return self.base
        entry = next((e for e in self.bank.entries if e.name == name), None)
        if entry is None:
            raise KeyError(f"adapter bank {self.bank.root} has no entry {name!r}")
        if name not in self._states:
            self._states[name] = load_checkpoint(str(entry.path))
        state = self._states[name]
        key, model = self._copy_for(state["config"])
        if self._loaded.get(key) != name:
            load_bn_statistics(model, self._source)  # undo the previous entry's recalibrated statistics
            if hasattr(model, SOURCE_ATTR):
                delattr(model, SOURCE_ATTR)
            load_adapter_state_dict(model, state, None, self.ignore)  # the base's file hash: checked by the bank
            self._loaded[key] = name
            logger.info("adapter bank: %s's adapters swapped into the resident base", name)
        return model
