"""The domain-generalisation objective the engine calls: L_ov (Eq. 4) and L_p (Eq. 5).

``build_dg_losses(cfg.loss, depth_bins=cfg.model.depth_bins)`` returns a ``DGLosses``;
calling it on one batch's predicted depth and geometry returns a dict:

- ``loss_ov``, ``loss_p``: the **unweighted** terms (present only when switched on: λ_ov / λ_p > 0
  in the config). ``udga.losses.objective.weigh_terms`` multiplies them by their λ, with λ_det and
  λ_d, in the one place Eq. 8 is assembled.
- diagnostics (no gradient): ``ov_raw`` / ``p_raw`` (the unweighted values, logged), ``ov_valid_frac`` and
  ``p_valid_frac`` (share of current-camera pixels with a valid correspondence),
  ``ov_pairs`` (adjacent ordered camera pairs found), ``ov_pairs_temporal`` / ``p_pairs_temporal`` (ordered
  temporal pairs each term used: 2N with the previous frame's depth, N for L_p without), ``nonfinite_depth`` (non-finite
  depth values masked out in this batch; log it).

Views 0..N-1 are the current key frame's cameras; with ``prev`` and temporal pairs on,
views N..2N-1 are the same cameras in the previous key frame.
"""

from __future__ import annotations

from typing import Any, Literal, Optional

import torch
from torch import Tensor

from udga.losses.config import LossConfig, OverlapConfig, PairConfig, PhotometricConfig
from udga.losses.overlap import PairBatch, distribution_residuals, expected_residuals, logits_residuals
from udga.losses.pairs import NoOverlapError, frustum_overlap, spatial_pairs, temporal_pairs
from udga.losses.photometric import auto_mask, pair_identity_residuals, photometric_residuals, resize_images, resize_masks, upsample_depth
from udga.losses.reduce import masked_mean, min_over_sources
from udga.losses.views import Views, build_views
from udga.losses.warp import input_to_scaled_pixels, relative_transforms
from udga.utils import get_logger

__all__ = ["DGLosses", "build_dg_losses"]

log = get_logger(__name__)
# A rig is taken to have no adjacent views (loss.no_overlap_policy applies) only when this many consecutive
# batches, and none before them, have no spatial pair: a strong crop or rotation can leave one batch of a rig
# whose cameras do overlap without a pair above loss.pairs.min_overlap.
NO_PAIR_PATIENCE = 5


class DGLosses:
    """L_ov and L_p over all adjacent (and temporal) view pairs of a batch; see the module doc.

    Args:
        depth_bins: the model's (dmin, dmax, step) metres (the distribution form's bins; the
            default frustum range of the pair search).
        overlap, photometric: which terms are on (``build_dg_losses``: λ_ov > 0, λ_p > 0).
        overlap_config: form and masks of L_ov (``loss.overlap``); its ``occlusion_tolerance`` also
            serves L_p's ``occlusion_mask``. None: the section's defaults.
        photometric_config: resolution and masks of L_p (``loss.photometric``). None: the defaults.
        pair_config: adjacency from the calibration and temporal pairs (``loss.pairs``). None: the defaults.
        no_overlap_policy: ``loss.no_overlap_policy`` (rig without adjacent cameras: raise, or warn once).
            The rig has none when ``NO_PAIR_PATIENCE`` consecutive batches, and none before, have no
            spatial pair; once one had, a batch whose augmentation left none only skips its spatial terms.
        self_supervised_on_unlabelled: ``loss.self_supervised_on_unlabelled``.
    """

    def __init__(
        self, depth_bins: tuple[float, float, float], *, overlap: bool = False, photometric: bool = False,
        overlap_config: Optional[OverlapConfig] = None, photometric_config: Optional[PhotometricConfig] = None,
        pair_config: Optional[PairConfig] = None, no_overlap_policy: Literal["error", "warn"] = "error",
        self_supervised_on_unlabelled: bool = False,
    ) -> None:
        if no_overlap_policy not in ("error", "warn"):
            raise ValueError(f"loss.no_overlap_policy must be 'error' or 'warn', got {no_overlap_policy!r}")
        self.depth_bins = tuple(float(b) for b in depth_bins)
        self.overlap, self.photometric = bool(overlap), bool(photometric)
        self.ov = overlap_config if overlap_config is not None else OverlapConfig()
        self.ph = photometric_config if photometric_config is not None else PhotometricConfig()
        self.pairs = pair_config if pair_config is not None else PairConfig()
        depth_range = self.pairs.depth_range
        self.pair_depth_range = tuple(depth_range) if depth_range is not None else (self.depth_bins[0], self.depth_bins[1])
        self.no_overlap_policy, self.self_supervised_on_unlabelled = no_overlap_policy, self_supervised_on_unlabelled
        self._warned: set[int] = set()
        self._pairs_seen = False  # some batch had a spatial pair: the rig has adjacent views
        self._batches_without_pairs = 0  # consecutive batches without one (before any was seen)
        self._warned_batch = False  # the one log line of a batch whose augmentation left no pair

    def compile(self, backend: str) -> None:
        """``torch.compile`` the fp32 body of every call (the pair search, L_ov, L_p) with ``backend``
        (``train.compile_losses``): inductor fuses the warps' and the SSIM's elementwise work. The first
        batches pay the compilation (and a recompilation when the number of pairs changes)."""
        self._compute = torch.compile(self._compute, backend=backend)  # type: ignore[method-assign]

    @property
    def active(self) -> bool:
        """Whether any term is on."""
        return self.overlap or self.photometric

    def __call__(
        self, depth: Tensor, intrinsics: Tensor, cam2ego: Tensor, img_aug: Tensor, bev_aug: Tensor,
        images: Optional[Tensor] = None, depth_logits: Optional[Tensor] = None, prev: Optional[dict[str, Any]] = None,
        labelled: Optional[Tensor] = None, input_hw: Optional[tuple[int, int]] = None, image_valid: Optional[Tensor] = None,
        moving: Optional[Tensor] = None, depth_scale: Optional[Tensor] = None,
    ) -> dict[str, Tensor]:
        """The unweighted terms ``loss_ov`` / ``loss_p`` (λ is applied by ``udga.losses.objective``) and
        diagnostics for one batch.

        Args:
            depth: [B, N, h, w] expected depth (camera z, metres) on the depth-map cells.
            intrinsics, cam2ego, img_aug, bev_aug: the batch geometry (docs/ARCHITECTURE.md).
            images: [B, N, 3, H, W] network-input RGB in [0, 1] (de-normalised); needed for L_p.
            depth_logits: [B, N, D, h, w] depth-bin logits; needed for the distribution form.
            prev: the batch's ``prev`` dict (``intrinsics``, ``cam2ego``, ``img_aug``,
                ``cur_from_prev``, ``valid``, ``moving``) plus ``images`` [B, N, 3, H, W] in [0, 1] and
                ``depth`` / ``depth_logits`` predicted on the previous frame (needed by L_ov's temporal pairs).
            labelled: [B] bool; unless self_supervised_on_unlabelled, only labelled samples count.
            input_hw: network input (H, W); taken from ``images`` when given.
            image_valid: [B, N, H, W] bool, input pixels that show the image (``batch["img_valid"]``;
                ``prev["image_valid"]`` for the previous frame); needed with ``photometric_mask_padding``.
            moving: [B, N, h, w] bool, cells on an object that moved since the previous key frame
                (``batch["moving"]``; ``prev["moving"]`` for the previous frame); needed with ``loss.overlap.static_temporal``.
            depth_scale: [B, N] k of ``model.depth_normalization: focal`` (a bin holding n is n / k metres;
                ``prev["depth_scale"]`` for the previous frame); the forms that read bins need it. None: bins in metres.
        """
        if not self.active:
            return {}
        if self.photometric and self.ph.mask_padding and image_valid is None:
            raise ValueError("loss.photometric.mask_padding is on but no 'image_valid' (batch['img_valid']) was given")
        static = self.overlap and self.ov.static_temporal and self.pairs.temporal and prev is not None
        if static and moving is None:
            raise ValueError("loss.overlap.static_temporal is on but no 'moving' mask (batch['moving'], made with data.load_prev) was given")
        with torch.autocast(device_type=depth.device.type, enabled=False):  # geometry and SSIM need fp32
            return self._compute(depth, intrinsics, cam2ego, img_aug, bev_aug, images, depth_logits, prev, labelled, input_hw,
                                 image_valid if self.ph.mask_padding else None, moving if static else None, depth_scale)

    def forward_batch(
        self, batch: dict[str, Any], depth: Tensor, images: Optional[Tensor] = None, depth_logits: Optional[Tensor] = None,
        prev_images: Optional[Tensor] = None, prev_depth: Optional[Tensor] = None, prev_depth_logits: Optional[Tensor] = None,
        depth_scale: Optional[Tensor] = None, prev_depth_scale: Optional[Tensor] = None,
    ) -> dict[str, Tensor]:
        """``__call__`` with the geometry, ``labelled`` and ``prev`` taken from a batch dict (docs/ARCHITECTURE.md).

        ``images`` / ``prev_images`` are the de-normalised [0, 1] versions of ``batch["imgs"]`` /
        ``batch["prev"]["imgs"]``; ``prev_depth`` / ``prev_depth_logits`` the predictions on the
        previous frame, if the model was run on it.
        """
        prev = None
        if batch.get("prev") is not None:
            prev = {k: batch["prev"].get(k) for k in ("intrinsics", "cam2ego", "img_aug", "cur_from_prev", "valid", "moving")}
            prev.update(images=prev_images, depth=prev_depth, depth_logits=prev_depth_logits, image_valid=batch["prev"].get("img_valid"),
                        depth_scale=prev_depth_scale)
        H, W = batch["imgs"].shape[-2:] if "imgs" in batch else (None, None)
        return self(depth, batch["intrinsics"], batch["cam2ego"], batch["img_aug"], batch["bev_aug"], images=images,
                    depth_logits=depth_logits, prev=prev, labelled=batch.get("labelled"),
                    input_hw=(int(H), int(W)) if H is not None else None, image_valid=batch.get("img_valid"),
                    moving=batch.get("moving"), depth_scale=depth_scale)

    def _compute(
        self, depth: Tensor, intrinsics: Tensor, cam2ego: Tensor, img_aug: Tensor, bev_aug: Tensor, images: Optional[Tensor],
        depth_logits: Optional[Tensor], prev: Optional[dict[str, Any]], labelled: Optional[Tensor], input_hw: Optional[tuple[int, int]],
        image_valid: Optional[Tensor], moving: Optional[Tensor], depth_scale: Optional[Tensor] = None,
    ) -> dict[str, Tensor]:
        """The body of ``__call__`` (fp32)."""
        out: dict[str, Tensor] = {}
        use_prev = prev if self.pairs.temporal else None
        if self.overlap and use_prev is not None and use_prev.get("depth") is None:
            raise ValueError("L_ov's temporal pairs (loss.pairs.temporal) need the depth predicted on the previous frame "
                             "('prev.depth': model.prev_depth=true); set loss.pairs.temporal=false for spatial pairs only")
        v = build_views(depth, intrinsics, cam2ego, img_aug, bev_aug, images, depth_logits, use_prev, labelled,
                        input_hw, self.self_supervised_on_unlabelled, need_probs=self.overlap and self.ov.form in ("distribution", "logits"),
                        image_valid=image_valid, moving=moving, raw_logits=self.ov.form == "logits", depth_scale=depth_scale)
        out["nonfinite_depth"] = v.nonfinite.float()
        spatial = self._spatial_pairs(v) if self.pairs.spatial else []
        out["ov_pairs"] = torch.tensor(float(len(spatial)), device=depth.device)
        count = lambda pairs: torch.tensor(float(len(pairs)), device=depth.device)  # noqa: E731
        if self.overlap:
            temporal = self._temporal(v, symmetric=True, need_dst_depth=True)
            raw, frac = self._overlap(v, spatial + temporal)
            out.update(loss_ov=raw, ov_raw=raw.detach(), ov_valid_frac=frac, ov_pairs_temporal=count(temporal))
        if self.photometric:
            if v.images is None:
                raise ValueError("L_p (loss.photometric_weight > 0) needs the de-normalised input images (argument 'images')")
            temporal = self._temporal(v, symmetric=True, need_dst_depth=False)
            raw, frac, auto = self._photometric(v, spatial + temporal)
            out.update(loss_p=raw, p_raw=raw.detach(), p_valid_frac=frac, p_pairs_temporal=count(temporal))
            if self.ph.auto_mask:
                out["p_automask_frac"] = auto
        return out

    # ------------------------------------------------------------------ pairs

    def _spatial_pairs(self, v: Views) -> list[tuple[int, int]]:
        """Adjacent camera pairs of the current frame; applies ``no_overlap_policy`` when there are none."""
        N = v.num_cameras
        overlap = frustum_overlap(v.K[:, :N], v.A[:, :N], v.input_hw, self.pair_depth_range, self.pairs.grid)
        pairs = spatial_pairs(overlap, self.pairs.min_overlap)
        if pairs:
            self._pairs_seen, self._batches_without_pairs = True, 0
            return pairs
        self._batches_without_pairs += 1
        if self._pairs_seen or (self.no_overlap_policy == "error" and self._batches_without_pairs < NO_PAIR_PATIENCE):
            # the rig has adjacent views (or may have: fewer than NO_PAIR_PATIENCE batches so far), but this batch's
            # crop / rotation left none above the threshold: no spatial term for it (logged as ov_pairs 0)
            if not self._warned_batch:
                self._warned_batch = True
                log.info("a batch without adjacent camera pairs after augmentation (largest overlap %.3f < "
                         "loss.pairs.min_overlap=%g): its spatial L_ov / L_p terms are skipped (ov_pairs 0)",
                         float(overlap.max()) if N > 1 else 0.0, self.pairs.min_overlap)
            return []
        names = [f"camera {i}" for i in range(N)]
        best = float(overlap.max()) if N > 1 else 0.0
        msg = (f"no two of the {N} cameras {names} have overlapping frustums within {self.pair_depth_range[0]:g}-"
               f"{self.pair_depth_range[1]:g} m (largest overlap {best:.3f} < loss.pairs.min_overlap={self.pairs.min_overlap:g}); "
               "L_ov / L_p need adjacent views")
        if self.no_overlap_policy == "error":
            raise NoOverlapError(msg + f" (in {self._batches_without_pairs} consecutive batches, none before); set loss.no_overlap_policy=warn to train without the spatial terms")
        if N not in self._warned:
            self._warned.add(N)
            log.warning("%s; the spatial L_ov / L_p terms are disabled (loss.no_overlap_policy=warn)", msg)
        return []

    def _temporal(self, v: Views, symmetric: bool, need_dst_depth: bool) -> list[tuple[int, int]]:
        """Temporal pairs usable for a term: cur -> prev always, prev -> cur only with prev depth."""
        if v.num_views == v.num_cameras:
            return []
        pairs = temporal_pairs(v.num_cameras)
        if v.num_depth_views == v.num_views:
            return pairs + [(j, i) for i, j in pairs] if symmetric else pairs
        return [] if need_dst_depth else pairs

    def _gather(self, v: Views, pairs: list[tuple[int, int]]) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(src index [P], dst index [P], T [B, P, 4, 4] src cam -> dst cam, pair_valid [B, P])."""
        dev = v.K.device
        src = torch.tensor([p[0] for p in pairs], device=dev)
        dst = torch.tensor([p[1] for p in pairs], device=dev)
        T = relative_transforms(v.A[:, src], v.A[:, dst])
        return src, dst, T, v.view_ok[:, src] & v.view_ok[:, dst]

    def _reduce(self, res: Tensor, mask: Tensor, pairs: list[tuple[int, int]], v: Views, use_min: bool) -> tuple[Tensor, Tensor]:
        """Loss over valid pixels (optionally min over sources) and the valid share of current-camera pixels."""
        src = [p[0] for p in pairs]
        best, ok = min_over_sources(res, mask, src)  # [B, U, M]
        cur = torch.tensor([s < v.num_cameras for s in sorted(set(src))], device=res.device)
        frac = (ok[:, cur].float().sum() / (res.shape[0] * v.num_cameras * res.shape[2])).detach()
        return (masked_mean(best, ok) if use_min else masked_mean(res, mask)), frac

    # ------------------------------------------------------------------ terms

    def _overlap(self, v: Views, pairs: list[tuple[int, int]]) -> tuple[Tensor, Tensor]:
        """Unweighted L_ov over ordered pairs (scalar) and its valid share."""
        if not pairs:
            return v.depth.sum() * 0.0, v.depth.new_zeros(())
        src, dst, T, ok = self._gather(v, pairs)
        valid_src, valid_dst = v.valid[:, src], v.valid[:, dst]
        if v.moving is not None:  # temporal pairs (one view of the previous frame) leave the moving objects out
            temporal = torch.tensor([(i < v.num_cameras) != (j < v.num_cameras) for i, j in pairs], device=ok.device)[None, :, None, None]
            valid_src = valid_src & ~(v.moving[:, src] & temporal)
            valid_dst = valid_dst & ~(v.moving[:, dst] & temporal)
        pb = PairBatch(v.depth[:, src], v.depth[:, dst], valid_src, valid_dst, v.K[:, src], v.K[:, dst], T, ok, v.stride)
        ov = self.ov
        if ov.form == "expected":
            res, mask = expected_residuals(pb, ov.residual, ov.occlusion_tolerance, ov.max_rel_diff, ov.edge_tolerance,
                                           ov.far_tolerance, ov.robust, ov.robust_scale)
        elif ov.form == "logits":
            scales = (v.depth_scale[:, src], v.depth_scale[:, dst]) if v.depth_scale is not None else (None, None)
            res, mask = logits_residuals(pb, v.probs[:, src], v.probs[:, dst], self.depth_bins, ov.logits_beta, *scales)
        elif ov.form != "distribution":
            raise ValueError(f"loss.overlap.form must be 'expected', 'distribution' or 'logits', got {ov.form!r}")
        elif v.depth_scale is not None:
            raise ValueError("loss.overlap.form distribution reprojects metric bins; it does not support "
                             "model.depth_normalization=focal (use the expected or logits form)")
        else:
            res, mask = distribution_residuals(pb, v.probs[:, src], v.probs[:, dst], self.depth_bins,
                                               ov.occlusion_tolerance, ov.max_rel_diff, ov.edge_tolerance, ov.bce_eps, ov.far_tolerance)
        return self._reduce(res, mask, pairs, v, ov.min_over_sources)

    def _photometric(self, v: Views, pairs: list[tuple[int, int]]) -> tuple[Tensor, Tensor, Tensor]:
        """Unweighted L_p over ordered pairs (scalar), its valid share, and the share of valid pixels
        that auto-masking drops (0 when it is off)."""
        zero = v.depth.new_zeros(())
        if not pairs:
            return v.depth.sum() * 0.0, zero, zero
        H, W = v.input_hw
        out_hw = (max(1, round(H * self.ph.scale)), max(1, round(W * self.ph.scale)))
        S = input_to_scaled_pixels((H, W), out_hw, v.K.device)
        K = S @ v.K  # [B, V, 3, 3] onto loss-resolution pixels
        imgs = resize_images(v.images, out_hw)  # [B, V, 3, h', w']
        src, dst, T, ok = self._gather(v, pairs)
        d_src, val_src = upsample_depth(v.depth[:, src], v.valid[:, src], out_hw)
        occ = None
        if self.ph.occlusion_mask and self.ov.occlusion_tolerance > 0:
            pd = torch.tensor([p[1] < v.num_depth_views for p in pairs], device=v.K.device)
            d_dst, val_dst = upsample_depth(v.depth[:, dst.clamp(max=v.num_depth_views - 1)], v.valid[:, dst.clamp(max=v.num_depth_views - 1)], out_hw)
            occ = (d_dst.detach(), val_dst & pd[None, :, None, None], self.ov.occlusion_tolerance)
        img_ok = None
        if v.image_valid is not None:
            vm = resize_masks(v.image_valid, out_hw)  # [B, V, h', w']
            img_ok = (vm[:, src], vm[:, dst])
        res, mask = photometric_residuals(d_src, val_src, imgs[:, src], imgs[:, dst], K[:, src], K[:, dst], T, ok, self.ph.ssim_weight,
                                          occ, img_ok)
        if not self.ph.auto_mask:
            loss, frac = self._reduce(res, mask, pairs, v, self.ph.min_over_sources)
            return loss, frac, zero
        return self._auto_masked(res, mask, imgs, ok, img_ok, pairs, v)

    def _auto_masked(self, res: Tensor, mask: Tensor, imgs: Tensor, ok: Tensor,
                     img_ok: Optional[tuple[Tensor, Tensor]], pairs: list[tuple[int, int]], v: Views) -> tuple[Tensor, Tensor, Tensor]:
        """monodepth2's auto-mask: keep a pixel of i only where its (min over sources) warped error is
        below its (min over sources) unwarped error; per pair when min over sources is off.
        ``imgs`` [B, V, 3, h', w']: every view at the loss resolution."""
        B, P, M = res.shape
        with torch.no_grad():
            ident = pair_identity_residuals(imgs, [p[0] for p in pairs], [p[1] for p in pairs], self.ph.ssim_weight)  # [B, P, M]
            id_mask = ok[..., None].expand(B, P, M)
            if img_ok is not None:
                id_mask = id_mask & img_ok[0].reshape(B, P, M) & img_ok[1].reshape(B, P, M)
        src = [p[0] for p in pairs]
        if self.ph.min_over_sources:  # per pixel of i: the best source, warped and unwarped
            (res, mask), (ident, id_mask) = min_over_sources(res, mask, src), min_over_sources(ident, id_mask, src)
        keep = auto_mask(res.detach(), mask, ident, id_mask)
        loss = masked_mean(res, keep)
        dropped = ((mask & ~keep).float().sum() / mask.float().sum().clamp(min=1.0)).detach()
        kept = keep if self.ph.min_over_sources else min_over_sources(res, keep, src)[1]
        cur = torch.tensor([s < v.num_cameras for s in sorted(set(src))], device=res.device)
        return loss, (kept[:, cur].float().sum() / (B * v.num_cameras * M)).detach(), dropped


def build_dg_losses(cfg: LossConfig, depth_bins: tuple[float, float, float]) -> DGLosses:
    """The engine's entry point: ``cfg.loss`` (and the model's depth bins) -> ``DGLosses``; a term is on
    when its λ is positive (the λ themselves are applied by ``udga.losses.objective``)."""
    return DGLosses(depth_bins, overlap=cfg.overlap_weight > 0, photometric=cfg.photometric_weight > 0,
                    overlap_config=cfg.overlap, photometric_config=cfg.photometric, pair_config=cfg.pairs,
                    no_overlap_policy=cfg.no_overlap_policy, self_supervised_on_unlabelled=cfg.self_supervised_on_unlabelled)
