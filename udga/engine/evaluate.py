"""Model-mode evaluation: predict over a val split (sharded over ranks), gather, export the
nuScenes results JSON and score it with ``udga.evaluation`` (the same scorer as results mode).

``model.predict`` returns boxes in the key-frame ego frame (it undoes ``bev_aug``); the GT
and the poses come from the same reader with the same options, so both live in one frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset, Subset

from udga.adapters.bank import AdapterBank
from udga.adapters.checkpoint import load_adapter_state_dict, load_bnstats_state_dict
from udga.data.build import build_dataloader, build_dataset
from udga.data.dataset import collate
from udga.data.rig_height import unscale_boxes
from udga.engine.build import build_model, check_consistency
from udga.engine.checkpoint import CheckpointError, load_checkpoint, load_model_state
from udga.engine.distributed import DistContext, all_gather_objects, cleanup_distributed, init_distributed
from udga.engine.rig_bank import ResidentBank, route_frames
from udga.engine.schema import load_config
from udga.engine.trainer import move_to_device
from udga.engine.workdir import resolve_work_dir
from udga.evaluation.boxes import FrameBoxes, frames_from_records, scenes_from_records
from udga.evaluation.depth import DEPTH_KEYS, DepthSums, depth_frame_sums
from udga.evaluation.metrics import build_protocol
from udga.evaluation.results_io import export_results
from udga.evaluation.runner import BootstrapSettings, score
from udga.utils import get_logger
from udga.utils.files import sha256_file, write_json

logger = get_logger(__name__)

__all__ = ["predictions_to_frames", "predict_dataset", "evaluate_predictions", "EvalSet", "Predictions", "summary_line",
           "ModelSet"]


def _to_numpy(x: Any) -> np.ndarray:
    return x.detach().float().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def predictions_to_frames(dets: Sequence[Mapping[str, Any]], batch: Mapping[str, Any],
                          classes: Sequence[str]) -> dict[str, FrameBoxes]:
    """``model.predict`` output, per sample ``{"boxes" [M, 7], "scores" [M], "labels" [M]}`` in the
    key-frame ego frame -> ``{frame_id: FrameBoxes}`` in the real ego frame (a height-normalised sample's boxes
    scaled back, :func:`udga.data.rig_height.unscale_boxes`; velocities unknown: NaN)."""
    out = {}
    for b, det in enumerate(dets):
        boxes = unscale_boxes(_to_numpy(det["boxes"]), float(batch["meta"][b].get("height_scale", 1.0)))
        labels = _to_numpy(det["labels"]).astype(np.int64).reshape(-1)
        out[batch["meta"][b]["frame_id"]] = FrameBoxes(boxes, [classes[int(k)] for k in labels],
                                                       _to_numpy(det["scores"]).reshape(-1))
    return out


class _Shard(torch.utils.data.Sampler):
    """Indices ``rank, rank + world, ...`` of the first ``limit`` frames (no padding, no repeats)."""

    def __init__(self, length: int, rank: int, world: int) -> None:
        self.indices = list(range(rank, length, world))

    def __iter__(self):
        return iter(self.indices)

    def __len__(self) -> int:
        return len(self.indices)


@dataclass
class Predictions:
    """What a model produced over one split: boxes per frame and, with depth metrics, per-frame depth sums."""

    boxes: dict[str, FrameBoxes]
    depth: dict[str, DepthSums]


def _depth_sums(preds: Mapping[str, Any], batch: Mapping[str, Any], depth_range: tuple[float, float]) -> dict[str, DepthSums]:
    """Per sample of the batch: expected depth and distribution against ``lidar_depth`` (udga.evaluation.depth)."""
    expected, probs, lidar = (_to_numpy(x) for x in (preds["depth"], preds["depth_probs"], batch["lidar_depth"]))
    return {batch["meta"][b]["frame_id"]: depth_frame_sums(expected[b], probs[b], lidar[b], depth_range)
            for b in range(expected.shape[0])}


@torch.no_grad()
def predict_dataset(model: nn.Module, dataset: Dataset, collate_fn: Optional[Callable], ctx: DistContext,
                    classes: Sequence[str], batch_size: int = 1, num_workers: int = 0, max_frames: Optional[int] = None,
                    depth_range: Optional[tuple[float, float]] = None,
                    probe: Optional[Callable[[dict], dict]] = None) -> Predictions:
    """Run the model over ``dataset`` (each rank its shard, in fp32) and gather every rank's frames.

    With ``depth_range`` (dmin, dmax of the depth bins) and a model whose predictions hold
    ``depth`` and ``depth_probs``, the per-frame depth sums against the batch's LiDAR depth are kept too.
    ``probe``: a function of the batch the model sees instead of it (one of ``PROBES``); the GT is untouched.
    """
    length = len(dataset) if max_frames is None else min(len(dataset), max_frames)
    subset = torch.utils.data.Subset(dataset, range(length))
    loader = build_dataloader(subset, batch_size, num_workers, sampler=_Shard(length, ctx.rank, ctx.world_size),
                              collate_fn=collate_fn)
    was_training = model.training
    model.eval()
    boxes: dict[str, FrameBoxes] = {}
    depth: dict[str, DepthSums] = {}
    for batch in loader:
        batch = move_to_device(batch, ctx.device)
        if probe is not None:
            batch = probe(batch)
        preds = model(batch)
        dets = model.predict(batch, preds)
        boxes.update(predictions_to_frames(dets, batch, classes))
        if depth_range is not None and "depth_probs" in preds and "lidar_depth" in batch:
            depth.update(_depth_sums(preds, batch, depth_range))
    model.train(was_training)
    merged = Predictions({}, {})
    for part in all_gather_objects(Predictions(boxes, depth)):
        merged.boxes.update(part.boxes)
        merged.depth.update(part.depth)
    return merged


def _each_view(batch: dict, fn: Callable[[dict], dict]) -> dict:
    """``fn`` applied to the batch's views and to its previous frame's (``batch["prev"]``), when it has one."""
    out = fn(batch)
    if isinstance(batch.get("prev"), dict):
        out["prev"] = fn(batch["prev"])
    return out


def _zero_images(batch: dict) -> dict:
    """The model sees black images (the previous frame's too): what it scores from its box prior alone."""
    return _each_view(batch, lambda v: {**v, **({"imgs": torch.zeros_like(v["imgs"])} if "imgs" in v else {})})


def _roll_cameras(batch: dict) -> dict:
    """Each camera's image paired with the previous camera's intrinsics and extrinsics (camera ``n`` gets
    ``n - 1``'s, the previous frame's too): what the geometry is worth."""
    return _each_view(batch, lambda v: {**v, **{k: v[k].roll(1, 1) for k in ("intrinsics", "cam2ego") if k in v}})


PROBES: dict[str, Callable[[dict], dict]] = {  # tools/eval.py --probe: input ablations of a trained model
    "zero_images": _zero_images, "roll_cameras": _roll_cameras,
}


class EvalSet:
    """One evaluated split: its dataset (for the model), GT, poses and scene ids (for the scorer)."""

    def __init__(self, name: str, dataset: Dataset, gt: Mapping[str, FrameBoxes], poses: Mapping[str, np.ndarray],
                 scenes: Mapping[str, str]) -> None:
        self.name, self.dataset, self.gt, self.poses, self.scenes = name, dataset, gt, poses, scenes


def evaluate_predictions(preds: Predictions, eval_set: EvalSet, protocol: Any, out_dir: str | os.PathLike,
                         tag: str, dt: Optional[str] = None, oracle: Optional[str] = None,
                         extra: Optional[Mapping[str, Any]] = None, allow_protocol_mismatch: bool = False,
                         bootstrap: Optional[BootstrapSettings] = None, depth_bins: int = 0) -> dict[str, Any]:
    """Write ``<out_dir>/results_<tag>.json`` (nuScenes results, global frame) and score it.

    The GT is restricted to the predicted frames (``train.eval_max_frames`` evaluates a prefix).
    The depth metrics (over ``depth_bins`` bins) and the scene-bootstrap intervals are added when
    ``preds`` holds depth sums and ``bootstrap`` draws. Returns the metrics dict (also written to
    ``<out_dir>/metrics_<tag>.json``).
    """
    out_dir = Path(out_dir)
    results_path = out_dir / f"results_{tag}.json"
    poses = {fid: eval_set.poses[fid] for fid in preds.boxes}
    export_results(preds.boxes, poses, results_path)
    gt = {fid: eval_set.gt[fid] for fid in preds.boxes}
    info = {"results": str(results_path), "domain": eval_set.name, **(extra or {})}
    frames = getattr(eval_set.dataset, "frames", None)
    if frames:  # the camera order of the per-camera depth metrics (depth_median_ratio)
        info["cameras"] = [c.name for c in frames[0].cameras]
    return score(preds.boxes, gt, protocol, dt=dt, oracle=oracle, out=out_dir / f"metrics_{tag}.json", extra=info,
                 allow_protocol_mismatch=allow_protocol_mismatch, scenes=eval_set.scenes, depth=preds.depth,
                 depth_bins=depth_bins, bootstrap=bootstrap)


def build_eval_sets(cfg: Any, domains: Sequence[str], split: str = "val") -> list[EvalSet]:
    """``split`` (``val``: each domain's configured val split) of each domain, with GT and poses.

    The GT comes from the dataset's own frame records (``data.class_map`` maps categories),
    so model mode and a results-mode run over the same split score the same frames.
    """

    sets = []
    for domain in domains:
        if domain not in ("source", "target"):
            raise ValueError(f"evaluation domain must be 'source' or 'target', got {domain!r}")
        if getattr(cfg.data, domain) is None:
            raise ValueError(f"evaluation on '{domain}' was requested but data.{domain} is not configured")
        dataset = build_dataset(cfg.data, domain, split, train=False, depth_stride=cfg.model.backbone.out_stride)
        gt, poses = frames_from_records(dataset.frames, dict(cfg.data.class_map))
        sets.append(EvalSet(domain, dataset, gt, poses, scenes_from_records(dataset.frames)))
    return sets


SUMMARY_KEYS = ("nds_star", "mAP", "mATE", "mASE", "mAOE", "mAOE_pi", "closed_gap", "num_frames", *DEPTH_KEYS)


def _eval_options(cfg: Any) -> dict[str, Any]:
    """The scorer's options from the config: bootstrap settings and the depth-bin range and count."""
    dmin, dmax, step = cfg.model.depth_bins
    use_depth = bool(cfg.eval.depth_metrics)
    return {"bootstrap": BootstrapSettings.from_config(cfg.eval), "depth_range": (dmin, dmax) if use_depth else None,
            "depth_bins": int(round((dmax - dmin) / step))}


def summary_line(m: Mapping[str, Any]) -> str:
    """One log line of a metrics dict: the summary keys, with the NDS* interval when there is one."""
    parts = [f"{k} {m[k]:.4f}" for k in SUMMARY_KEYS if k in m and k != "num_frames"]
    ci = m.get("bootstrap", {}).get("intervals", {}).get("nds_star")
    return " ".join(parts) + (f" nds_star_ci [{ci[0]:.4f}, {ci[1]:.4f}]" if ci else "")


def make_evaluate_fn(cfg: Any, ctx: DistContext, work_dir: Path, sets: Sequence[EvalSet],
                     max_frames: Optional[int]) -> Callable[[nn.Module, int], dict]:
    """``(model, step) -> {domain: summary}`` for the trainer: predict on every rank, score on rank 0.

    Rank 0 writes ``eval/results_<domain>_<step>.json``, ``eval/metrics_<domain>_<step>.json`` and
    the latest ``metrics_<domain>.json`` in the work dir (usable as ``--dt`` / ``--oracle``).
    """

    protocol = build_protocol(cfg.eval)
    opts = _eval_options(cfg)

    def evaluate_fn(model: nn.Module, step: int) -> dict:
        summary = {}
        for es in sets:
            preds = predict_dataset(model, es.dataset, collate, ctx, cfg.data.classes, cfg.data.batch_size,
                                    cfg.data.num_workers, max_frames, depth_range=opts["depth_range"])
            if ctx.is_main:
                m = evaluate_predictions(preds, es, protocol, Path(work_dir) / "eval", f"{es.name}_{step:07d}",
                                         extra={"step": step}, bootstrap=opts["bootstrap"], depth_bins=opts["depth_bins"])
                write_json(m, Path(work_dir) / f"metrics_{es.name}.json")
                summary[es.name] = {k: m[k] for k in SUMMARY_KEYS if k in m}
                logger.info("eval step %d %s: %s", step, es.name, summary_line(m))
        return all_gather_objects(summary)[0]
    return evaluate_fn


def is_adapter_state(state: Mapping[str, Any]) -> bool:
    """An adapter-only state: the adapters package's format (``udga-adapters-v1``)."""
    return isinstance(state, Mapping) and str(state.get("format", "")).startswith("udga-adapters")


def is_bnstats_state(state: Mapping[str, Any]) -> bool:
    """A statistics-only file of ``udga.adapters.recal`` (``udga-bnstats-v1``)."""
    return isinstance(state, Mapping) and str(state.get("format", "")).startswith("udga-bnstats")


def load_for_eval(model: nn.Module, ckpt: Mapping[str, Any], path: str, base: Optional[str],
                  no_adapters: bool, default_base: Optional[str] = None,
                  ignore_base_mismatch: bool = False) -> dict[str, Any]:
    """Load a full checkpoint, a base + adapter checkpoint or a base + recalibrated BatchNorm statistics
    (``--no-adapters``: the base alone, its own statistics).

    An adapter checkpoint is an adapters-package file (``adapter.pt``) or an adaptation run's
    ``latest.pt``; its base is ``base``, else the run's stored ``train.init_checkpoint``, else
    ``default_base`` (the evaluated config's ``train.init_checkpoint``). Adapters trained on
    another base are refused unless ``ignore_base_mismatch`` (then a warning). Returns what was loaded.
    """

    if is_bnstats_state(ckpt):  # recalibrated statistics only (tools/recalibrate.py): the base with them
        if not (base or default_base):
            raise CheckpointError(f"{path} holds BatchNorm statistics only; pass --base with the checkpoint they were made for")
        base = base or default_base
        load_model_state(model, load_checkpoint(base), base)
        if not no_adapters:
            load_bnstats_state_dict(model, ckpt, base, ignore_base_mismatch)
        return {"checkpoint": str(path), "base": str(base), "recalibrated": not no_adapters, "adapters": False}
    state = ckpt if is_adapter_state(ckpt) else ckpt.get("model", ckpt)
    if not is_adapter_state(state):
        if no_adapters:
            logger.warning("--no-adapters: %s holds a whole model without adapters; evaluating it as it is", path)
        load_model_state(model, ckpt, path)
        return {"checkpoint": str(path), "adapters": False}
    stored = ckpt.get("config") if not is_adapter_state(ckpt) else None  # adapter.pt's config is the adapters'
    base = base or (stored or {}).get("train", {}).get("init_checkpoint") or default_base
    if not base:
        raise CheckpointError(f"{path} holds adapters only; pass --base with the base checkpoint it was trained on")
    load_model_state(model, load_checkpoint(base), base)
    if not no_adapters:
        load_adapter_state_dict(model, state, base_checkpoint=base, ignore_base_mismatch=ignore_base_mismatch)
    return {"checkpoint": str(path), "base": str(base), "adapters": not no_adapters}


CHECKPOINT_ROUTE, BASE_ROUTE = "checkpoint", "base"  # the model names of frames not run by a bank adapter


class ModelSet:
    """The models of one run, each built and loaded once: the checkpoint's, or the base and a bank's adapters.

    Args:
        cfg: the run config (the model is built for it).
        checkpoint: a whole model, or an adapter checkpoint with ``base``; with ``bank``, the base itself.
        base: the base of an adapter checkpoint, or (with ``bank``) the base when ``checkpoint`` is not given.
        bank: a folder of ``adapter.pt`` files with rig fingerprints (:class:`udga.adapters.bank.AdapterBank`).
        no_adapters: the checkpoint's base without its adapters (not with ``bank``).
    """

    def __init__(self, cfg: Any, device: torch.device, checkpoint: Optional[str], base: Optional[str] = None,
                 bank: Optional[str] = None, ignore_base_mismatch: bool = False, no_adapters: bool = False) -> None:
        self.cfg, self.device, self.ignore, self.no_adapters = cfg, device, ignore_base_mismatch, no_adapters
        self.bank: Optional[AdapterBank] = None
        self._models: dict[str, nn.Module] = {}
        self.info: dict[str, dict[str, Any]] = {}  # model name -> what load_for_eval loaded
        if bank is not None and no_adapters:
            raise ValueError("--bank chooses adapters per rig; --no-adapters is the base alone (--checkpoint BASE)")
        for path in (checkpoint, base):
            if path and not Path(path).is_file():
                raise CheckpointError(f"checkpoint not found: {path}")
        if bank is None:
            if not checkpoint:
                raise CheckpointError("a checkpoint is needed (--checkpoint, or --bank with --base)")
            self._sources = {CHECKPOINT_ROUTE: (checkpoint, base)}
            return
        base_path = base or checkpoint
        if base and checkpoint:
            raise ValueError("with --bank, give the base model once: --checkpoint BASE.pt or --base BASE.pt")
        if not base_path:
            raise CheckpointError("--bank needs the base model: --checkpoint BASE.pt (or --base BASE.pt)")
        if is_adapter_state(load_checkpoint(base_path)):
            raise CheckpointError(f"{base_path} holds adapters only; with --bank, --checkpoint is the base model")
        self.bank = AdapterBank(bank, sha256_file(base_path))
        self._sources = {BASE_ROUTE: (base_path, None), **{e.name: (str(e.path), base_path) for e in self.bank.entries}}
        self._resident: Optional[ResidentBank] = None  # one base for the whole bank, the adapters swapped in

    def get(self, name: str) -> nn.Module:
        """The model ``name`` (``checkpoint``, ``base`` or a bank entry), in eval mode on the device. A bank's
        models share one resident base (:class:`udga.engine.rig_bank.ResidentBank`): the model returned for an
        entry holds that entry's adapters until another entry of the same adapter config is asked for."""
        if self.bank is not None:
            if self._resident is None:
                self._resident = ResidentBank(self.cfg, self.device, self._sources[BASE_ROUTE][0], self.bank, self.ignore)
            path, base = self._sources[name]
            self.info[name] = {"checkpoint": path, **({"base": base, "adapters": True} if base else {"adapters": False})}
            return self._resident.get(None if name == BASE_ROUTE else name)
        if name not in self._models:
            path, base = self._sources[name]
            model = build_model(self.cfg, torch.device("cpu"), init=False)
            self.info[name] = load_for_eval(model, load_checkpoint(path), path, base, self.no_adapters,
                                            self.cfg.train.init_checkpoint, self.ignore)
            logger.info("model %s: %s", name, self.info[name])
            self._models[name] = model.to(self.device).eval()
        return self._models[name]

    def describe(self) -> dict[str, Any]:
        """What the run loads, for the metrics files: the checkpoint's load record, or the base and the bank."""
        if self.bank is None:
            self.get(CHECKPOINT_ROUTE)
            return dict(self.info[CHECKPOINT_ROUTE])
        return {"checkpoint": self._sources[BASE_ROUTE][0], "bank": str(self.bank.root), "rigs": list(self.bank.names())}

    def routes(self, frames: Sequence[Any], where: str, strict: bool) -> list[str]:
        """The model name of each frame: the bank's rig match, or the one checkpoint."""
        if self.bank is None:
            return [CHECKPOINT_ROUTE] * len(frames)
        names = [BASE_ROUTE] * len(frames)
        for name, idx in route_frames(frames, self.bank, self.cfg.data.input_size, strict, where).items():
            for i in idx:
                names[i] = name or BASE_ROUTE
        return names


def predict_routed(models: ModelSet, es: EvalSet, ctx: DistContext, strict: bool = False,
                   **options: Any) -> tuple[Predictions, dict[str, int]]:
    """:func:`predict_dataset` of each model of ``models`` on its frames of ``es`` (one model without a
    bank); ``options`` go to it. Returns the merged predictions and the frame count per model."""
    groups: dict[str, list[int]] = {}
    for i, name in enumerate(models.routes(es.dataset.frames, es.name, strict)):
        groups.setdefault(name, []).append(i)
    cfg, merged = models.cfg, Predictions({}, {})
    for name, idx in groups.items():
        part = predict_dataset(models.get(name), Subset(es.dataset, idx), collate, ctx, cfg.data.classes,
                               cfg.data.batch_size, cfg.data.num_workers, **options)
        merged.boxes.update(part.boxes)
        merged.depth.update(part.depth)
    return merged, {k: len(v) for k, v in groups.items()}


def evaluate_checkpoint(config: str, checkpoint: str, overrides: Sequence[str] = (), split: str = "val",
                        domains: Optional[Sequence[str]] = None, out_dir: Optional[str] = None,
                        dt: Optional[str] = None, oracle: Optional[str] = None, no_adapters: bool = False,
                        base: Optional[str] = None, ignore_base_mismatch: bool = False,
                        allow_protocol_mismatch: bool = False, probe: Optional[str] = None,
                        bank: Optional[str] = None, strict: bool = False) -> dict[str, Any]:
    """Model mode of ``tools/eval.py``: predict with ``checkpoint`` on each domain's ``split``,
    write ``results_<domain>.json`` + ``metrics_<domain>.json`` + ``metrics.json`` into ``out_dir``
    (default: ``<work dir>/eval_<split>[_no_adapters]``, the config's ``train.work_dir`` or its default
    ``work_dirs/<config stem>``: never beside the checkpoint, which may be a shipped file) and
    return ``{domain: metrics}``.

    Closed Gap (``dt`` and ``oracle`` metrics files, target-domain) is added to the target.
    ``probe`` (a name of ``PROBES``): score the model on altered inputs (default out dir ``eval_<split>_<probe>``).
    ``bank``: a folder of adapter checkpoints keyed by rig (``checkpoint`` is then the base): each frame runs
    with the adapter of its rig, an unknown rig with the base and a warning (``strict``: an error).
    """
    if probe is not None and probe not in PROBES:
        raise ValueError(f"unknown probe {probe!r}; known: {sorted(PROBES)}")

    cfg = load_config(config, overrides)
    check_consistency(cfg, training=False)
    ctx = init_distributed(cfg.train.device, cfg.train.dist_backend)
    try:
        models = ModelSet(cfg, ctx.device, checkpoint, base, bank, ignore_base_mismatch, no_adapters)
        info = models.describe()
        domains = list(domains or [d for d in ("source", "target") if getattr(cfg.data, d) is not None])
        suffix = ("_no_adapters" if no_adapters else "") + (f"_{probe}" if probe else "")
        out = Path(out_dir) if out_dir else resolve_work_dir(cfg, config) / f"eval_{split}{suffix}"
        if probe:
            info = {**info, "probe": probe}
        protocol, results, opts = build_protocol(cfg.eval), {}, _eval_options(cfg)
        for es in build_eval_sets(cfg, domains, split):
            preds, counts = predict_routed(models, es, ctx, strict, depth_range=opts["depth_range"],
                                           probe=PROBES[probe] if probe else None)
            if bank is not None:
                info = {**info, f"models_{es.name}": counts}
            if ctx.is_main:
                refs = (dt, oracle) if es.name == "target" else (None, None)
                results[es.name] = evaluate_predictions(preds, es, protocol, out, es.name, *refs, extra=info,
                                                        allow_protocol_mismatch=allow_protocol_mismatch,
                                                        bootstrap=opts["bootstrap"], depth_bins=opts["depth_bins"])
                logger.info("%s %s (%d frames): %s", es.name, split, results[es.name]["num_frames"],
                            summary_line(results[es.name]))
        if ctx.is_main:
            write_json({"split": split, **info, **{d: {k: m[k] for k in SUMMARY_KEYS if k in m}
                                                   for d, m in results.items()}}, out / "metrics.json")
        return results
    finally:
        cleanup_distributed()
