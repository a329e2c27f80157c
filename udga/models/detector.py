"""The BEVDepth-style detector D(V(I, K, T)): the paper's stages as methods.

``get_geometry`` (frustum -> augmented ego frame) -> ``get_cam_feats`` (backbone, neck,
camera-aware DepthNet) -> ``voxel_pooling`` (lift-splat) -> ``bev_encode`` -> ``head``.
``forward(batch)`` returns the predictions dict; ``loss`` and ``predict`` consume it.
"""

from __future__ import annotations

from typing import Any, Optional

import torch
import torch.nn.functional as F
from torch import nn

from udga.geometry import wrap_angle
from udga.models.backbone import ImageEncoder
from udga.models.bev_encoder import BEVEncoder
from udga.models.depthnet import DepthNet, camera_vector
from udga.models.geometry_maps import geometry_maps
from udga.models.head import CenterPointHead
from udga.models.view_transform import LiftSplat, focal_depth_scale

__all__ = ["BEVDepthDetector", "lidar_depth_loss", "undo_bev_aug"]


def lidar_depth_loss(depth_logits: torch.Tensor, lidar_depth: torch.Tensor, depth_bins: tuple[float, float, float]) -> torch.Tensor:
    """BCE between softmax depth probabilities and the one-hot LiDAR bin, on cells with LiDAR depth (fp32).

    Args:
        depth_logits: [B, N, D, h, w].
        lidar_depth: [B, N, h, w] metres (camera z), 0 where empty.
    Returns:
        scalar: sum of BCE over bins and valid cells / max(1, valid cells). Depths outside the
        bin range count as no LiDAR.
    """
    dmin, _, step = depth_bins
    D = depth_logits.shape[2]
    with torch.autocast(device_type=depth_logits.device.type, enabled=False):
        probs = depth_logits.float().softmax(2).permute(0, 1, 3, 4, 2)  # [B, N, h, w, D]
        bins = torch.floor((lidar_depth.float() - dmin) / step).long()  # [B, N, h, w]
        valid = (lidar_depth > 0) & (bins >= 0) & (bins < D)
        target = F.one_hot(bins.clamp(0, D - 1), D).float()  # [B, N, h, w, D]
        bce = F.binary_cross_entropy(probs[valid], target[valid], reduction="sum")
        return bce / max(1.0, float(valid.sum()))


def undo_bev_aug(boxes: torch.Tensor, bev_aug: torch.Tensor) -> torch.Tensor:
    """Boxes [M, 7] in the augmented ego frame -> the key-frame ego frame, given bev_aug [4, 4].

    ``bev_aug`` may rotate about z, scale and flip; centres go through its inverse, sizes are
    divided by the scale, yaw follows the inverse planar map.
    """
    inv = torch.linalg.inv(bev_aug.double())
    A = inv[:2, :2]
    centres = (inv[:3, :3] @ boxes[:, :3].double().t()).t() + inv[:3, 3]  # [M, 3]
    sxy = torch.sqrt(torch.abs(torch.det(A)))
    sz = torch.abs(inv[2, 2])
    dims = boxes[:, 3:6].double() * torch.stack([sxy, sxy, sz])
    heading = torch.stack([torch.cos(boxes[:, 6].double()), torch.sin(boxes[:, 6].double())], -1) @ A.t()  # [M, 2]
    yaw = wrap_angle(torch.atan2(heading[:, 1], heading[:, 0]))
    return torch.cat([centres, dims, yaw[:, None]], -1).to(boxes.dtype)


class BEVDepthDetector(nn.Module):
    """Camera-only 3D detector. See the module docstring for the stages.

    Args:
        image_encoder, depthnet, lift_splat, bev_encoder, head: the stages.
        num_cameras: N the batch must have (0: any).
        input_size: (H, W) the batch images must have.
        depth_bins: (dmin, dmax, step) metres.
        prev_depth: also predict depth on ``batch["prev"]`` in training (see :meth:`forward`).
    """

    def __init__(self, image_encoder: ImageEncoder, depthnet: DepthNet, lift_splat: LiftSplat, bev_encoder: BEVEncoder,
                 head: CenterPointHead, num_cameras: int, input_size: tuple[int, int],
                 depth_bins: tuple[float, float, float], prev_depth: bool = False, depth_normalization: str = "none",
                 depth_focal_constant: float = 400.0, mask_padding_context: bool = False) -> None:
        super().__init__()
        self.image_encoder, self.depthnet, self.lift_splat = image_encoder, depthnet, lift_splat
        self.bev_encoder, self.head = bev_encoder, head
        self.num_cameras, self.input_size = num_cameras, tuple(input_size)
        self.depth_bins = tuple(depth_bins)
        self.prev_depth = bool(prev_depth)
        if depth_normalization not in ("none", "focal"):
            raise ValueError(f"model.depth_normalization must be 'none' or 'focal', got {depth_normalization!r}")
        if depth_normalization == "focal" and depth_focal_constant <= 0:
            raise ValueError(f"model.depth_focal_constant must be > 0, got {depth_focal_constant}")
        self.depth_normalization, self.depth_focal_constant = depth_normalization, float(depth_focal_constant)
        self.mask_padding_context = bool(mask_padding_context)

    # ------------------------------------------------------------------ checks
    def check_batch(self, batch: dict[str, Any]) -> None:
        """Raise ValueError naming both sides when the cameras disagree with the model."""
        imgs = batch["imgs"]
        if imgs.dim() != 5 or imgs.shape[2] != 3:
            raise ValueError(f"batch['imgs'] must be [B, N, 3, H, W], got {tuple(imgs.shape)}")
        B, N, _, H, W = imgs.shape
        if self.num_cameras and N != self.num_cameras:
            raise ValueError(f"batch has {N} cameras, the model (model.num_cameras) expects {self.num_cameras}")
        if (H, W) != self.input_size:
            raise ValueError(f"batch images are {H}x{W}, the model was built for {self.input_size[0]}x{self.input_size[1]} (data.input_size)")
        want = {"intrinsics": (B, N, 3, 3), "cam2ego": (B, N, 4, 4), "img_aug": (B, N, 3, 3), "bev_aug": (B, 4, 4)}
        for key, shape in want.items():
            if key not in batch:
                raise KeyError(f"batch has no '{key}' (needed by the view transform)")
            if tuple(batch[key].shape) != shape:
                raise ValueError(f"batch['{key}'] is {tuple(batch[key].shape)}, expected {shape}")

    # ------------------------------------------------------------------ stages
    def depth_scale(self, batch: dict[str, Any]) -> Optional[torch.Tensor]:
        """k [B, N] of ``model.depth_normalization: focal`` (a bin holding n is n / k metres); None for ``none``."""
        if self.depth_normalization == "none":
            return None
        return focal_depth_scale(batch["intrinsics"], batch["img_aug"], self.depth_focal_constant)

    @staticmethod
    def image_cells(batch: dict[str, Any], cells_hw: tuple[int, int]) -> torch.Tensor:
        """[B, N, h, w] bool: depth cells whose input pixels mostly show the image (``batch['img_valid']``
        averaged over each cell >= 0.5), not the padding of crop, rotation or a virtual camera."""
        if "img_valid" not in batch:
            raise KeyError("model.mask_padding_context needs batch['img_valid'] (which input pixels show the image)")
        valid = batch["img_valid"]
        B, N, H, W = valid.shape
        h, w = cells_hw
        if H % h or W % w:
            raise ValueError(f"batch['img_valid'] is {H}x{W}, not a whole number of {h}x{w} depth cells")
        share = F.avg_pool2d(valid.flatten(0, 1)[:, None].float(), (H // h, W // w))  # [BN, 1, h, w]
        return (share >= 0.5).view(B, N, h, w)

    def get_geometry(self, batch: dict[str, Any]) -> torch.Tensor:
        """Frustum points [B, N, D, h, w, 3], augmented ego frame."""
        return self.lift_splat.get_geometry(batch["intrinsics"], batch["cam2ego"], batch["img_aug"], batch["bev_aug"],
                                            self.depth_scale(batch))

    def get_cam_feats(self, batch: dict[str, Any], bev_aug: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Images -> (depth logits [B, N, D, h, w], context [B, N, C, h, w]).

        ``batch`` needs ``imgs``, ``intrinsics``, ``cam2ego``, ``img_aug`` (and ``bev_aug`` unless
        given), so ``batch["prev"]`` works too.
        """
        B, N = batch["imgs"].shape[:2]
        feats = self.image_encoder(batch["imgs"].flatten(0, 1))  # [BN, Cf, h, w]
        cam, geometry = self.depth_conditions(batch, tuple(feats.shape[-2:]), bev_aug)
        depth, context = self.depthnet(feats, cam, geometry)
        return depth.unflatten(0, (B, N)), context.unflatten(0, (B, N))

    def depth_conditions(self, batch: dict[str, Any], feat_size: tuple[int, int],
                         bev_aug: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, Optional[torch.Tensor]]:
        """What the DepthNet conditions on besides the image: the camera vector [BN, 27] and, with
        ``model.depthnet.geometry_maps``, the maps [BN, G, h, w] of the ``feat_size`` depth cells (else None)."""
        bev_aug = batch["bev_aug"] if bev_aug is None else bev_aug
        size = self.input_size if self.depthnet.camera_norm == "scaled" else None
        cam2ego = batch["cam2ego"] if self.depthnet.camera_frame == "sensor" else bev_aug[:, None] @ batch["cam2ego"]
        cam = camera_vector(batch["intrinsics"], batch["img_aug"], bev_aug, cam2ego, size).flatten(0, 1)  # [BN, 27]
        if not self.depthnet.geometry_maps:
            return cam, None
        # rays of the network-input cells; the road's depth in the bins' units (the sensor frame's z = 0)
        geometry = geometry_maps(self.depthnet.geometry_maps, batch["intrinsics"], batch["img_aug"], batch["cam2ego"],
                                 self.input_size, feat_size, self.depth_bins[1], self.depth_scale(batch),
                                 None if self.depthnet.camera_frame == "sensor" else cam2ego)
        return cam, geometry.flatten(0, 1)

    def expected_depth(self, depth_logits: torch.Tensor, depth_scale: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """[B, N, D, h, w] logits -> (probabilities fp32 [B, N, D, h, w], sum(softmax * centres) [B, N, h, w] metres;
        divided by ``depth_scale`` [B, N] under focal normalisation)."""
        probs = depth_logits.float().softmax(2)
        expected = (probs * self.lift_splat.bin_centres.view(1, 1, -1, 1, 1)).sum(2)
        return probs, expected if depth_scale is None else expected / depth_scale.float()[..., None, None]

    @torch.no_grad()
    def predict_prev_depth(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Depth on ``batch["prev"]`` (no grad; the current ``bev_aug`` conditions the DepthNet).

        Returns ``prev_depth`` [B, N, h, w] metres and ``prev_depth_logits`` [B, N, D, h, w].
        """
        logits, _ = self.get_cam_feats(batch["prev"], bev_aug=batch["bev_aug"])
        scale = self.depth_scale(batch["prev"])
        out = {"prev_depth_logits": logits, "prev_depth": self.expected_depth(logits, scale)[1]}
        if scale is not None:
            out["prev_depth_scale"] = scale
        return out

    def voxel_pooling(self, depth_probs: torch.Tensor, context: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Lift-splat: [B, N, D, h, w] x [B, N, C, h, w] at points [B, N, D, h, w, 3] -> BEV [B, C, Y, X]."""
        return self.lift_splat(depth_probs, context, points)

    def bev_encode(self, bev: torch.Tensor) -> torch.Tensor:
        """BEV [B, C, Y, X] -> encoded BEV features [B, C', Y, X] (trunk + neck)."""
        return self.bev_encoder(bev)

    def extract(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """The stages up to the BEV features; returns depth logits, expected depth, BEV maps."""
        self.check_batch(batch)
        points = self.get_geometry(batch)
        depth_logits, context = self.get_cam_feats(batch)
        if self.mask_padding_context:
            context = context * self.image_cells(batch, context.shape[-2:])[:, :, None].to(context.dtype)
        scale = self.depth_scale(batch)  # [B, N] or None (bins in metres)
        probs, expected = self.expected_depth(depth_logits, scale)  # [B, N, D, h, w], [B, N, h, w] metres
        bev = self.voxel_pooling(probs, context, points)
        out = {"depth_logits": depth_logits, "depth_probs": probs, "depth": expected, "context": context,
               "bev": bev, "bev_feats": self.bev_encode(bev)}
        if scale is not None:
            out["depth_scale"] = scale
        return out

    def forward(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Predictions: the :meth:`extract` maps plus ``task_outputs`` (per task dict of [B, c, Y, X]).

        With ``prev_depth`` on and ``batch["prev"]`` present (in training) it also holds
        :meth:`predict_prev_depth`'s ``prev_depth`` / ``prev_depth_logits`` for the temporal L_ov.
        """
        preds = self.extract(batch)
        preds["task_outputs"] = self.head(preds["bev_feats"])
        if self.prev_depth and self.training and batch.get("prev") is not None:
            preds.update(self.predict_prev_depth(batch))
        return preds

    # ------------------------------------------------------------------ loss and inference
    def loss(self, preds: dict[str, Any], batch: dict[str, Any], depth_loss: bool = True) -> dict[str, torch.Tensor]:
        """Unweighted ``loss_heatmap``, ``loss_bbox`` (L_det, labelled samples only) and, with ``depth_loss``,
        ``loss_depth`` (L_d against ``batch["lidar_depth"]``); Eq. 8's λ are applied by ``udga.losses.objective``."""
        mask = batch.get("labelled")
        losses = self.head.loss(preds["task_outputs"], batch["gt_boxes"], batch["gt_labels"], sample_mask=mask)
        if depth_loss:
            if "lidar_depth" not in batch:
                raise KeyError("L_d (loss.depth_weight > 0) needs batch['lidar_depth'], which this batch lacks")
            lidar = batch["lidar_depth"]
            if lidar.shape != preds["depth"].shape:
                raise ValueError(f"batch['lidar_depth'] is {tuple(lidar.shape)}, the depth map is {tuple(preds['depth'].shape)}")
            scale = preds.get("depth_scale")  # focal normalisation: the bins hold d * k
            target = lidar if scale is None else lidar * scale.to(lidar.dtype)[..., None, None]
            losses["loss_depth"] = lidar_depth_loss(preds["depth_logits"], target, self.depth_bins)
        return losses

    @torch.no_grad()
    def predict(self, batch: dict[str, Any], preds: Optional[dict[str, Any]] = None) -> list[dict[str, torch.Tensor]]:
        """Per sample ``{boxes [M, 7], scores [M], labels [M]}``.

        Boxes are in the key-frame ego frame: the batch's ``bev_aug`` is undone.
        """
        preds = self.forward(batch) if preds is None else preds
        out = []
        for b, det in enumerate(self.head.decode(preds["task_outputs"])):
            boxes = undo_bev_aug(det["boxes"], batch["bev_aug"][b])
            out.append({"boxes": boxes, "scores": det["scores"], "labels": det["labels"]})
        return out
