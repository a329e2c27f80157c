"""Rig fingerprints of frame records and the routing of frames to an adapter bank's adapters
(:mod:`udga.adapters.bank` compares and reads; the records and the image transform are here).

The fingerprint of a frame is, per camera in the frame's order, the intrinsics at the network
input (``img_aug @ K`` with the evaluation-time transform of :func:`udga.data.augment.sample_image_aug`)
and ``cam2ego`` of the record (key-frame ego frame, z = 0 on the road). It is the plain transform, also
where ``data.<domain>.virtual_focal`` resamples the evaluated images: the rig an adapter was trained on
(with training augmentation about that transform) stays the rig it is matched with.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from udga.adapters.bank import AdapterBank, BankMatch, RigFingerprint, Tolerance, camera_differences
from udga.data.augment import image_aug_matrix, sample_image_aug
from udga.data.records import CameraRecord, FrameRecord
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["network_intrinsics", "frame_fingerprint", "rig_fingerprint", "route_frames", "UnknownRigError"]


class UnknownRigError(ValueError):
    """``strict`` routing: a rig that no adapter of the bank was trained on."""


def network_intrinsics(cam: CameraRecord, input_size: Sequence[int]) -> np.ndarray:
    """K [3, 3] at the network input of ``input_size`` (H, W): the evaluation transform after the stored K."""
    hw, out_hw = (int(cam.height), int(cam.width)), (int(input_size[0]), int(input_size[1]))
    aug = image_aug_matrix(hw, out_hw, sample_image_aug(None, hw, out_hw, None))  # cfg None: no randomness drawn
    return aug @ np.asarray(cam.K, dtype=np.float64)


def frame_fingerprint(frame: FrameRecord, input_size: Sequence[int], tolerance: Optional[Tolerance] = None) -> RigFingerprint:
    """The rig of one frame record (its cameras in order)."""
    K = np.stack([network_intrinsics(c, input_size) for c in frame.cameras])
    T = np.stack([np.asarray(c.cam2ego, dtype=np.float64) for c in frame.cameras])
    return RigFingerprint(tuple(c.name for c in frame.cameras), K, T, (int(input_size[0]), int(input_size[1])),
                          tolerance or Tolerance())


def _calibration_key(frame: FrameRecord) -> bytes:
    """Frames with equal calibration (to 1e-9) share a key, so each distinct rig is fingerprinted once."""
    parts = [np.round(np.concatenate([np.ravel(c.K), np.ravel(c.cam2ego), [c.width, c.height]]), 9) for c in frame.cameras]
    return np.concatenate(parts).tobytes() + "|".join(c.name for c in frame.cameras).encode()


def _distinct(frames: Sequence[FrameRecord], input_size: Sequence[int]) -> dict[bytes, tuple[RigFingerprint, list[int]]]:
    """Distinct calibrations: key -> (fingerprint, indices of its frames), in first-appearance order."""
    out: dict[bytes, tuple[RigFingerprint, list[int]]] = {}
    for i, fr in enumerate(frames):
        key = _calibration_key(fr)
        if key not in out:
            out[key] = (frame_fingerprint(fr, input_size), [])
        out[key][1].append(i)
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
        if len(fp) != len(ref):
            raise ValueError(f"frame {frames[idx[0]].frame_id} has {len(fp)} cameras, frame "
                             f"{frames[groups[0][1][0]].frame_id} {len(ref)}: not one rig")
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
