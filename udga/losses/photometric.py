"""Photometric reprojection loss L_p (Eq. 5), batched over ordered view pairs (i -> j).

At a configurable resolution (a fraction of the network input), the depth of view i is
upsampled (bilinearly, as inverse depth: exact on planes), every pixel p_i is carried to
p*_{i->j} by Eq. 3, image j is sampled there bilinearly and compared with image i:

    pe = alpha * (1 - SSIM(I_i, I_j<p*>)) / 2 + (1 - alpha) * |I_i - I_j<p*>|,   alpha = 0.85,

with a 3x3 SSIM (monodepth2-style: reflection padding, mean pooling, C1 = 0.01^2,
C2 = 0.03^2), both terms averaged over the RGB channels. Pixels whose depth is invalid,
that land behind j or outside image j, that lie on the crop / rotation padding of i or land
on that of j (or, optionally, that L_ov's occlusion test rejects) are masked. Images are
expected in [0, 1]. ``identity_residuals`` is the same error without the warp (pixel p of i
against pixel p of j): monodepth2's auto-mask keeps a pixel only where warping explains it
better than not moving at all.
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from udga.losses.warp import cell_centres, inside, reproject, sample_at

__all__ = ["SSIM_C1", "SSIM_C2", "PE_CHUNK_ELEMENTS", "ssim_dissimilarity", "resize_images", "resize_masks", "upsample_depth",
           "photometric_error", "photometric_error_reference",
           "photometric_residuals", "identity_residuals", "pair_identity_residuals", "auto_mask"]

SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
PE_CHUNK_ELEMENTS = 1 << 19  # photometric_error's chunk (fp32: 2 MiB per map, the L2 of one core of the benchmark's machine)


def _box3(z: Tensor) -> Tensor:
    """Mean over 3x3 windows of a padded map [..., H+2, W+2] -> [..., H, W] (separable sums)."""
    z = z[..., :-2] + z[..., 1:-1] + z[..., 2:]
    return (z[..., :-2, :] + z[..., 1:-1, :] + z[..., 2:, :]) / 9.0


def ssim_dissimilarity(x: Tensor, y: Tensor) -> Tensor:
    """(1 - SSIM) / 2 in [0, 1] per pixel and channel, 3x3 windows; x, y [..., C, H, W]."""
    shape = x.shape
    x = F.pad(x.reshape(-1, *shape[-3:]), (1, 1, 1, 1), mode="reflect")  # [n, C, H+2, W+2]
    y = F.pad(y.reshape(-1, *shape[-3:]), (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = _box3(x), _box3(y)
    sigma_x = _box3(x * x) - mu_x**2
    sigma_y = _box3(y * y) - mu_y**2
    sigma_xy = _box3(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sigma_xy + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return ((1 - num / den) / 2).clamp(0, 1).reshape(shape)


def resize_images(images: Tensor, out_hw: tuple[int, int]) -> Tensor:
    """Images [B, V, 3, H, W] -> [B, V, 3, h', w'] (bilinear, antialiased when shrinking; centres aligned)."""
    B, V, C, H, W = images.shape
    if (H, W) == tuple(out_hw):
        return images.float()
    shrink = out_hw[0] < H or out_hw[1] < W
    flat = F.interpolate(images.reshape(B * V, C, H, W).float(), size=out_hw, mode="bilinear", align_corners=False, antialias=shrink)
    return flat.reshape(B, V, C, *out_hw)


def resize_masks(masks: Tensor, out_hw: tuple[int, int]) -> Tensor:
    """Masks [B, V, H, W] -> [B, V, h', w'] bool: a pixel is valid when all of its (area-)footprint is."""
    B, V, H, W = masks.shape
    if (H, W) == tuple(out_hw):
        return masks.to(torch.bool)
    mode = "area" if out_hw[0] <= H and out_hw[1] <= W else "bilinear"
    kw = {} if mode == "area" else {"align_corners": False}
    frac = F.interpolate(masks.reshape(B * V, 1, H, W).float(), size=out_hw, mode=mode, **kw)
    return (frac > 1 - 1e-4).reshape(B, V, *out_hw)


def photometric_error(x: Tensor, y: Tensor, alpha: float, chunk_elements: int = PE_CHUNK_ELEMENTS) -> Tensor:
    """alpha (1 - SSIM) / 2 + (1 - alpha) L1, averaged over channels: [..., 3, h, w] x2 -> [..., h, w].

    The images (the leading dims flattened) go through :func:`photometric_error_reference` in chunks of about
    ``chunk_elements`` elements, so that its two dozen elementwise passes stay in the cache: every output pixel
    and every gradient is the same to the bit as one pass (the arithmetic is per pixel), only faster
    (1.3-1.6x forward + backward on the synthetic DG step's 48 pair maps of 3 x 64 x 160, docs/benchmarks.md).
    """
    per = x.shape[-3] * x.shape[-2] * x.shape[-1]
    n = x.numel() // max(per, 1)
    step = max(1, chunk_elements // max(per, 1))
    if x.shape != y.shape or n <= step:
        return photometric_error_reference(x, y, alpha)
    xs, ys = x.reshape(n, *x.shape[-3:]), y.reshape(n, *y.shape[-3:])
    out = torch.cat([photometric_error_reference(xs[i:i + step], ys[i:i + step], alpha) for i in range(0, n, step)])
    return out.reshape(*x.shape[:-3], *x.shape[-2:])


def photometric_error_reference(x: Tensor, y: Tensor, alpha: float) -> Tensor:
    """:func:`photometric_error` in one pass over all images (the reference it is tested against)."""
    return alpha * ssim_dissimilarity(x, y).mean(-3) + (1 - alpha) * (x - y).abs().mean(-3)


def identity_residuals(img_src: Tensor, img_dst: Tensor, alpha: float = 0.85) -> Tensor:
    """The error [B, P, M] of pixel p of i against pixel p of j, unwarped (monodepth2's identity reprojection)."""
    B, P = img_src.shape[:2]
    return photometric_error(img_src.float(), img_dst.float(), alpha).reshape(B, P, -1)


def pair_identity_residuals(images: Tensor, src: Sequence[int], dst: Sequence[int], alpha: float = 0.85) -> Tensor:
    """``identity_residuals(images[:, src], images[:, dst])`` [B, P, M], computed once per unordered pair.

    The unwarped error is symmetric bit for bit (SSIM's and L1's arithmetic is commutative), so the
    ordered pairs i -> j and j -> i share one evaluation: half the work for the symmetric pair sets of L_p.
    ``images`` [B, V, 3, h, w]; ``src``, ``dst``: view indices of the P ordered pairs.
    """
    if len(src) != len(dst):
        raise ValueError(f"src and dst must pair up, got {len(src)} and {len(dst)} views")
    keys = sorted({(min(a, b), max(a, b)) for a, b in zip(src, dst)})
    slot = {k: n for n, k in enumerate(keys)}
    dev = images.device
    first = torch.tensor([k[0] for k in keys], device=dev)
    second = torch.tensor([k[1] for k in keys], device=dev)
    unique = identity_residuals(images[:, first], images[:, second], alpha)  # [B, U, M]
    pick = torch.tensor([slot[(min(a, b), max(a, b))] for a, b in zip(src, dst)], device=dev)
    return unique[:, pick]


def auto_mask(warped: Tensor, warped_ok: Tensor, identity: Tensor, identity_ok: Tensor) -> Tensor:
    """monodepth2's auto-mask (all [B, U, M]): keep a valid pixel only where its warped error is strictly
    below its unwarped one. A static scene (no motion) or a surface moving with the camera explains the
    pixel without any warp, so it is dropped; a static surface seen with parallax is kept."""
    return warped_ok & ~(identity_ok & (identity <= warped))


def upsample_depth(depth: Tensor, valid: Tensor, out_hw: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """Depth [B, P, h, w] (sanitised) and valid mask -> the same at ``out_hw``.

    Depth cells and output pixels are aligned by their centres (the stride convention of
    docs/ARCHITECTURE.md is the ``align_corners=False`` convention). Inverse depth is
    interpolated; an output pixel is valid when every cell it mixes is valid.
    """
    B, P, h, w = depth.shape
    inv = F.interpolate((1.0 / depth).reshape(B * P, 1, h, w), size=out_hw, mode="bilinear", align_corners=False)
    ok = F.interpolate(valid.float().reshape(B * P, 1, h, w), size=out_hw, mode="bilinear", align_corners=False)
    return (1.0 / inv.clamp(min=1e-6)).reshape(B, P, *out_hw), (ok > 1 - 1e-4).reshape(B, P, *out_hw)


def photometric_residuals(
    depth_src: Tensor, valid_src: Tensor, img_src: Tensor, img_dst: Tensor, K_src: Tensor, K_dst: Tensor,
    T: Tensor, pair_valid: Tensor, alpha: float = 0.85, occlusion: Optional[tuple[Tensor, Tensor, float]] = None,
    image_valid: Optional[tuple[Tensor, Tensor]] = None,
) -> tuple[Tensor, Tensor]:
    """Per-pixel photometric error [B, P, M] (M = h'*w') of pairs i -> j and its mask.

    Args:
        depth_src, valid_src: [B, P, h', w'] depth of i at the loss resolution (sanitised) and validity.
        img_src, img_dst: [B, P, 3, h', w'] images of i and j in [0, 1].
        K_src, K_dst: [B, P, 3, 3] intrinsics onto the loss-resolution pixels.
        T: [B, P, 4, 4] camera i -> camera j; pair_valid: [B, P] bool.
        occlusion: optional (depth_dst [B, P, h', w'] sanitised, valid_dst, tolerance) to also
            drop pixels occluded in j (see udga.losses.overlap).
        image_valid: optional (valid_src, valid_dst) [B, P, h', w'] bool: pixels of i and j that show
            the image (not crop / rotation padding); a pixel must be valid in i and land on valid pixels of j.
    """
    B, P, C, h, w = img_src.shape
    uv = cell_centres(h, w, 1.0, img_src.device)  # [M, 2]
    uv_j, z, _ = reproject(uv, depth_src.reshape(B, P, h * w), K_src, K_dst, T)
    warped = sample_at(img_dst, uv_j)  # [B, P, 3, M]
    warped = warped.reshape(B, P, C, h, w)
    pe = photometric_error(img_src.float(), warped, alpha).reshape(B, P, h * w)
    with torch.no_grad():
        mask = valid_src.reshape(B, P, h * w) & pair_valid[..., None] & (z > 1e-3) & inside(uv_j, (h, w))
        if occlusion is not None:
            depth_dst, valid_dst, tol = occlusion
            inv_dst = sample_at((1.0 / depth_dst)[:, :, None], uv_j)[:, :, 0]
            dst_ok = sample_at(valid_dst.float()[:, :, None], uv_j)[:, :, 0] > 1 - 1e-4
            mask &= dst_ok & (1.0 / inv_dst.clamp(min=1e-6) >= (1 - tol) * z)
        if image_valid is not None:
            src_ok, dst_img_ok = image_valid
            mask &= src_ok.reshape(B, P, h * w) & (sample_at(dst_img_ok.float()[:, :, None], uv_j)[:, :, 0] > 1 - 1e-4)
    return torch.where(mask, pe, torch.zeros_like(pe)), mask
