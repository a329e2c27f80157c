"""The exported detector without torch: what a vehicle computer runs (numpy, OpenCV and onnxruntime only).

:class:`Runtime` opens a file of ``tools/export.py`` (format ``udga-onnx-v2``) and runs one frame of its rig:

1. **Preprocessing** per camera, the evaluation's exactly (``udga.data.dataset`` with ``train=False``, checked
   to the pixel by ``tests/test_deploy_runtime.py``): decode (``cv2.imdecode``, BGR; at 1/r with
   ``data.reduced_decode``), undistort with the stored ``K`` and OpenCV ``(k1, k2, p1, p2, k3)`` of ``rig.yaml``
   (``cv2.initUndistortRectifyMap`` + ``cv2.remap``, bilinear, black outside, K kept), ``cv2.resize`` to the size
   the evaluation transform gives (area filter when shrinking), the crop as one ``cv2.warpAffine`` (zeros
   outside), BGR -> RGB. The per-camera recipe is in the file (``udga.preprocess``), so the runtime needs no
   config.
2. **The network**: the graph takes ``imgs`` uint8 ``[1, N, H, W, 3]`` (RGB, the network input size, the rig's
   cameras in the file's order) and normalises inside (``(v / 255 - mean) / std``); it returns the CenterPoint
   head's maps ``task<t>.<map>`` ``[1, c, Y, X]``.
3. **Decoding** as ``CenterHead.decode`` + ``BEVDepthDetector.predict`` (``udga.models``), in numpy: sigmoid
   heatmap, top-k over classes and cells, box codes at the cells, score threshold and centre range, circle NMS
   per task (greedy by score, centre distance < radius), the best ``max_per_sample`` over tasks. Boxes
   ``(x, y, z, l, w, h, yaw)`` in the key-frame ego frame of the records (z = 0 on the road), yaw in [-pi, pi).

The calibration check (:meth:`Runtime.check_rig`) is exact (:func:`udga.deploy.rig.calibration_mismatch`):
cameras by name, the network-input intrinsics and ``cam2ego`` to 1e-6 relative, and the stored image size and
distortion equal to the export's. A :class:`RigMismatchError` names the camera and the difference.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import cv2
import numpy as np

from udga.deploy.rig import EXACT, calibration_from_dict, calibration_mismatch

__all__ = ["FORMAT", "META_FORMAT", "META_RIG", "META_CONFIG", "META_OUTPUTS", "META_SOURCE", "META_PREPROCESS",
           "META_DECODE", "RigMismatchError", "CameraRecipe", "Runtime", "preprocess_camera", "decode_maps",
           "circle_nms", "import_onnxruntime"]

FORMAT = "udga-onnx-v2"
META_FORMAT, META_RIG, META_CONFIG = "udga.format", "udga.rig_fingerprint", "udga.config"
META_OUTPUTS, META_SOURCE = "udga.outputs", "udga.source"
META_PREPROCESS, META_DECODE = "udga.preprocess", "udga.decode"
_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}
_INTERPOLATION = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR}

Image = Union[str, os.PathLike, np.ndarray]  # a file, or an already decoded BGR uint8 [h, w, 3] image


class RigMismatchError(ValueError):
    """A calibration other than the one an exported graph was built for."""


def import_onnxruntime() -> Any:
    """The ``onnxruntime`` module, or an ImportError that names the extra to install."""
    try:
        import onnxruntime
    except ImportError:
        raise ImportError("ONNX Runtime is not installed: pip install onnxruntime (or -e \".[deploy]\")") from None
    return onnxruntime


@dataclass(frozen=True)
class CameraRecipe:
    """How one camera's stored image becomes its network input (the ``udga.preprocess`` entry of the file)."""

    name: str
    width: int  # stored image, pixels
    height: int
    K: np.ndarray  # [3, 3] of the stored image
    distortion: Optional[np.ndarray]  # OpenCV coefficients: [5] radtan5, [8] rational8, [4] fisheye4; None: pinhole
    resize: tuple[int, int]  # (width, height) after cv2.resize
    interpolation: str  # "area" or "linear"
    warp: np.ndarray  # [2, 3] resized image -> network input (cv2.warpAffine, bilinear, zeros outside)
    reduce: int = 1  # JPEG decode at 1/reduce (data.reduced_decode)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "CameraRecipe":
        dist = d.get("distortion")
        return cls(str(d["name"]), int(d["width"]), int(d["height"]), np.asarray(d["K"], np.float64).reshape(3, 3),
                   None if dist is None else np.asarray(dist, np.float64).reshape(-1), (int(d["resize"][0]), int(d["resize"][1])),
                   str(d["interpolation"]), np.asarray(d["warp"], np.float64).reshape(2, 3), int(d.get("reduce", 1)))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "width": self.width, "height": self.height, "K": self.K.tolist(),
                "distortion": None if self.distortion is None else self.distortion.tolist(), "resize": list(self.resize),
                "interpolation": self.interpolation, "warp": self.warp.tolist(), "reduce": self.reduce}


_MAPS: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # undistortion tables, once per camera and process


def _undistort(img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``img`` undistorted keeping ``K`` (the tables of ``udga.data.formats.io.undistort_image``; 4 coefficients:
    the fisheye4 model of ``cv2.fisheye``, 5 or 8: OpenCV's radtan5 / rational8)."""
    if not np.any(dist):
        return img
    key = K.tobytes() + dist.tobytes() + np.asarray(img.shape[:2]).tobytes()
    if key not in _MAPS:
        size = (img.shape[1], img.shape[0])
        _MAPS[key] = (cv2.fisheye.initUndistortRectifyMap(K, dist, np.eye(3), K, size, cv2.CV_16SC2) if dist.size == 4
                      else cv2.initUndistortRectifyMap(K, dist, None, K, size, cv2.CV_16SC2))
    map1, map2 = _MAPS[key]
    return cv2.remap(img, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def _decode(image: Image, cam: CameraRecipe) -> np.ndarray:
    """The stored image of ``cam`` as BGR uint8 (decoded at 1/reduce), its size checked."""
    if isinstance(image, np.ndarray):
        img = image
    else:
        buf = np.fromfile(str(image), dtype=np.uint8) if os.path.isfile(image) else None
        if buf is None:
            raise FileNotFoundError(f"camera {cam.name}: image file not found: {image}")
        img = cv2.imdecode(buf, _REDUCED[cam.reduce]) if buf.size else None
        if img is None:
            raise ValueError(f"camera {cam.name}: corrupt or unreadable image: {image}")
    want = (cam.height // cam.reduce, cam.width // cam.reduce)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or tuple(img.shape[:2]) != want:
        raise ValueError(f"camera {cam.name}: image {image if not isinstance(image, np.ndarray) else ''} is "
                         f"{img.shape[1] if img.ndim > 1 else '?'}x{img.shape[0]} {img.dtype}; the export's rig has "
                         f"{cam.width}x{cam.height} (WxH) BGR uint8")
    return img


def preprocess_camera(image: Image, cam: CameraRecipe, input_size: Sequence[int]) -> np.ndarray:
    """One camera's stored image (a path or a BGR uint8 array) -> its network input, RGB uint8 ``[H, W, 3]``."""
    img = _decode(image, cam)
    if cam.distortion is not None:
        img = _undistort(img, cam.K, cam.distortion)
    resized = cv2.resize(img, cam.resize, interpolation=_INTERPOLATION[cam.interpolation])
    oh, ow = int(input_size[0]), int(input_size[1])
    warped = cv2.warpAffine(resized, cam.warp, (ow, oh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.cvtColor(warped, cv2.COLOR_BGR2RGB)


def circle_nms(centres: np.ndarray, scores: np.ndarray, radius: float) -> np.ndarray:
    """Greedy NMS by BEV centre distance (metres): indices, by descending score, of the kept boxes (a box is
    dropped when a kept box of a higher score has its centre closer than ``radius``). ``centres`` [M, 2]."""
    order = np.argsort(-scores, kind="stable")
    if radius <= 0 or order.size == 0:
        return order
    c = centres[order].astype(np.float32)
    dx, dy = c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1]
    close = np.sqrt(dx * dx + dy * dy) < radius  # [M, M], as torch.cdist < radius
    keep = np.ones(len(order), dtype=bool)
    for i in range(len(order)):
        if keep[i]:
            keep[i + 1:] &= ~close[i, i + 1:]
    return order[keep]


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return (1.0 / (1.0 + np.exp(-x.astype(np.float32)))).astype(np.float32)


def _decode_task(maps: Mapping[str, np.ndarray], classes: Sequence[int], d: Mapping[str, Any],
                 radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One task's maps ``{heatmap [K, Y, X], reg, height, dim, rot [c, Y, X]}`` -> (boxes [M, 7], scores, labels)."""
    heat = _sigmoid(maps["heatmap"])
    K, Y, X = heat.shape
    flat = heat.reshape(-1)
    k = min(int(d["top_k"]), flat.size)
    idx = np.argsort(-flat, kind="stable")[:k]
    scores = flat[idx]
    chan, pos = idx // (Y * X), idx % (Y * X)
    iy, ix = pos // X, pos % X
    get = {n: maps[n].astype(np.float32).reshape(maps[n].shape[0], -1)[:, pos].T for n in d["heads"]}  # [k, c]
    res, rng = np.float32(d["res"]), np.float32(d["bev_range"])
    x = (ix.astype(np.float32) + get["reg"][:, 0]) * res - rng
    y = (iy.astype(np.float32) + get["reg"][:, 1]) * res - rng
    yaw = np.arctan2(get["rot"][:, 0], get["rot"][:, 1])
    if d.get("yaw_frame", "ego") == "view":
        az = np.arctan2(-rng + (iy.astype(np.float32) + 0.5) * res, -rng + (ix.astype(np.float32) + 0.5) * res)
        yaw = np.remainder(yaw + az + np.float32(math.pi), np.float32(2 * math.pi)) - np.float32(math.pi)
    boxes = np.concatenate([x[:, None], y[:, None], get["height"], np.exp(get["dim"]), yaw[:, None]], -1).astype(np.float32)
    lo, hi = np.asarray(d["post_center_range"][:3], np.float32), np.asarray(d["post_center_range"][3:], np.float32)
    keep = (scores >= d["score_threshold"]) & (boxes[:, :3] >= lo).all(-1) & (boxes[:, :3] <= hi).all(-1)
    boxes, scores, chan = boxes[keep], scores[keep], chan[keep]
    kept = circle_nms(boxes[:, :2], scores, radius)
    return boxes[kept], scores[kept], np.asarray(list(classes), np.int64)[chan[kept]]


def decode_maps(tasks: Sequence[Mapping[str, np.ndarray]], decode: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The head maps of one frame (per task ``{heatmap [K, Y, X], ...}``, batch dimension dropped) -> ``{boxes
    [M, 7] float32, scores [M], labels [M] int64}`` in the key-frame ego frame (module docstring, step 3)."""
    parts = [_decode_task(m, decode["tasks"][t], decode, float(decode["nms_radius"][t])) for t, m in enumerate(tasks)]
    boxes = np.concatenate([p[0] for p in parts]).reshape(-1, 7)
    scores, labels = np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts])
    order = np.argsort(-scores, kind="stable")[: int(decode["max_per_sample"])]
    boxes, scores, labels = boxes[order], scores[order], labels[order]
    boxes[:, 6] = (boxes[:, 6].astype(np.float64) + math.pi) % (2 * math.pi) - math.pi  # [-pi, pi), as undo_bev_aug
    return {"boxes": boxes, "scores": scores, "labels": labels}


class Runtime:
    """An exported detector file in ONNX Runtime, with the evaluation's preprocessing and the head's decoding.

    Args:
        path: the ``.onnx`` file of ``tools/export.py`` (``udga-onnx-v2``).
        threads: ONNX Runtime's intra-op threads (None: its default).
        providers: execution providers (default ``["CPUExecutionProvider"]``).
    """

    def __init__(self, path: Union[str, os.PathLike], threads: Optional[int] = None,
                 providers: Optional[list[str]] = None) -> None:
        ort = import_onnxruntime()
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"ONNX file not found: {self.path}")
        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
        self.session = ort.InferenceSession(str(self.path), options, providers=providers or ["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get(META_FORMAT) != FORMAT:
            raise ValueError(f"{self.path} is not a udga export of format {FORMAT} (metadata {META_FORMAT} = "
                             f"{meta.get(META_FORMAT)!r}): export it again with tools/export.py")
        self.calibration, self.input_size = calibration_from_dict(json.loads(meta[META_RIG]))
        self.cameras = [CameraRecipe.from_dict(c) for c in json.loads(meta[META_PREPROCESS])["cameras"]]
        self.decode_args: dict[str, Any] = json.loads(meta[META_DECODE])
        self.classes: list[str] = list(self.decode_args["classes"])
        self.outputs: list[str] = json.loads(meta[META_OUTPUTS])
        self.source: dict[str, Any] = json.loads(meta.get(META_SOURCE, "{}"))
        self.input_name = self.session.get_inputs()[0].name
        self.names = tuple(c.name for c in self.cameras)

    def check_rig(self, names: Sequence[str], K: np.ndarray, cam2ego: np.ndarray, sizes: Sequence[tuple[int, int]],
                  distortions: Sequence[Optional[np.ndarray]], where: str = "the rig") -> None:
        """Refuse a rig other than the file's (:class:`RigMismatchError`, naming the camera and the difference).

        Args:
            names: the N cameras; K [N, 3, 3] of the stored images; cam2ego [N, 4, 4] (key-frame ego frame, z = 0 on
            the road); sizes: (width, height) per camera; distortions: OpenCV (k1, k2, p1, p2, k3) or None each.
        """
        mine = {c.name: c for c in self.cameras}
        if sorted(names) != sorted(mine):
            raise RigMismatchError(f"{self.path} was built for the cameras {', '.join(self.names)}; {where} has "
                                   f"{', '.join(names)}")
        for n, name in enumerate(names):
            cam = mine[name]
            dist = np.zeros(5) if distortions[n] is None else np.asarray(distortions[n], np.float64).reshape(-1)
            ref = np.zeros(5) if cam.distortion is None else cam.distortion
            if tuple(sizes[n]) != (cam.width, cam.height) or dist.shape != ref.shape or np.any(
                    np.abs(dist - ref) > EXACT * np.maximum(1.0, np.abs(ref))):
                raise RigMismatchError(f"{self.path} was built for another camera {name} than {where}'s: stored image "
                                       f"{tuple(sizes[n])} (the export's {(cam.width, cam.height)}), distortion "
                                       f"{np.round(dist, 6).tolist()} (the export's {np.round(ref, 6).tolist()})")
        query_K = np.stack([self._network_K(mine[name]) @ np.asarray(K[n], np.float64) for n, name in enumerate(names)])
        problem = calibration_mismatch((tuple(names), query_K, np.asarray(cam2ego, np.float64)), self.calibration)
        if problem is not None:
            raise RigMismatchError(f"{self.path} was built for another calibration than {where}'s: {problem}; export it "
                                   f"for this rig: tools/export.py --root <its rig log>")

    @staticmethod
    def _network_K(cam: CameraRecipe) -> np.ndarray:
        """[3, 3] stored pixels -> network-input pixels of the recipe (the decode reduction, resize and warp)."""
        sw, sh = cam.resize[0] / cam.width, cam.resize[1] / cam.height  # cv2.resize's half-pixel convention
        resize = np.array([[sw, 0, 0.5 * sw - 0.5], [0, sh, 0.5 * sh - 0.5], [0, 0, 1.0]])
        return np.vstack([cam.warp, [0.0, 0.0, 1.0]]) @ resize

    def preprocess(self, images: Mapping[str, Image]) -> np.ndarray:
        """``images`` camera name -> a path or a BGR uint8 array -> the graph's input uint8 ``[1, N, H, W, 3]`` RGB,
        the cameras in the file's order."""
        missing = [c.name for c in self.cameras if c.name not in images]
        if missing:
            raise ValueError(f"no image for camera(s) {', '.join(missing)} (the export's rig: {', '.join(self.names)})")
        return np.stack([preprocess_camera(images[c.name], c, self.input_size) for c in self.cameras])[None]

    def network(self, imgs: np.ndarray) -> list[dict[str, np.ndarray]]:
        """The graph on ``imgs`` uint8 [1, N, H, W, 3]: per task ``{heatmap, reg, ...}`` [c, Y, X] float32."""
        values = self.session.run(self.outputs, {self.input_name: imgs})
        tasks: list[dict[str, np.ndarray]] = []
        for name, value in zip(self.outputs, values):
            t, key = name.split(".", 1)
            t = int(t[len("task"):])
            while len(tasks) <= t:
                tasks.append({})
            tasks[t][key] = value[0]
        return tasks

    def decode(self, tasks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """:func:`decode_maps` with the file's decoding settings."""
        return decode_maps(tasks, self.decode_args)

    def predict(self, images: Mapping[str, Image]) -> dict[str, np.ndarray]:
        """One frame: :meth:`preprocess`, :meth:`network` and :meth:`decode` -> ``{boxes [M, 7], scores, labels}``."""
        return self.decode(self.network(self.preprocess(images)))
