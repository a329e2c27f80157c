"""L_p's masks: monodepth2 auto-masking (static scene, surfaces moving with the camera) and the
crop / rotation padding, and L_p's minimum at the true depth under the training augmentation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from test_losses_scene import make_losses
from udga.data.augment import image_aug_matrix, sample_image_aug, valid_region, warp_image
from udga.data.config import AugmentConfig
from udga.data.synthetic.render import render_camera, scene_primitives
from udga.data.synthetic.rigs import load_rig
from udga.data.synthetic.world import sample_world
from udga.losses.photometric import auto_mask, identity_residuals, photometric_residuals

H, W, F_PX = 24, 32, 30.0  # a small pinhole camera, looking along +z at a wall


def _wall(u: np.ndarray, v: np.ndarray, depth: float, shift_x: float = 0.0) -> np.ndarray:
    """RGB [3, h, w] of a textured wall at ``depth`` metres, camera moved by ``shift_x`` metres along x."""
    x = (u - W / 2 + 0.5) * depth / F_PX + shift_x  # wall coordinates of the pixel rays
    y = (v - H / 2 + 0.5) * depth / F_PX
    tex = 0.5 + 0.2 * np.sin(2.1 * x) * np.cos(1.7 * y) + 0.15 * np.sin(5.3 * x + 1.0)
    return np.stack([tex, 0.8 * tex + 0.1, 1.0 - tex]).astype(np.float32)


def _pair(ego_shift: float, mover: bool):
    """Pixel-level L_p inputs of one temporal pair (current -> previous frame, same camera): a wall at
    10 m seen after the camera moved sideways by ``ego_shift`` m, and optionally a patch (columns 12-19)
    that moves with the camera (identical in both frames)."""
    v, u = np.meshgrid(np.arange(H, dtype=np.float64), np.arange(W, dtype=np.float64), indexing="ij")
    cur, prev = _wall(u, v, 10.0, ego_shift), _wall(u, v, 10.0, 0.0)
    if mover:
        patch = 0.3 + 0.4 * ((u // 2 + v // 2) % 2)  # a checker that rides along with the camera
        for img in (cur, prev):
            img[:, :, 12:20] = patch[None, :, 12:20]
    t = lambda a: torch.tensor(a)[None, None]  # noqa: E731
    K = torch.tensor([[F_PX, 0, W / 2 - 0.5], [0, F_PX, H / 2 - 0.5], [0, 0, 1]], dtype=torch.float32)[None, None]
    T = torch.eye(4)[None, None]
    T[0, 0, 0, 3] = ego_shift  # current camera -> previous camera: a point at x is at x + shift in the previous frame
    depth = torch.full((1, 1, H, W), 10.0)
    res, mask = photometric_residuals(depth, torch.ones(1, 1, H, W, dtype=torch.bool), t(cur), t(prev), K, K, T,
                                      torch.ones(1, 1, dtype=torch.bool))
    ident = identity_residuals(t(cur), t(prev))
    keep = auto_mask(res, mask, ident, torch.ones_like(mask))
    return res.reshape(H, W), ident.reshape(H, W), keep.reshape(H, W), mask.reshape(H, W)


def test_auto_mask_drops_static_and_camera_following_pixels_and_keeps_parallax():
    # a static ego: the warp is the identity, so every pixel is explained without motion and dropped
    res, ident, keep, mask = _pair(0.0, mover=False)
    assert mask.float().mean() > 0.9 and not keep.any()
    # a moving ego: the wall has parallax (kept), the patch that moves with the camera is dropped
    res, ident, keep, mask = _pair(0.5, mover=True)
    wall = mask.clone()
    wall[:, 10:22] = False  # away from the patch and the SSIM windows that touch it
    assert keep[wall].float().mean() > 0.95  # the true depth explains the wall, the unwarped image does not
    assert float(ident[wall].mean()) > 5 * float(res[wall].mean())
    assert not keep[:, 13:19].any()  # the patch looks the same without any warp


def _augmented_frame(input_hw=(64, 160), stride=8, seed=0):
    """The nusc rig through the dataset's training warp (resize, crop, rotation; no flip): images with
    their padding, the padding masks, and the renderer's true depth on the augmented depth cells."""
    rig = load_rig("nusc").scaled(352, 198)
    world = sample_world(3, 0, 2)
    prims = scene_primitives(world, 0.0)
    ego = world.ego_pose(0.0)
    rng = np.random.default_rng(seed)
    cfg = AugmentConfig(resize_range=(0.94, 1.25), rotation=(-5.4, 5.4), flip=False)
    S = np.array([[1 / stride, 0, 0.5 / stride - 0.5], [0, 1 / stride, 0.5 / stride - 0.5], [0, 0, 1]])
    hs, ws = input_hw[0] // stride, input_hw[1] // stride
    imgs, valid, deps, Ks, augs, c2e = [], [], [], [], [], []
    for cam in rig.cameras:
        stored = render_camera(world, prims, cam.K, ego @ cam.cam2ego, cam.width, cam.height)
        p = sample_image_aug(rng, (cam.height, cam.width), input_hw, cfg)
        A = image_aug_matrix((cam.height, cam.width), input_hw, p)
        imgs.append(warp_image(stored["image"], input_hw, p).transpose(2, 0, 1) / 255.0)
        valid.append(valid_region((cam.height, cam.width), input_hw, p))
        deps.append(render_camera(world, prims, S @ A @ cam.K, ego @ cam.cam2ego, ws, hs)["depth"])
        Ks.append(cam.K), augs.append(A), c2e.append(cam.cam2ego)
    f32 = lambda a: torch.tensor(np.stack(a), dtype=torch.float32)[None]  # noqa: E731
    return {"images": f32(imgs), "image_valid": torch.tensor(np.stack(valid))[None], "depth": f32(deps),
            "intrinsics": f32(Ks), "img_aug": f32(augs), "cam2ego": f32(c2e), "bev_aug": torch.eye(4)[None]}


def test_padding_is_masked_and_the_true_depth_minimises_l_p_under_the_training_augmentation():
    f = _augmented_frame()
    assert 0.0 < 1.0 - float(f["image_valid"].float().mean()) < 0.2  # rotation and crop leave some padding
    geo = {k: f[k] for k in ("intrinsics", "cam2ego", "img_aug", "bev_aug")}
    losses = make_losses(overlap=False, ph={"scale": 1.0, "mask_padding": True, "auto_mask": True})
    unmasked = make_losses(overlap=False, ph={"scale": 1.0, "auto_mask": True})
    errs = {}
    for factor in (0.85, 0.92, 1.0, 1.08, 1.15):
        depth = torch.where(f["depth"] > 0, f["depth"] * factor, f["depth"])
        out = losses(depth, **geo, images=f["images"], image_valid=f["image_valid"])
        errs[factor] = float(out["p_raw"])
        assert 0.01 < float(out["p_valid_frac"]) and 0 <= float(out["p_automask_frac"]) < 1
    assert min(errs, key=errs.get) == 1.0, errs
    # the padding mask removes pixels: fewer valid pixels than without it, for the same depth
    a = losses(f["depth"], **geo, images=f["images"], image_valid=f["image_valid"])
    b = unmasked(f["depth"], **geo, images=f["images"])
    assert float(a["p_valid_frac"]) < float(b["p_valid_frac"])
    with pytest.raises(ValueError, match="image_valid"):
        losses(f["depth"], **geo, images=f["images"])


def test_valid_region_matches_the_warped_image():
    """The mask is exactly where a warped all-white image stays white."""
    rng = np.random.default_rng(1)
    p = sample_image_aug(rng, (198, 352), (64, 160), AugmentConfig(rotation=(5.0, 5.4), resize_range=(0.94, 0.95)))
    white = warp_image(np.full((198, 352, 3), 255, np.uint8), (64, 160), p)
    mask = valid_region((198, 352), (64, 160), p)
    assert mask.mean() < 1.0 and math.isclose(float((white[..., 0] == 255)[mask].mean()), 1.0)
    assert (white[..., 0][~mask] < 255).mean() > 0.9  # (a pixel 99.9 % inside still rounds to 255 in uint8)


def test_pair_identity_residuals_equal_the_per_pair_ones_bit_for_bit():
    from udga.losses.photometric import pair_identity_residuals

    g = torch.Generator().manual_seed(0)
    imgs = torch.rand(2, 5, 3, 6, 9, generator=g)
    src, dst = [0, 1, 1, 2, 3, 0, 4], [1, 0, 2, 1, 4, 3, 3]  # symmetric pairs, one-way pairs and a repeated view
    ref = identity_residuals(imgs[:, src], imgs[:, dst])
    assert torch.equal(pair_identity_residuals(imgs, src, dst), ref)
    with pytest.raises(ValueError, match="pair up"):
        pair_identity_residuals(imgs, [0, 1], [1])
