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

__all__ = ["bn_zscores", "camera_zscores"]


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
    from udga.data import build_dataset, collate
    from udga.models.depthnet import CAMERA_VECTOR_NAMES, camera_vector

    key = next((k[: -len("running_mean")] for k in state if k.endswith("cam_bn.running_mean")), None)
    if key is None:
        raise ValueError("the checkpoint has no depthnet.cam_bn statistics (camera_norm: scaled normalises nothing)")
    mean, var = state[key + "running_mean"].float(), state[key + "running_var"].float()
    out: dict[str, dict[str, Any]] = {}
    for domain in domains:
        ds = build_dataset(cfg.data, domain, split, train=False)
        batch = collate([ds[i] for i in range(min(frames, len(ds)))])
        B = batch["imgs"].shape[0]
        bev = batch["bev_aug"] if "bev_aug" in batch else torch.eye(4).expand(B, 4, 4)
        vec = camera_vector(batch["intrinsics"], batch["img_aug"], bev, batch["cam2ego"]).flatten(0, 1)  # [B*N, 27]
        z = bn_zscores(vec, mean, var)
        order = z.argsort(descending=True)[:top].tolist()
        out[domain] = {"max": float(z.max()), "largest": {CAMERA_VECTOR_NAMES[i]: round(float(z[i]), 1) for i in order}}
    return out
