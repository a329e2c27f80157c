"""The BEVDepth detector for one fixed rig, with the lift-splat geometry precomputed (the exportable graph).

For a fixed calibration and no augmentation the frustum geometry of :class:`udga.models.view_transform.LiftSplat`
is constant, so the BEV cell of every frustum point is known before any image is seen (BEVDet's TensorRT path
precomputes its voxel indices the same way). :class:`StaticLiftSplat` holds them as three constant index
vectors over the points that land in the grid, sorted by cell:

- ``point_idx`` [P]: the flat index ``((n * D + d) * h + r) * w + c`` of the point in ``depth_probs[0]``;
- ``pixel_idx`` [P]: the flat index ``(n * h + r) * w + c`` of its feature cell in ``context[0]``;
- ``cell_idx`` [P]: its BEV cell ``y * X + x``.

The pooling is then two gathers, a product and one scatter-add (ONNX ``ScatterND`` with ``reduction="add"``):
``bev[cell_idx[p]] += depth[point_idx[p]] * context[pixel_idx[p]]``, the sum :func:`udga.ops.voxel_pool`
computes. :class:`StaticBEVDepth` wraps a trained :class:`udga.models.detector.BEVDepthDetector` (adapters
included) around it with the rig's camera vector as a constant: images in, the head's maps out.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import torch
from torch import nn

from udga.models.detector import BEVDepthDetector
from udga.ops import flat_cell_index

__all__ = ["StaticLiftSplat", "StaticBEVDepth", "output_names", "maps_by_task"]


class _ScatterAdd(torch.autograd.Function):
    """``out.index_add(0, index, updates)``; exported as one ONNX ``ScatterND`` with ``reduction="add"`` (the
    TorchScript exporter refuses ``index_add`` with repeated indices and turns ``index_put(accumulate=True)``
    into a plain ``ScatterND``, which drops the repeats)."""

    @staticmethod
    def forward(ctx: Any, out: torch.Tensor, index: torch.Tensor, updates: torch.Tensor) -> torch.Tensor:
        return out.index_add(0, index, updates)

    @staticmethod
    def symbolic(g: Any, out: Any, index: Any, updates: Any) -> Any:
        rows = g.op("Unsqueeze", index, g.op("Constant", value_t=torch.tensor([1], dtype=torch.int64)))  # [P, 1]
        return g.op("ScatterND", out, rows, updates, reduction_s="add")


class StaticLiftSplat(nn.Module):
    """Lift-splat with constant geometry (module docstring), batch 1.

    Args:
        cells: int64 [N, D, h, w] flat BEV cell ``y * X + x`` of every frustum point; ``X * Y`` (or any value
            outside ``[0, X * Y)``) for a point outside the grid or the z range.
        grid: (X, Y) cells.
        pixel_keep: optional bool [N, h, w]: feature cells whose context is used (False: left out, as the
            detector's ``mask_padding_context`` zeroes them).
    """

    def __init__(self, cells: torch.Tensor, grid: tuple[int, int], pixel_keep: Optional[torch.Tensor] = None) -> None:
        super().__init__()
        if cells.dim() != 4:
            raise ValueError(f"StaticLiftSplat: cells must be [N, D, h, w], got {tuple(cells.shape)}")
        N, D, h, w = cells.shape
        X, Y = (int(v) for v in grid)
        self.grid, self.shape = (X, Y), (N, D, h, w)
        flat = cells.reshape(-1).long()
        keep = (flat >= 0) & (flat < X * Y)
        if pixel_keep is not None:
            if tuple(pixel_keep.shape) != (N, h, w):
                raise ValueError(f"StaticLiftSplat: pixel_keep must be {(N, h, w)}, got {tuple(pixel_keep.shape)}")
            keep &= pixel_keep.bool()[:, None].expand(N, D, h, w).reshape(-1)
        points = torch.nonzero(keep).reshape(-1)
        order = torch.argsort(flat[points], stable=True)  # by cell: neighbouring writes of the scatter
        points = points[order]
        n, rc = points // (D * h * w), points % (h * w)
        self.register_buffer("point_idx", points)
        self.register_buffer("pixel_idx", n * (h * w) + rc)
        self.register_buffer("cell_idx", flat[points])

    @classmethod
    def from_points(cls, lift: nn.Module, points: torch.Tensor, pixel_keep: Optional[torch.Tensor] = None) -> "StaticLiftSplat":
        """From :meth:`LiftSplat.get_geometry`'s points [1, N, D, h, w, 3] (augmented ego frame) of the rig."""
        if points.dim() != 6 or points.shape[0] != 1:
            raise ValueError(f"StaticLiftSplat.from_points: points must be [1, N, D, h, w, 3], got {tuple(points.shape)}")
        cells = flat_cell_index(lift.points_to_cells(points), lift.grid)[0]  # [N, D, h, w]; X * Y outside
        return cls(cells, lift.grid, pixel_keep)

    def forward(self, depth_probs: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """depth_probs [1, N, D, h, w], context [1, N, C, h, w] -> BEV [1, C, Y, X]."""
        C = context.shape[2]
        X, Y = self.grid
        weights = depth_probs.reshape(-1).index_select(0, self.point_idx)  # [P]
        feats = context[0].permute(0, 2, 3, 1).reshape(-1, C).index_select(0, self.pixel_idx)  # [P, C]
        out = _ScatterAdd.apply(context.new_zeros(Y * X, C), self.cell_idx, weights[:, None] * feats)  # [Y*X, C]
        return out.reshape(1, Y, X, C).permute(0, 3, 1, 2)

    @property
    def num_points(self) -> int:
        """P: the frustum points that land in the grid."""
        return int(self.point_idx.numel())


def output_names(detector: BEVDepthDetector) -> list[str]:
    """The graph's outputs in order: ``task<t>.<map>`` for every task t and head map (heatmap first)."""
    maps = ["heatmap", *detector.head.heads]
    return [f"task{t}.{name}" for t in range(len(detector.head.tasks)) for name in maps]


def maps_by_task(names: Sequence[str], maps: Sequence[torch.Tensor]) -> list[dict[str, torch.Tensor]]:
    """The inverse of :func:`output_names`: flat outputs -> per task ``{heatmap, reg, ...}`` (the head's form)."""
    tasks: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in zip(names, maps, strict=True):
        task, key = name.split(".", 1)
        tasks.setdefault(int(task[len("task"):]), {})[key] = value
    return [tasks[t] for t in sorted(tasks)]


class StaticBEVDepth(nn.Module):
    """A trained detector for the one calibration of ``batch`` (batch 1, no augmentation): images -> head maps.

    Args:
        detector: the BEVDepth detector (eval mode; its adapters, if any, stay in).
        batch: one frame's batch (``intrinsics`` [1, N, 3, 3], ``cam2ego`` [1, N, 4, 4], ``img_aug`` [1, N, 3, 3],
            ``bev_aug`` [1, 4, 4], ``img_valid`` with ``mask_padding_context``): the rig the graph is built for.
    """

    def __init__(self, detector: BEVDepthDetector, batch: dict[str, Any]) -> None:
        super().__init__()
        if not isinstance(detector, BEVDepthDetector):
            raise TypeError(f"the static graph is built for the BEVDepth family (model.detector: bevdepth), "
                            f"got {type(detector).__name__}")
        if batch["intrinsics"].shape[0] != 1:
            raise ValueError(f"the static graph is built for one frame's calibration, got a batch of {batch['intrinsics'].shape[0]}")
        self.detector = detector
        with torch.no_grad():
            points = detector.get_geometry(batch)  # [1, N, D, h, w, 3]
            keep = None
            if detector.mask_padding_context:
                keep = detector.image_cells(batch, tuple(points.shape[3:5]))[0]  # [N, h, w]
            self.lift = StaticLiftSplat.from_points(detector.lift_splat, points, keep)
            cam, geometry = detector.depth_conditions(batch, tuple(points.shape[3:5]))  # [N, 27], [N, G, h, w]
        self.register_buffer("camera", cam.float())
        # the geometry maps of this calibration: constants of the exported graph (None: the DepthNet takes none)
        self.register_buffer("geometry", None if geometry is None else geometry.float())
        self.names = output_names(detector)

    def forward(self, imgs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """imgs [1, N, 3, H, W] (normalised) -> the head maps [1, c, Y, X] in :func:`output_names` order."""
        det = self.detector
        feats = det.image_encoder(imgs.flatten(0, 1))  # [N, Cf, h, w]
        depth, context = det.depthnet(feats, self.camera, self.geometry)  # [N, D, h, w], [N, C, h, w]
        probs = depth.float().softmax(1)
        bev = self.lift(probs[None], context[None])
        outputs = det.head(det.bev_encode(bev))
        return tuple(task[name] for task in outputs for name in ["heatmap", *det.head.heads])
