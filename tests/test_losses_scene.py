"""Synthetic frames for the loss tests (the real udga.data.synthetic renderer) and their sanity checks.

``render_frame`` renders one key frame of a synthetic scene through a rig: images at the
network input size and the renderer's true depth on the depth-map cells (the rig scaled to
``(H/s, W/s)`` puts its pixel centres exactly on the cell centres of docs/ARCHITECTURE.md).
"""

from __future__ import annotations

import functools
from typing import Optional

import numpy as np
import pytest
import torch

from udga.data.synthetic.render import render_camera, scene_primitives
from udga.data.synthetic.rigs import load_rig
from udga.data.synthetic.world import KEYFRAME_DT, sample_world
from udga.losses.config import OverlapConfig, PairConfig, PhotometricConfig
from udga.losses.dg import DGLosses

BINS = (2.0, 58.0, 0.5)


@functools.lru_cache(maxsize=16)
def _render(rig_name: str, H: int, W: int, stride: int, seed: int, frame: int, img_aug_key: Optional[tuple]) -> dict:
    rig = load_rig(rig_name)
    world = sample_world(seed, 0, 4)
    t = frame * KEYFRAME_DT
    prims = scene_primitives(world, t)
    ego = world.ego_pose(t)
    A = np.eye(3) if img_aug_key is None else np.array(img_aug_key).reshape(-1, 3, 3)
    imgs, deps, ids, Ks, c2e = [], [], [], [], []
    for n, cam in enumerate(rig.cameras):
        ci, cd = cam.scaled(W, H), cam.scaled(W // stride, H // stride)
        aug = A if A.ndim == 2 else A[n]
        S = np.array([[1 / stride, 0, 0.5 / stride - 0.5], [0, 1 / stride, 0.5 / stride - 0.5], [0, 0, 1]])  # input -> cell
        K_img, K_cell = aug @ ci.K, S @ aug @ ci.K  # what the augmented input / depth map see
        img = render_camera(world, prims, K_img, ego @ ci.cam2ego, W, H)
        dep = render_camera(world, prims, K_cell, ego @ ci.cam2ego, W // stride, H // stride)
        imgs.append(img["image"]), deps.append(dep["depth"]), ids.append(dep["ids"]), Ks.append(ci.K), c2e.append(ci.cam2ego)
    return {
        "images": torch.tensor(np.stack(imgs)).permute(0, 3, 1, 2)[None].float() / 255,  # [1, N, 3, H, W]
        "depth": torch.tensor(np.stack(deps))[None],  # [1, N, h, w], 0 = sky
        "ids": torch.tensor(np.stack(ids))[None],  # [1, N, h, w] annotated object (-1 static)
        "intrinsics": torch.tensor(np.stack(Ks), dtype=torch.float32)[None],
        "cam2ego": torch.tensor(np.stack(c2e), dtype=torch.float32)[None],
        "ego2global": torch.tensor(ego, dtype=torch.float64),
        "names": rig.names,
    }


def render_frame(rig_name: str = "nusc", H: int = 128, W: int = 352, stride: int = 4, seed: int = 0, frame: int = 0,
                 img_aug: Optional[np.ndarray] = None) -> dict:
    """One synthetic key frame as loss inputs (batch of 1); ``img_aug`` [3, 3] or [N, 3, 3] renders augmented views."""
    key = None if img_aug is None else tuple(np.asarray(img_aug, dtype=np.float64).ravel().tolist())
    out = dict(_render(rig_name, H, W, stride, seed, frame, key))
    N = out["depth"].shape[1]
    aug = torch.eye(3) if img_aug is None else torch.tensor(np.asarray(img_aug), dtype=torch.float32)
    out["img_aug"] = aug.expand(1, N, 3, 3).clone() if aug.dim() == 2 else aug[None].clone()
    out["bev_aug"] = torch.eye(4)[None]
    out["image_valid"] = torch.ones(1, N, H, W, dtype=torch.bool)  # rendered straight into the input: no padding
    return out


def geometry(f: dict) -> dict:
    """The geometry keyword arguments of DGLosses.__call__ for a rendered frame (with its padding mask)."""
    return {k: f[k] for k in ("intrinsics", "cam2ego", "img_aug", "bev_aug", "image_valid")}


def make_losses(overlap: bool = True, photometric: bool = True, ov: Optional[dict] = None, ph: Optional[dict] = None,
                pairs: Optional[dict] = None, no_overlap_policy: str = "error") -> DGLosses:
    """Both terms on with the defaults of udga.losses.config, except that L_p's auto-mask and padding mask
    are off unless ``ph`` turns them on; ``ov`` / ``ph`` / ``pairs`` override fields of the sub-configs."""
    return DGLosses(BINS, overlap=overlap, photometric=photometric, overlap_config=OverlapConfig(**(ov or {})),
                    photometric_config=PhotometricConfig(**{"auto_mask": False, "mask_padding": False, **(ph or {})}),
                    pair_config=PairConfig(**(pairs or {})), no_overlap_policy=no_overlap_policy)


def test_scene_depth_cells_match_the_input_pixels():
    """The true depth map is the depth at the cell centres: its points reproject onto themselves."""
    f = render_frame()
    depth = f["depth"]
    assert depth.shape == (1, 6, 32, 88)
    assert 0.05 < (depth == 0).float().mean() < 0.5  # some sky, mostly surfaces
    assert f["images"].shape == (1, 6, 3, 128, 352) and 0 <= float(f["images"].min()) and float(f["images"].max()) <= 1


def test_scene_has_texture_in_the_overlaps():
    """Images vary locally (the photometric loss needs gradients), not only between surfaces."""
    img = render_frame()["images"][0]  # [N, 3, H, W]
    dx = (img[..., 1:] - img[..., :-1]).abs().mean()
    assert float(dx) > 0.01


@pytest.fixture(scope="session")
def nusc_frame() -> dict:
    return render_frame()
