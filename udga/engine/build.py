"""Where the typed config becomes the pieces: the checks that sections agree, the model, the training set.

``check_consistency`` (class lists, loss terms the data cannot feed), ``check_data_roots``,
``build_model`` (the detector of ``cfg.model`` for ``data.input_size`` images, with the base's weights),
``check_base`` / ``split_file`` / ``few_label_active``, ``train_dataset`` (the few-label split of the
target) and ``planned_steps`` (the optimizer steps a run of a config trains). Training, adaptation, evaluation, recalibration and the drawing tools build through here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from torch import nn
from torch.utils.data import Dataset, Subset

from udga.config.errors import ConfigError
from udga.data.build import build_dataset, read_domain_frames
from udga.data.splits import resolve_few_label_split
from udga.engine.checkpoint import CheckpointError, load_checkpoint, load_model_state
from udga.models.build import build_detector
from udga.utils import get_logger

logger = get_logger(__name__)

__all__ = ["check_consistency", "check_data_roots", "build_model", "check_base", "split_file", "few_label_active",
           "train_dataset", "planned_steps", "BASE_MODEL_KEYS", "base_model_diff", "model_overrides", "check_base_model"]


def check_consistency(cfg: Any, training: bool = True) -> None:
    """Sections that must agree; each problem is a ``ValueError`` naming the keys.

    The class lists (``data.class_map``
    values, ``eval.classes``, ``eval.class_max_dist``, ``model.head.tasks`` indices against
    ``data.classes``); no depth-head loss for ``model.detector: bevformer`` (:data:`DEPTH_HEAD_KEYS`). With ``training``, also warns about loss terms the data cannot feed
    (temporal pairs without ``data.load_prev``, λ_d on a domain without LiDAR).
    """
    if cfg.data.num_workers < 0 or cfg.data.batch_size < 1:
        raise ValueError("data.batch_size must be >= 1 and data.num_workers >= 0")
    _check_classes(cfg)
    _check_detector(cfg)
    if training:
        _warn_unfed_losses(cfg)


def _check_classes(cfg: Any) -> None:
    """``data.class_map`` / ``eval`` / ``model.head.tasks`` all refer to classes of ``data.classes``."""
    classes = list(cfg.data.classes)
    bad_map = {raw: cls for raw, cls in cfg.data.class_map.items() if cls not in classes}
    if bad_map:
        raise ValueError(f"data.class_map maps {bad_map} to classes not in data.classes {classes}")
    bad_eval = [c for c in cfg.eval.classes if c not in classes]
    if bad_eval:
        raise ValueError(f"eval.classes {list(cfg.eval.classes)}: {bad_eval} not in data.classes {classes}")
    bad_dist = [c for c in cfg.eval.class_max_dist if c not in cfg.eval.classes]
    if bad_dist:
        raise ValueError(f"eval.class_max_dist names {bad_dist}, not in eval.classes {list(cfg.eval.classes)}")
    bad_task = [i for task in cfg.model.head.tasks for i in task if not 0 <= i < len(classes)]
    if bad_task:
        raise ValueError(f"model.head.tasks {cfg.model.head.tasks}: indices {bad_task} outside data.classes "
                         f"{classes} (0..{len(classes) - 1})")


# keys that need the BEVDepth depth head (preds["depth"]): L_d, L_ov, L_p and the temporal depth of L_ov
DEPTH_HEAD_KEYS = ("loss.depth_weight", "loss.overlap_weight", "loss.photometric_weight", "model.prev_depth")


def _check_detector(cfg: Any) -> None:
    """``model.detector: bevformer`` has no depth head: every key of :data:`DEPTH_HEAD_KEYS` must be off (UDGA on
    BEVFormer uses the detection loss only, the paper's appendix)."""
    if cfg.model.detector != "bevformer":
        return
    on = [key for key in DEPTH_HEAD_KEYS if _config_value(cfg, key)]
    if on:
        raise ValueError(f"model.detector=bevformer has no depth head (no preds['depth']), but {', '.join(on)} "
                         f"{'is' if len(on) == 1 else 'are'} on; set {' and '.join(f'{k}=0' for k in on)} "
                         "(UDGA on BEVFormer uses the detection loss only)")


def _config_value(cfg: Any, dotted: str) -> Any:
    section, key = dotted.split(".")
    return getattr(getattr(cfg, section), key)


def _warn_unfed_losses(cfg: Any) -> None:
    """Warnings (once, at run start) for loss terms that the configured data leaves at zero."""
    dg_on = cfg.loss.overlap_weight > 0 or cfg.loss.photometric_weight > 0
    if dg_on and cfg.loss.pairs.temporal and not cfg.data.load_prev:
        logger.warning("loss.pairs.temporal is true but data.load_prev is false: temporal pairs are off, "
                       "L_ov / L_p use the spatial (overlapping-camera) pairs only")
    domain = getattr(cfg.data, cfg.data.train_domain, None)
    if cfg.loss.depth_weight > 0 and domain is not None and domain.format in ("waymo", "rig_log"):
        logger.warning("loss.depth_weight %.3g but data.%s is format %s (no LiDAR depth maps): loss_depth will be 0",
                       cfg.loss.depth_weight, cfg.data.train_domain, domain.format)


def check_data_roots(cfg: Any) -> None:
    """Every configured domain's ``root`` exists (``--dry-run``, before anything is read).

    A missing root that was set in the config is a ``FileNotFoundError`` naming the key and
    the path; a missing *default* root (``data.<domain>`` left unset) only warns, so a config
    without data still dry-runs.
    """
    for name in ("source", "target"):
        domain = getattr(cfg.data, name)
        if domain is None or Path(domain.root).is_dir():
            continue
        where = f"data.{name}.root = {domain.root} (resolved {Path(domain.root).resolve()})"
        if domain.root == type(domain)().root:
            logger.warning("%s does not exist (the default: set data.%s.root)", where, name)
            continue
        raise FileNotFoundError(f"dataset root not found: {where}; see docs/datasets.md")


def build_model(cfg: Any, device: torch.device, init: bool = True) -> nn.Module:
    """The detector of ``cfg.model`` for ``data.input_size`` images on ``device``; with ``init``,
    ``train.init_checkpoint``'s weights."""
    model = build_detector(cfg.model, cfg.data.input_size)
    if init and cfg.train.init_checkpoint:
        path = check_base(cfg.train.init_checkpoint, cfg.train.init_config)
        ckpt = load_checkpoint(path)
        check_base_model(cfg.model, ckpt.get("config"), path)
        load_model_state(model, ckpt, str(path))
        logger.info("initial weights from %s", path)
    return model.to(device)


BASE_MODEL_KEYS = (  # model keys that change what a base's weights mean without changing their shapes
    "depth_normalization", "depth_focal_constant", "depthnet.camera_frame", "depthnet.camera_norm",
    "depthnet.geometry_maps")  # ground_depth and inverse_focal have the same 2 channels


def _canonical(value: Any) -> Any:
    """A config value as compared with a stored one: a list (YAML) or tuple as a sorted tuple (the geometry maps
    are concatenated in one fixed order, whatever order the config names them in)."""
    return tuple(sorted(value)) if isinstance(value, (list, tuple)) else value


def _dotted(tree: Any, key: str, default: Any) -> Any:
    for part in key.split("."):
        if isinstance(tree, Mapping):
            if part not in tree:
                return default
            tree = tree[part]
        else:
            tree = getattr(tree, part)
    return tree


def base_model_diff(base_model: Any, model_cfg: Any) -> dict[str, Any]:
    """``{key: the base's value}`` of each of :data:`BASE_MODEL_KEYS` where the run's ``model_cfg`` differs from the
    base's model (a stored config mapping, or a model config; a key a stored config lacks reads as its default).
    The focal constant is not compared when neither uses focal normalisation."""
    default = type(model_cfg)()
    diff = {key: _dotted(base_model, key, _dotted(default, key, None)) for key in BASE_MODEL_KEYS}
    diff = {key: have for key, have in diff.items() if _canonical(have) != _canonical(_dotted(model_cfg, key, None))}
    if diff.get("depth_normalization", model_cfg.depth_normalization) == "none" == model_cfg.depth_normalization:
        diff.pop("depth_focal_constant", None)  # unused without focal normalisation
    return diff


def model_overrides(values: Mapping[str, Any]) -> list[str]:
    """``model.<key>=<value>`` overrides of ``values`` (a list as ``[a,b]``, a float in its shortest form)."""
    fmt = lambda v: f"[{','.join(v)}]" if isinstance(v, (list, tuple)) else f"{v:g}" if isinstance(v, float) else f"{v}"  # noqa: E731
    return [f"model.{key}={fmt(value)}" for key, value in values.items()]


def check_base_model(model_cfg: Any, base_config: Optional[Mapping[str, Any]], path: str | Path) -> None:
    """The run's ``model`` agrees with the base checkpoint's on :data:`BASE_MODEL_KEYS` (:func:`base_model_diff`; a
    base without a stored config is not checked).

    Raises:
        ConfigError: a key differs (the weights would load and silently mean something else): it names each key,
            the base's value and the overrides that make the run agree.
    """
    base_model = (base_config or {}).get("model")
    if not isinstance(base_model, Mapping):
        return
    diff = base_model_diff(base_model, model_cfg)
    if diff:
        told = ", ".join(f"model.{k} {v!r} (this run: {_dotted(model_cfg, k, None)!r})" for k, v in diff.items())
        raise ConfigError(f"the base checkpoint {path} was trained with {told}: its weights would load and mean "
                          f"something else; adapt it with the base's values ({' '.join(model_overrides(diff))}) or "
                          "another base")


def check_base(path: str | Path, config: Optional[str]) -> Path:
    """The base checkpoint, or an error that says which command makes it."""
    path = Path(path)
    if not path.is_file():
        how = f"python tools/train.py {config}" if config else "the training run whose work dir holds it"
        raise CheckpointError(f"base checkpoint not found: {path}; it is made by: {how}")
    return path


def split_file(split: str) -> Optional[Path]:
    """The token-list file a few-label ``split`` names (``.json`` / ``.txt`` or an existing file), else None
    (``split`` is a fraction: ``5pct``, ``0.05``).

    Raises:
        FileNotFoundError: ``split`` has a token-list suffix but no such file exists.
    """
    path = Path(split)
    if not path.is_file() and path.suffix not in (".json", ".txt"):
        return None
    if not path.is_file():
        raise FileNotFoundError(f"few-label split file not found: {split}")
    return path


def few_label_active(cfg: Any, split: Optional[str]) -> bool:
    """Whether the training set is the few-label ``split`` of the target (a file, or a fraction below 100pct)."""
    return split is not None and cfg.data.train_domain == "target" and (split_file(split) is not None or split != "100pct")


def train_dataset(cfg: Any, work_dir: Optional[Path] = None, split: Optional[str] = None) -> Dataset:
    """The training set of ``data.train_domain``; on the target, the few-label ``split``
    (``tools/adapt.py --split``: a fraction drawn as ``data.few_label`` says, or a token-list
    file) keeps the labels of some frames (a drawn split is saved to ``<work_dir>/splits``).

    Without ``loss.self_supervised_on_unlabelled`` the unlabelled frames would add nothing to
    any term, so the set is then the labelled frames only; with it, every frame is kept and
    the unlabelled ones feed L_ov / L_p only (``batch["labelled"]`` masks L_det).
    """
    domain = cfg.data.train_domain
    if not few_label_active(cfg, split):
        return build_dataset(cfg.data, domain, "train", train=True, depth_stride=cfg.model.backbone.out_stride)
    fl, file = cfg.data.few_label, split_file(split)
    frames = read_domain_frames(cfg.data, domain, "train")
    out_dir = str(work_dir / "splits") if work_dir is not None else None
    labelled = resolve_few_label_split([f.frame_id for f in frames], [f.scene_id for f in frames], split,
                                       fl.by, fl.seed, str(file or ""), out_dir)
    dataset = build_dataset(cfg.data, domain, "train", train=True, labelled=labelled,
                            depth_stride=cfg.model.backbone.out_stride)
    if cfg.loss.self_supervised_on_unlabelled:
        return dataset
    keep = [i for i, fr in enumerate(dataset.frames) if fr.frame_id in labelled]
    logger.info("few-label training set: %d labelled of %d target frames", len(keep), len(dataset))
    return Subset(dataset, keep)


def planned_steps(cfg: Any, split: Optional[str] = None, world_size: int = 1) -> int:
    """The optimizer steps a run of ``cfg`` trains, counted as the trainer counts them: ``train.max_iters``, else
    ``train.epochs`` x the full batches of :func:`train_dataset` (``split``: an adaptation's few-label split) per
    process, over ``train.accumulate_steps``. Builds the training set's index only (no images are read)."""
    if cfg.train.max_iters:
        return int(cfg.train.max_iters)
    n = len(train_dataset(cfg, None, split))
    per_process = -(-n // world_size)  # the sampler's shard of an epoch
    return cfg.train.epochs * ((per_process // cfg.data.batch_size) // max(1, cfg.train.accumulate_steps))
