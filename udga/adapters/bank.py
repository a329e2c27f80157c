"""A rig-keyed adapter bank: one base model per fleet, one small adaptation per vehicle type.

An adaptation run records its target rig's calibration **fingerprint** in ``adapter.pt``
(key ``"rig_fingerprint"``, a plain dict, loadable with ``weights_only=True``)::

    {"version": 1,
     "input_size": [H, W],                                  # network input, pixels
     "cameras": [{"name": str,
                  "K": [[fx, s, cx], [0, fy, cy], [0, 0, 1]],   # intrinsics at the network input
                  "cam2ego": 4x4}],                             # OpenCV camera -> ego frame, metres
     "tolerance": {"pixels": float, "metres": float, "degrees": float}}

"At the network input" means ``img_aug @ K`` with the evaluation-time image transform (resize to
cover the input, bottom crop, centred): two rigs whose cameras give the network the same rays
are the same rig to the model, whatever their stored image size.

A bank is a folder of such files (``**/adapter.pt``, e.g. the adaptation runs' work dirs).
:meth:`AdapterBank.match` compares a query rig with every entry camera by camera, **by name** (the
order in which a rig lists its cameras does not matter): the worst of ``|dK| / pixels``,
``|dt| / metres`` and ``angle(R_a^T R_b) / degrees`` over the cameras, with the entry's tolerance,
is the distance; a rig matches the nearest entry with distance <= 1. Another set of camera names
(a renamed, missing or extra camera) is another rig and never matches.

:meth:`RigFingerprint.of` is the one place a fingerprint is computed (intrinsics at the network
input from the stored ``K`` and the image transform): the frame records' (``udga.engine.rig_bank``,
also their calibration key), the export's (``udga.deploy.onnx_detector``) and the adaptation run's.
An unreadable ``adapter.pt`` under the bank, or one that holds no dict, is a :class:`BankFileError`
naming the file.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch

from udga.utils import get_logger

__all__ = ["FINGERPRINT_KEY", "Tolerance", "RigFingerprint", "RigDistance", "BankEntry", "BankMatch", "BankFileError",
           "AdapterBank", "rig_distance", "camera_differences", "read_fingerprint"]

log = get_logger(__name__)

FINGERPRINT_KEY = "rig_fingerprint"
_VERSION = 1
_ADAPTER_FORMAT = "udga-adapters"  # the adapters package's checkpoint format prefix (udga.adapters.checkpoint.FORMAT)


@dataclass(frozen=True)
class Tolerance:
    """How far two calibrations may be apart and still be one rig."""

    pixels: float = 2.0  # intrinsics at the network input (fx, fy, cx, cy), pixels
    metres: float = 0.05  # camera centre in the ego frame
    degrees: float = 1.0  # camera orientation (angle of R_a^T R_b)

    def widened(self, pixels: float, metres: float, degrees: float) -> "Tolerance":
        """This tolerance plus a measured spread (e.g. between the calibrations of one rig's logs)."""
        return Tolerance(self.pixels + pixels, self.metres + metres, self.degrees + degrees)


@dataclass
class RigFingerprint:
    """One rig's calibration as the network sees it.

    ``K``: float64 ``[N, 3, 3]`` intrinsics at the network input; ``cam2ego``: float64 ``[N, 4, 4]``
    OpenCV camera -> ego frame (metres); ``input_size``: (H, W) of the network input.
    """

    names: tuple[str, ...]
    K: np.ndarray
    cam2ego: np.ndarray
    input_size: tuple[int, int]
    tolerance: Tolerance = field(default_factory=Tolerance)

    @classmethod
    def of(cls, names: Sequence[str], K: np.ndarray, img_aug: np.ndarray, cam2ego: np.ndarray, input_size: Sequence[int],
           tolerance: Optional[Tolerance] = None) -> "RigFingerprint":
        """The fingerprint of N cameras: ``K`` [N, 3, 3] of the stored images, ``img_aug`` [N, 3, 3] stored ->
        network-input pixels (the evaluation transform), ``cam2ego`` [N, 4, 4]; float64, ``img_aug @ K``."""
        K_in = np.asarray(img_aug, dtype=np.float64) @ np.asarray(K, dtype=np.float64)
        T = np.array(cam2ego, dtype=np.float64)
        if not (len(names) == K_in.shape[0] == T.shape[0]):
            raise ValueError(f"{len(names)} camera names for {K_in.shape[0]} intrinsics and {T.shape[0]} cam2ego")
        if len(set(names)) != len(names):
            raise ValueError(f"a rig names each camera once; got {', '.join(names)}")
        return cls(tuple(str(n) for n in names), K_in, T, (int(input_size[0]), int(input_size[1])), tolerance or Tolerance())

    def key(self) -> bytes:
        """Equal for fingerprints of the same calibration to 1e-9 (names, K, cam2ego, input size): the
        calibration key that groups frames so that each distinct rig is matched once."""
        parts = np.round(np.concatenate([self.K.ravel(), self.cam2ego.ravel(), np.asarray(self.input_size, float)]), 9)
        return parts.tobytes() + "|".join(self.names).encode()

    def ordered(self, names: Sequence[str]) -> "RigFingerprint":
        """This fingerprint with its cameras in the order of ``names`` (the same set of names)."""
        at = {n: i for i, n in enumerate(self.names)}
        idx = [at[n] for n in names]
        return RigFingerprint(tuple(names), self.K[idx], self.cam2ego[idx], self.input_size, self.tolerance)

    def to_dict(self) -> dict[str, Any]:
        """The plain-dict form stored in ``adapter.pt`` (module docstring)."""
        cams = [{"name": n, "K": np.asarray(k, float).tolist(), "cam2ego": np.asarray(t, float).tolist()}
                for n, k, t in zip(self.names, self.K, self.cam2ego)]
        tol = self.tolerance
        return {"version": _VERSION, "input_size": [int(v) for v in self.input_size], "cameras": cams,
                "tolerance": {"pixels": tol.pixels, "metres": tol.metres, "degrees": tol.degrees}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RigFingerprint":
        """Inverse of :meth:`to_dict`; a malformed dict is a ``ValueError``."""
        try:
            if int(data["version"]) != _VERSION:
                raise ValueError(f"fingerprint version {data['version']} (this udga reads {_VERSION})")
            cams = list(data["cameras"])
            K = np.asarray([c["K"] for c in cams], dtype=np.float64).reshape(len(cams), 3, 3)
            T = np.asarray([c["cam2ego"] for c in cams], dtype=np.float64).reshape(len(cams), 4, 4)
            return cls(tuple(str(c["name"]) for c in cams), K, T, tuple(int(v) for v in data["input_size"]),
                       Tolerance(**{k: float(v) for k, v in dict(data["tolerance"]).items()}))
        except (KeyError, TypeError) as err:
            raise ValueError(f"malformed rig fingerprint: {type(err).__name__} {err}") from None

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class RigDistance:
    """How far a query rig is from a reference, in units of the reference's tolerance (<= 1: the same rig)."""

    value: float  # inf when the camera counts differ
    camera: str = ""  # the camera where it is worst
    detail: str = ""  # e.g. "translation 0.41 m"

    def __str__(self) -> str:
        if math.isinf(self.value):
            return self.detail
        if not self.camera:
            return "the same calibration"
        return f"{self.value:.2f} x tolerance (worst: camera {self.camera}, {self.detail})"


def camera_differences(K_a: np.ndarray, T_a: np.ndarray, K_b: np.ndarray, T_b: np.ndarray) -> tuple[float, float, float]:
    """(pixels, metres, degrees) between two cameras: the largest difference of (fx, fy, cx, cy) of the
    network-input intrinsics ``K`` [3, 3], the distance of the centres and the rotation angle of ``cam2ego`` [4, 4]."""
    idx = ([0, 1, 0, 1], [0, 1, 2, 2])  # fx, fy, cx, cy
    rel = np.asarray(T_a)[:3, :3].T @ np.asarray(T_b)[:3, :3]
    deg = math.degrees(math.acos(float(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))))
    return (float(np.abs(np.asarray(K_a)[idx] - np.asarray(K_b)[idx]).max()),
            float(np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3])), deg)


def _camera_terms(query: RigFingerprint, ref: RigFingerprint, n: int) -> list[tuple[float, str]]:
    """(distance in tolerance units, description) of camera ``n``'s intrinsics, translation and rotation."""
    tol = ref.tolerance
    dk, dt, deg = camera_differences(query.K[n], query.cam2ego[n], ref.K[n], ref.cam2ego[n])
    return [(dk / tol.pixels, f"intrinsics {dk:.3g} px"), (dt / tol.metres, f"translation {dt:.3g} m"),
            (deg / tol.degrees, f"rotation {deg:.3g} deg")]


def rig_distance(query: RigFingerprint, ref: RigFingerprint) -> RigDistance:
    """The distance of ``query`` from ``ref`` (module docstring), cameras matched by name, with ``ref``'s tolerance."""
    if sorted(query.names) != sorted(ref.names):
        return RigDistance(math.inf, detail=f"other cameras: {', '.join(query.names)} (the bank's rig has "
                                            f"{', '.join(ref.names)})")
    query = query.ordered(ref.names)
    worst = RigDistance(0.0)
    for n in range(len(ref)):
        for value, detail in _camera_terms(query, ref, n):
            if value > worst.value:
                worst = RigDistance(value, query.names[n], detail)
    return worst


def read_fingerprint(state: Mapping[str, Any], where: str = "checkpoint") -> Optional[RigFingerprint]:
    """The rig fingerprint stored in an adapter checkpoint dict, or None when it has none."""
    data = state.get(FINGERPRINT_KEY) if isinstance(state, Mapping) else None
    if data is None:
        return None
    try:
        return RigFingerprint.from_dict(data)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


class BankFileError(ValueError):
    """A file of the bank that cannot be read as an adapter checkpoint."""


def _read_state(path: Path, root: Path) -> Any:
    """``torch.load`` of a bank file, any failure as one :class:`BankFileError` line naming it."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - pickle, zip, EOF and weights_only errors all mean "not readable"
        detail = " ".join(str(err).split())[:160] or type(err).__name__
        raise BankFileError(f"adapter bank {root}: {path} cannot be read ({type(err).__name__}: {detail}); "
                            f"remove it or replace it with the adaptation run's adapter.pt") from None
    if not isinstance(state, Mapping):
        raise BankFileError(f"adapter bank {root}: {path} holds a {type(state).__name__}, not an adapter checkpoint "
                            f"(a dict); remove it or replace it with the adaptation run's adapter.pt")
    return state


@dataclass
class BankEntry:
    """One adapter of the bank: its file, its rig and the base file it was trained on."""

    name: str  # the file's folder relative to the bank (the run's name)
    path: Path
    fingerprint: RigFingerprint
    base_sha256: Optional[str]


@dataclass
class BankMatch:
    """The outcome of :meth:`AdapterBank.match`: ``entry`` (None: no rig within tolerance, run the base),
    the ``nearest`` entry and its distance either way."""

    entry: Optional[BankEntry]
    nearest: Optional[BankEntry]
    distance: RigDistance
    also: tuple[str, ...] = ()  # other entries within tolerance (the bank holds the rig twice)

    def describe(self) -> str:
        """One line for a log: the adapter used, or the nearest rig and how far it is."""
        if self.entry is not None:
            others = f"; also within tolerance, not used: {', '.join(self.also)}" if self.also else ""
            return f"adapter {self.entry.name} ({self.entry.path}; {self.distance}){others}"
        if self.nearest is None:
            return "no rig in the bank"
        return f"nearest rig {self.nearest.name} ({self.nearest.path}) is {self.distance}"


class AdapterBank:
    """The adapters of a folder, keyed by the rig fingerprint in each file.

    Args:
        root: the folder; every ``adapter.pt`` below it is read (``pattern``).
        base_sha256: the base checkpoint's SHA-256; entries trained on another base are left out
            with a warning (None: keep all, the loader checks the base).
    """

    def __init__(self, root: str | os.PathLike, base_sha256: Optional[str] = None, pattern: str = "adapter.pt") -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise NotADirectoryError(f"adapter bank folder not found: {self.root}")
        self.entries: list[BankEntry] = []
        for path in sorted(self.root.rglob(pattern)):
            entry = self._entry(path, base_sha256)
            if entry is not None:
                self.entries.append(entry)
        if not self.entries:
            raise FileNotFoundError(f"adapter bank {self.root}: no {pattern} with a rig fingerprint "
                                    f"(an adaptation run writes one: tools/adapt.py)")
        log.info("adapter bank %s: %d rigs (%s)", self.root, len(self.entries), ", ".join(e.name for e in self.entries))

    def _entry(self, path: Path, base_sha256: Optional[str]) -> Optional[BankEntry]:
        state = _read_state(path, self.root)
        if not str(state.get("format", "")).startswith(_ADAPTER_FORMAT):
            log.warning("adapter bank: %s is not an adapter checkpoint; left out", path)
            return None
        fp = read_fingerprint(state, str(path))
        if fp is None:
            log.warning("adapter bank: %s records no rig fingerprint (made before udga recorded it); left out", path)
            return None
        sha = state.get("base_sha256")
        if base_sha256 is not None and sha is not None and sha != base_sha256:
            log.warning("adapter bank: %s was trained on another base (SHA-256 %s..., the base is %s...); left out",
                        path, sha[:16], base_sha256[:16])
            return None
        name = str(path.parent.relative_to(self.root)) if path.parent != self.root else path.stem
        return BankEntry(name, path, fp, sha)

    def match(self, query: RigFingerprint) -> BankMatch:
        """The entry whose rig is within tolerance and nearest to ``query`` (or none, with the nearest); a tie
        goes to the first entry in path order, and the other entries within tolerance are named."""
        scored = sorted(((rig_distance(query, e.fingerprint), i) for i, e in enumerate(self.entries)),
                        key=lambda d: (d[0].value, d[1]))
        dist, i = scored[0]
        nearest = self.entries[i] if not math.isinf(dist.value) else None
        also = tuple(self.entries[j].name for d, j in scored[1:] if d.value <= 1.0)
        return BankMatch(self.entries[i] if dist.value <= 1.0 else None, nearest, dist, also)

    def __len__(self) -> int:
        return len(self.entries)

    def names(self) -> Sequence[str]:
        return [e.name for e in self.entries]
