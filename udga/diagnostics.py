"""Diagnostics of a trained detector on another rig.

:func:`camera_zscores`: how far each rig's camera vectors (the 27 inputs of the camera-aware
DepthNet, :func:`udga.models.depthnet.camera_vector`) lie from the statistics the DepthNet's
BatchNorm1d collected in training, in standard deviations. A value that was constant on the
source rig has a near-zero running variance, so any other value is far out: the camera MLPs
and their SE gates then see inputs they never saw.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import torch

from udga.data.augment import image_aug_matrix, sample_image_aug, valid_region, warp_image
from udga.data.build import build_dataset
from udga.data.config import AugmentConfig
from udga.data.dataset import collate
from udga.data.synthetic import load_rig, sample_world
from udga.data.synthetic.render import render_camera, scene_primitives
from udga.losses.config import PairConfig, PhotometricConfig
from udga.losses.dg import DGLosses
from udga.models.depthnet import CAMERA_VECTOR_NAMES, camera_vector

__all__ = ["bn_zscores", "camera_zscores", "photometric_scale_probe"]


def bn_zscores(vectors: torch.Tensor, running_mean: torch.Tensor, running_var: torch.Tensor,
               eps: float = 1e-5) -> torch.Tensor:
    """``[M, F]`` vectors -> ``[F]`` largest ``|x - mean| / sqrt(var + eps)`` over the M rows."""
    return ((vectors - running_mean) / torch.sqrt(running_var + eps)).abs().amax(0)


def camera_zscores(cfg: Any, state: Mapping[str, torch.Tensor], domains: Sequence[str] = ("source", "target"),
                   split: str = "val", frames: int = 4, top: int = 5) -> dict[str, dict[str, Any]]:
    """Per domain: the largest BatchNorm z-score of the camera vectors of the first ``frames``
    frames of ``split``, and the ``top`` inputs with the largest.

    Args:
        cfg: the run's config (its data section says where each domain is).
        state: the detector's state dict (``depthnet.cam_bn.running_mean`` / ``running_var``).
    Returns:
        ``{domain: {"max": float, "largest": {input name: z}}}``.
    Raises:
        ValueError: the state has no camera BatchNorm (``model.depthnet.camera_norm: scaled``).
    """
    key = next((k[: -len("running_mean")] for k in state if k.endswith("cam_bn.running_mean")), None)
    if key is None:
        raise ValueError("the checkpoint has no depthnet.cam_bn statistics (camera_norm: scaled normalises nothing)")
    mean, var = state[key + "running_mean"].float(), state[key + "running_var"].float()
    out: dict[str, dict[str, Any]] = {}
    for domain in domains:
        ds = build_dataset(cfg.data, domain, split, train=False, depth_stride=cfg.model.backbone.out_stride)
        batch = collate([ds[i] for i in range(min(frames, len(ds)))])
        B = batch["imgs"].shape[0]
        bev = batch["bev_aug"] if "bev_aug" in batch else torch.eye(4).expand(B, 4, 4)
        vec = camera_vector(batch["intrinsics"], batch["img_aug"], bev, batch["cam2ego"]).flatten(0, 1)  # [B*N, 27]
        z = bn_zscores(vec, mean, var)
        order = z.argsort(descending=True)[:top].tolist()
        out[domain] = {"max": float(z.max()), "largest": {CAMERA_VECTOR_NAMES[i]: round(float(z[i]), 1) for i in order}}
    return out


def photometric_scale_probe(rig_name: str = "nusc", input_hw: tuple[int, int] = (64, 160), stride: int = 8,
                            scales: Sequence[float] = (0.25, 0.5, 1.0), factors: Sequence[float] = (0.85, 0.92, 1.0, 1.08, 1.15),
                            frames: int = 6, seed: int = 0, masks: bool = True) -> dict[float, dict[str, float]]:
    """Where L_p carries signal: synthetic frames through the training image augmentation (resize,
    crop, rotation, flip), the renderer's true depth on the augmented depth cells scaled by each of
    ``factors``, and L_p (spatial pairs) at each of ``scales`` of the input.

    Returns per scale: ``argmin_true`` (share of frames whose L_p is lowest at factor 1), ``contrast``
    (mean over frames of (L_p at the farthest factors - L_p at 1) / L_p at 1) and ``valid_frac``.
    ``masks``: auto-masking and the padding mask on (the DG configs), else off.
    """
    import numpy as np

    rig = load_rig(rig_name).scaled(352, 198)
    rng = np.random.default_rng(seed)
    S = np.array([[1 / stride, 0, 0.5 / stride - 0.5], [0, 1 / stride, 0.5 / stride - 0.5], [0, 0, 1]])  # input -> cell
    hw = (input_hw[0] // stride, input_hw[1] // stride)
    curves = {s: [] for s in scales}
    for f in range(frames):
        world = sample_world(seed, f, 2)
        prims, ego = scene_primitives(world, 0.0), world.ego_pose(0.0)
        views = []
        for cam in rig.cameras:
            stored = render_camera(world, prims, cam.K, ego @ cam.cam2ego, cam.width, cam.height)
            p = sample_image_aug(rng, (cam.height, cam.width), input_hw, AugmentConfig())
            A = image_aug_matrix((cam.height, cam.width), input_hw, p)
            depth = render_camera(world, prims, S @ A @ cam.K, ego @ cam.cam2ego, hw[1], hw[0])["depth"]
            views.append((warp_image(stored["image"], input_hw, p).transpose(2, 0, 1) / 255.0,
                          valid_region((cam.height, cam.width), input_hw, p), depth, cam.K, A, cam.cam2ego))
        batch = [torch.tensor(np.stack([v[k] for v in views]), dtype=torch.float32)[None] for k in range(6)]
        images, valid, depth, K, A, c2e = batch
        for s in scales:
            losses = DGLosses((2.0, 58.0, 1.0), photometric=True, pair_config=PairConfig(temporal=False),
                              photometric_config=PhotometricConfig(scale=s, auto_mask=masks, mask_padding=masks))
            row = []
            for fac in factors:
                out = losses(torch.where(depth > 0, depth * fac, depth), K, c2e, A, torch.eye(4)[None], images=images,
                             image_valid=valid.bool())
                row.append((float(out["p_raw"]), float(out["p_valid_frac"])))
            curves[s].append(row)
    mid = list(factors).index(1.0)
    out = {}
    for s, rows in curves.items():
        err = np.array([[e for e, _ in r] for r in rows])  # [frames, factors]
        out[s] = {"argmin_true": float((err.argmin(1) == mid).mean()),
                  "contrast": float(np.mean((err[:, [0, -1]].mean(1) - err[:, mid]) / np.maximum(err[:, mid], 1e-9))),
                  "valid_frac": float(np.mean([r[mid][1] for r in rows]))}
    return out
