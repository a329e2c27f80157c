"""Batch geometry -> the views of L_ov / L_p (current cameras, then optional previous-frame ones)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import torch
from torch import Tensor

from udga.losses.warp import augmented_extrinsics, augmented_intrinsics, sanitize_depth

__all__ = ["Views", "build_views"]


@dataclass
class Views:
    """V views (N current cameras, then N previous-frame ones when temporal), shared by the terms.

    K [B, V, 3, 3] augmented intrinsics (input pixels); A [B, V, 4, 4] camera -> augmented
    current ego; view_ok [B, V] bool (sample counts, previous frame valid); depth / valid
    [B, Vd, h, w] sanitised depth and validity of the first Vd views (Vd = N, or V with
    previous depth); probs [B, Vd, D, h, w] or None: the depth bins' probabilities (the distribution form), or
    their raw logits (the logits form, ``raw_logits``); images [B, V, 3, H, W] in [0, 1] or None;
    image_valid [B, V, H, W] bool (input pixels that show the image, not crop / rotation padding) or None;
    moving [B, Vd, h, w] bool (cells on an object that moved between the key frames, batch["moving"]) or None;
    depth_scale [B, Vd] k of focal depth normalisation (a bin holding n is n / k metres) or None (bins in metres).
    """

    K: Tensor
    A: Tensor
    view_ok: Tensor
    depth: Tensor
    valid: Tensor
    probs: Optional[Tensor]
    images: Optional[Tensor]
    num_cameras: int
    input_hw: tuple[int, int]
    stride: float
    nonfinite: Tensor
    image_valid: Optional[Tensor] = None
    moving: Optional[Tensor] = None
    depth_scale: Optional[Tensor] = None

    @property
    def num_views(self) -> int:
        return self.K.shape[1]

    @property
    def num_depth_views(self) -> int:
        return self.depth.shape[1]


def _expect(name: str, t: Optional[Tensor], shape: tuple) -> None:
    """Shape check; ``None`` entries of ``shape`` match anything."""
    if t is None:
        raise ValueError(f"missing '{name}' (expected shape {list(shape)})")
    if t.dim() != len(shape) or any(s is not None and s != d for s, d in zip(shape, t.shape)):
        raise ValueError(f"'{name}' has shape {list(t.shape)}, expected {['*' if s is None else s for s in shape]}")


def _probs(logits: Tensor, valid: Tensor, raw: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """Softmax over bins of [B, N, D, h, w] logits (``raw``: the logits themselves) with non-finite cells
    masked; (probs, valid, count)."""
    finite = torch.isfinite(logits)
    cell_ok = finite.all(2)  # [B, N, h, w]
    safe = torch.where(cell_ok[:, :, None], logits, torch.zeros_like(logits)).float()
    return (safe if raw else safe.softmax(2)), valid & cell_ok, (~finite).sum()


def _check_images(name: str, images: Tensor, shape: tuple) -> None:
    _expect(name, images, shape)
    lo, hi = float(images.min()), float(images.max())
    if lo < -0.01 or hi > 1.01:
        raise ValueError(f"'{name}' must be RGB in [0, 1] (de-normalised), got values in [{lo:.3g}, {hi:.3g}]")


def _stride(depth_hw: tuple[int, int], input_hw: tuple[int, int]) -> float:
    (h, w), (H, W) = depth_hw, input_hw
    if H % h or W % w or H // h != W // w:
        raise ValueError(f"depth map {h}x{w} is not the input {H}x{W} at one integer stride")
    return float(H // h)


def build_views(
    depth: Tensor, intrinsics: Tensor, cam2ego: Tensor, img_aug: Tensor, bev_aug: Tensor, images: Optional[Tensor],
    depth_logits: Optional[Tensor], prev: Optional[dict[str, Any]], labelled: Optional[Tensor],
    input_hw: Optional[tuple[int, int]], ss_on_unlabelled: bool, need_probs: bool, image_valid: Optional[Tensor] = None,
    moving: Optional[Tensor] = None, raw_logits: bool = False, depth_scale: Optional[Tensor] = None,
) -> Views:
    """Validate the inputs (errors name the key) and assemble the views; see DGLosses.__call__."""
    B, N, h, w = depth.shape
    for name, t, shape in (("intrinsics", intrinsics, (B, N, 3, 3)), ("cam2ego", cam2ego, (B, N, 4, 4)),
                           ("img_aug", img_aug, (B, N, 3, 3)), ("bev_aug", bev_aug, (B, 4, 4))):
        _expect(name, t, shape)
    if images is not None:
        _check_images("images", images, (B, N, 3, None, None))
        input_hw = (int(images.shape[-2]), int(images.shape[-1]))
    if input_hw is None:
        raise ValueError("the network input size is unknown: pass 'images' or 'input_hw'")
    stride = _stride((h, w), tuple(input_hw))
    d, valid, nonfinite = sanitize_depth(depth.float())
    K, A = augmented_intrinsics(intrinsics, img_aug), augmented_extrinsics(cam2ego, bev_aug)
    ok = torch.ones(B, N, dtype=torch.bool, device=depth.device)
    if labelled is not None and not ss_on_unlabelled:
        ok = ok & labelled.to(device=depth.device, dtype=torch.bool)[:, None]
    probs = None
    if need_probs:
        _expect("depth_logits", depth_logits, (B, N, None, h, w))
        probs, valid, bad = _probs(depth_logits, valid, raw_logits)
        nonfinite = nonfinite + bad
    if image_valid is not None:
        _expect("image_valid", image_valid, (B, N, *input_hw))
        image_valid = image_valid.to(torch.bool)
    if moving is not None:
        _expect("moving", moving, (B, N, h, w))
        moving = moving.to(device=depth.device, dtype=torch.bool)
    if depth_scale is not None:
        _expect("depth_scale", depth_scale, (B, N))
        depth_scale = depth_scale.float()
    views = Views(K, A, ok, d, valid, probs, images.float() if images is not None else None, N, tuple(input_hw), stride, nonfinite,
                  image_valid, moving, depth_scale)
    return _add_prev(views, prev, bev_aug, need_probs, raw_logits) if prev is not None else views


def _add_prev(v: Views, prev: dict[str, Any], bev_aug: Tensor, need_probs: bool, raw_logits: bool = False) -> Views:
    """Append the previous key frame's N cameras as views N..2N-1.

    Their depth (views with depth: 2N) is used when ``prev['depth']`` is given; the forms that read
    logits then need ``prev['depth_logits']`` too (an error without them). Without ``prev['depth']``
    the temporal pairs serve L_p only (``DGLosses`` refuses that while L_ov is on).
    """
    B, N, h, w = v.depth.shape
    for key, shape in (("intrinsics", (B, N, 3, 3)), ("cam2ego", (B, N, 4, 4)), ("img_aug", (B, N, 3, 3)), ("cur_from_prev", (B, 4, 4))):
        _expect(f"prev.{key}", prev.get(key), shape)
    K_p = augmented_intrinsics(prev["intrinsics"], prev["img_aug"])
    A_p = augmented_extrinsics(prev["cam2ego"], bev_aug, prev["cur_from_prev"])
    ok_p = v.view_ok
    if prev.get("valid") is not None:
        ok_p = ok_p & prev["valid"].to(device=ok_p.device, dtype=torch.bool)[:, None]
    images = v.images
    if images is not None:
        if prev.get("images") is None:
            raise ValueError("temporal pairs are on (loss.pairs.temporal) but 'prev' has no 'images' (de-normalised, [0, 1])")
        _check_images("prev.images", prev["images"], tuple(images.shape))
        images = torch.cat([images, prev["images"].float()], 1)
    image_valid = v.image_valid
    if image_valid is not None:
        if prev.get("image_valid") is None:
            raise ValueError("'image_valid' is given for the current frame but 'prev' has none (batch['prev']['img_valid'])")
        _expect("prev.image_valid", prev["image_valid"], tuple(image_valid.shape))
        image_valid = torch.cat([image_valid, prev["image_valid"].to(torch.bool)], 1)
    depth, valid, probs, nonfinite, moving, scale = v.depth, v.valid, v.probs, v.nonfinite, v.moving, v.depth_scale
    if prev.get("depth") is not None and need_probs and prev.get("depth_logits") is None:
        raise ValueError("the L_ov form needs the previous frame's depth logits ('prev.depth_logits', the model's "
                         "preds['prev_depth_logits']) for its temporal pairs, but only 'prev.depth' was given")
    # previous-frame depth joins the views (with its logits for the forms that read them): temporal L_ov pairs
    if prev.get("depth") is not None:
        _expect("prev.depth", prev["depth"], (B, N, h, w))
        d_p, val_p, bad = sanitize_depth(prev["depth"].float())
        nonfinite = nonfinite + bad
        if need_probs:
            _expect("prev.depth_logits", prev["depth_logits"], tuple(probs.shape))
            p_p, val_p, bad = _probs(prev["depth_logits"], val_p, raw_logits)
            probs, nonfinite = torch.cat([probs, p_p], 1), nonfinite + bad
        depth, valid = torch.cat([depth, d_p], 1), torch.cat([valid, val_p], 1)
        if moving is not None:
            if prev.get("moving") is None:
                raise ValueError("'moving' is given for the current frame but 'prev' has none (batch['prev']['moving'])")
            _expect("prev.moving", prev["moving"], (B, N, h, w))
            moving = torch.cat([moving, prev["moving"].to(device=moving.device, dtype=torch.bool)], 1)
        if scale is not None:
            if prev.get("depth_scale") is None:
                raise ValueError("'depth_scale' is given for the current frame but 'prev' has none (preds['prev_depth_scale'])")
            _expect("prev.depth_scale", prev["depth_scale"], (B, N))
            scale = torch.cat([scale, prev["depth_scale"].float()], 1)
    return Views(torch.cat([v.K, K_p], 1), torch.cat([v.A, A_p], 1), torch.cat([v.view_ok, ok_p], 1), depth, valid,
                 probs, images, N, v.input_hw, v.stride, nonfinite, image_valid, moving, scale)
