"""Per-pixel geometry of the depth cells, concatenated to the DepthNet's input (``model.depthnet.geometry_maps``).

The depth cue that focal normalisation cannot see is where a cell's ray meets the road: a taller or pitched camera
sees the same road point higher or lower in the image. These maps give the DepthNet that geometry per cell, as
CAM-Convs' coordinate maps and CoIn3D's inverse-focal, ground-depth and Plücker maps do (docs/differences.md):

- ``ground_depth`` (2 channels): the depth (camera z) at which the cell's ray meets the road plane z = 0 of the ego
  frame, in the units of the depth bins (metres, or n = d k under focal normalisation), clipped at the bins' far
  end and divided by it; then a validity channel, 1 for rays below the horizon (0: at or above it, where the first
  channel is 1, the far end);
- ``inverse_focal`` (2): the network input's inverse focal lengths W / fx', H / fy' (unit-free, per camera);
- ``plucker`` (6): the ray's unit direction d and its moment t x d (metres), in the ego frame (the augmented one
  under ``model.depthnet.camera_frame: augmented``): the same for every point of a ray.

Every map is computed from the network-input intrinsics (``img_aug @ K``: after the image augmentation) at the
depth-feature cells' centres, the same input pixels as the lift-splat frustum (:mod:`udga.models.view_transform`).
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch

from udga.geometry import unproject_points
from udga.models.view_transform import input_focal_lengths

__all__ = ["GEOMETRY_MAPS", "geometry_channels", "cell_rays", "geometry_maps"]

GEOMETRY_MAPS = {"ground_depth": 2, "inverse_focal": 2, "plucker": 6}  # map -> channels, in the input's order


def geometry_channels(names: Sequence[str]) -> int:
    """The channels the maps ``names`` add to the DepthNet's input.

    Raises:
        ValueError: an unknown or repeated name.
    """
    unknown = [n for n in names if n not in GEOMETRY_MAPS]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"model.depthnet.geometry_maps: unknown or repeated {list(names)}; "
                         f"allowed: {list(GEOMETRY_MAPS)}, each once")
    return sum(GEOMETRY_MAPS[n] for n in names)


def cell_rays(intrinsics: torch.Tensor, img_aug: torch.Tensor, cam2ego: torch.Tensor, feat_size: tuple[int, int],
              stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The rays through the depth cells' centres (input pixel ``(c s + (s-1)/2, r s + (s-1)/2)``).

    Args:
        intrinsics: [B, N, 3, 3] K of the stored images; img_aug: [B, N, 3, 3] stored -> input pixels.
        cam2ego: [B, N, 4, 4] camera -> ego frame.
        feat_size: (h, w) depth cells; stride: s, input pixels per cell.
    Returns:
        origins [B, N, 3] (camera centres) and directions [B, N, h, w, 3] at unit camera-z depth (a point at depth
        d is ``origin + d * direction``), ego frame, fp32.
    """
    B, N = intrinsics.shape[:2]
    h, w = feat_size
    dev = intrinsics.device
    u = torch.arange(w, dtype=torch.float32, device=dev) * stride + (stride - 1) / 2  # [w] input-pixel x
    v = torch.arange(h, dtype=torch.float32, device=dev) * stride + (stride - 1) / 2  # [h]
    uv1 = torch.stack([u.view(1, w).expand(h, w), v.view(h, 1).expand(h, w), torch.ones(h, w, device=dev)], -1)
    stored = uv1.reshape(1, 1, h * w, 3) @ torch.linalg.inv(img_aug.float()).transpose(-1, -2)  # [B, N, hw, 3]
    stored = stored[..., :2] / stored[..., 2:3]  # stored-image pixels
    cam = unproject_points(intrinsics.float(), stored, torch.ones(B, N, h * w, device=dev))  # [B, N, hw, 3], z = 1
    dirs = cam @ cam2ego.float()[..., :3, :3].transpose(-1, -2)  # [B, N, hw, 3] ego frame
    return cam2ego.float()[..., :3, 3], dirs.view(B, N, h, w, 3)


def _ground_depth(origins: torch.Tensor, dirs: torch.Tensor, far: float,
                  depth_scale: Optional[torch.Tensor]) -> torch.Tensor:
    """[B, N, 2, h, w]: the road plane's depth along each ray over ``far`` (clipped to 1), and below-horizon."""
    dz = dirs[..., 2]  # [B, N, h, w] ego-z change per metre of camera depth
    height = origins[..., 2][..., None, None]  # [B, N, 1, 1] camera height above the road
    below = dz < -1e-6
    depth = height / (-dz).clamp_min(1e-6)  # [B, N, h, w] camera-z metres where the ray meets z = 0
    if depth_scale is not None:
        depth = depth * depth_scale.float()[..., None, None]  # the bins' units: n = d k
    value = torch.where(below & (depth > 0), (depth / far).clamp(max=1.0), torch.ones_like(depth))
    return torch.stack([value, (below & (depth > 0)).float()], 2)


def _inverse_focal(intrinsics: torch.Tensor, img_aug: torch.Tensor, input_size: tuple[int, int],
                   feat_size: tuple[int, int]) -> torch.Tensor:
    """[B, N, 2, h, w]: W / fx', H / fy' of the network input (fx', fy': the column norms of ``(img_aug @ K)``'s
    2 x 2 block, as focal depth normalisation reads them), constant over the cells."""
    f = input_focal_lengths(intrinsics, img_aug)  # [B, N, 2] (fx', fy')
    H, W = input_size
    inv = torch.stack([W / f[..., 0], H / f[..., 1]], -1)  # [B, N, 2]
    return inv[..., None, None].expand(*inv.shape, *feat_size)


def _plucker(origins: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """[B, N, 6, h, w]: unit direction d and moment t x d of each ray."""
    d = dirs / dirs.norm(dim=-1, keepdim=True)  # [B, N, h, w, 3]
    m = torch.cross(origins[..., None, None, :].expand_as(d), d, dim=-1)  # [B, N, h, w, 3]
    return torch.cat([d, m], -1).permute(0, 1, 4, 2, 3)


def geometry_maps(names: Sequence[str], intrinsics: torch.Tensor, img_aug: torch.Tensor, cam2ego: torch.Tensor,
                  input_size: tuple[int, int], feat_size: tuple[int, int], far: float,
                  depth_scale: Optional[torch.Tensor] = None, ray_frame: Optional[torch.Tensor] = None) -> torch.Tensor:
    """The maps ``names`` (of :data:`GEOMETRY_MAPS`), concatenated in :data:`GEOMETRY_MAPS`' order whatever the
    order of ``names``.

    Args:
        names: the maps, e.g. ``("ground_depth", "plucker")``.
        intrinsics, img_aug: [B, N, 3, 3] K of the stored images and stored -> input pixels.
        cam2ego: [B, N, 4, 4] camera -> ego (the sensor frame: the road is its z = 0).
        input_size: (H, W) network input; feat_size: (h, w) depth cells (stride H / h).
        far: the depth bins' far end (their units).
        depth_scale: [B, N] k of focal depth normalisation (the ground depth then in n = d k); None: metres.
        ray_frame: [B, N, 4, 4] camera -> the frame of the Plücker rays (``bev_aug @ cam2ego`` under
            ``camera_frame: augmented``); None: ``cam2ego``.
    Returns:
        [B, N, G, h, w] fp32, G = :func:`geometry_channels` (names).
    """
    geometry_channels(names)
    stride = input_size[0] // feat_size[0]
    with torch.autocast(device_type=intrinsics.device.type, enabled=False):
        origins, dirs = cell_rays(intrinsics, img_aug, cam2ego, feat_size, stride)
        out = []
        for name in (n for n in GEOMETRY_MAPS if n in names):  # one fixed channel order
            if name == "ground_depth":
                out.append(_ground_depth(origins, dirs, far, depth_scale))
            elif name == "inverse_focal":
                out.append(_inverse_focal(intrinsics, img_aug, input_size, feat_size))
            else:
                rays = (origins, dirs) if ray_frame is None else cell_rays(intrinsics, img_aug, ray_frame, feat_size, stride)
                out.append(_plucker(*rays))
        return torch.cat(out, 2)
