"""Lens models of rig.yaml (distortion_model radtan5, rational8, fisheye4): known 3-D points seen through each lens
and undistorted on load land within 0.5 px of their pinhole projection; rig.yaml names the model and its
coefficient count; the torch-free runtime undistorts the same way."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from udga.data.formats.io import undistort_image
from udga.data.formats.rig_log import RigLogError, read_rig
from udga.deploy.runtime import _undistort

K = np.array([[200.0, 0.0, 161.0], [0.0, 205.0, 119.5], [0.0, 0.0, 1.0]])
W, H = 320, 240
LENSES = {"radtan5": np.array([-0.22, 0.05, 0.001, -0.0015, -0.004]),
          "rational8": np.array([0.15, -0.04, 0.001, 0.0005, 0.0, 0.35, -0.03, 0.002]),
          "fisheye4": np.array([0.06, -0.012, 0.003, -0.0005])}


def _points() -> np.ndarray:
    """[P, 3] camera-frame points whose pinhole projections are a grid 32 px apart inside the image."""
    u, v = np.meshgrid(np.arange(32.0, W - 31, 32.0), np.arange(28.0, H - 27, 32.0))
    z = 2.0 + 0.1 * (u + v) / 32.0  # varied depths: only the rays matter
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], -1).reshape(-1, 3)


def _distorted(points: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """[P, 2] pixels of ``points`` through the lens (OpenCV's projection of the model)."""
    zero = np.zeros(3)
    if dist.size == 4:
        uv, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), zero, zero, K, dist)
    else:
        uv, _ = cv2.projectPoints(points, zero, zero, K, dist)
    return uv.reshape(-1, 2)


def _blobs(centres: np.ndarray, sigma: float = 1.3) -> np.ndarray:
    """A uint8 BGR image [H, W, 3] with a Gaussian spot at each centre."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    img = np.zeros((H, W))
    for x, y in centres:
        img += np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma * sigma))
    return np.repeat(np.clip(255.0 * img, 0, 255).round().astype(np.uint8)[..., None], 3, axis=2)


def _centroid(img: np.ndarray, x: float, y: float, r: int = 5) -> np.ndarray:
    x0, y0 = int(round(x)), int(round(y))
    win = img[y0 - r:y0 + r + 1, x0 - r:x0 + r + 1, 0].astype(np.float64)
    yy, xx = np.mgrid[y0 - r:y0 + r + 1, x0 - r:x0 + r + 1]
    return np.array([(win * xx).sum(), (win * yy).sum()]) / win.sum()


@pytest.mark.parametrize("model", sorted(LENSES))
def test_undistorted_points_land_on_their_pinhole_projection(model):
    dist = LENSES[model]
    points = _points()
    pinhole = (points @ K.T)[:, :2] / points[:, 2:]
    seen = _distorted(points, dist)
    assert np.abs(seen - pinhole).max() > 3.0  # the lens moves them by pixels
    inside = (seen[:, 0] > 8) & (seen[:, 0] < W - 9) & (seen[:, 1] > 8) & (seen[:, 1] < H - 9)
    img = _blobs(seen[inside])
    for undistort in (undistort_image, _undistort):  # the dataset's loader and the torch-free runtime
        flat = undistort(img, K, dist)
        err = np.array([np.linalg.norm(_centroid(flat, *p) - p) for p in pinhole[inside]])
        assert inside.sum() >= 40 and err.max() < 0.5, (model, undistort.__name__, err.max())
    assert np.array_equal(undistort_image(img, K, dist), _undistort(img, K, dist))


def _rig(tmp_path, **cam):
    import yaml

    row = {"name": "CAM_A", "width": W, "height": H, "K": K.tolist(), "rotation": np.eye(3).tolist(),
           "translation": [0.0, 0.0, 1.5], **cam}
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump({"cameras": [row]}))
    return str(tmp_path / "rig.yaml")


def test_rig_yaml_names_the_lens_model_and_its_coefficients(tmp_path):
    for model, dist in LENSES.items():
        (cam,) = read_rig(_rig(tmp_path, distortion=dist.tolist(), distortion_model=model)).cameras
        np.testing.assert_array_equal(cam.distortion, dist)
    (cam,) = read_rig(_rig(tmp_path, distortion=LENSES["radtan5"].tolist())).cameras  # the default model
    assert cam.distortion.shape == (5,)
    for cam, message in (({"distortion": [0.1] * 5, "distortion_model": "fisheye4"}, r"expected shape \[4\]"),
                         ({"distortion": [0.1] * 4, "distortion_model": "kannala"}, "unknown lens model 'kannala'"),
                         ({"distortion_model": "rational8"}, "needs its coefficients")):
        with pytest.raises(RigLogError, match=message):
            read_rig(_rig(tmp_path, **cam))


def test_the_converter_writes_the_lens_model_back(tmp_path):
    import json

    from udga.data.formats.rig_log import RigLogReader
    from udga.data.formats.rig_log_write import write_rig_log

    src = tmp_path / "src"
    src.mkdir()
    _rig(src, distortion=LENSES["fisheye4"].tolist(), distortion_model="fisheye4")
    (src / "frames.jsonl").write_text(json.dumps({"frame": "f0", "log": "a", "timestamp": 0, "images": {"CAM_A": "x.png"}}) + "\n")
    write_rig_log({"all": RigLogReader(str(src)).frames()}, str(tmp_path / "out"))
    (cam,) = read_rig(str(tmp_path / "out" / "rig.yaml")).cameras
    np.testing.assert_array_equal(cam.distortion, LENSES["fisheye4"])
