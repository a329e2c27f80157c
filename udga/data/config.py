"""The ``data`` config section (standard library only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional


@dataclass
class DatasetConfig:
    """One dataset on disk (a domain)."""

    format: Literal["nuscenes", "lyft", "waymo", "rig_log"] = "nuscenes"  # reader: nuScenes schema (nuScenes, Lyft, synthetic), Waymo v2 parquet or rig_log (docs/datasets.md)
    root: str = "data/nuscenes"  # dataset root folder
    version: str = "v1.0-trainval"  # nuScenes-schema table folder under root (Waymo: the split folder, e.g. training)
    train_split: str = "train"  # split name (official list, splits.json key) or a scene-list file
    val_split: str = "val"  # split used for evaluation
    ego_z_offset: float = 0.0  # metres added to ego-frame z so that z = 0 is the road (docs/datasets.md)
    cameras: list[str] = field(default_factory=list)  # camera channels in order; empty = all of the dataset's surround cameras
    repair_lidar: bool = False  # pad LiDAR files whose float count is not a multiple of 5 (Lyft) instead of failing
    waymo_box_component: Literal["lidar_box", "lidar_camera_synced_box"] = "lidar_box"  # Waymo box labels to read
    waymo_cache_dir: str = ""  # where Waymo JPEG bytes are extracted; empty = {root}/{version}/udga_images
    waymo_frame_step: int = 1  # keep every n-th Waymo frame (5: 10 Hz -> 2 Hz like nuScenes key frames)
    # a virtual camera at evaluation (ours, zero labels): channel -> focal length in network-input pixels; each such
    # camera's image is resampled about its principal point so that its input focal length is this one (the intrinsics
    # stay exact in img_aug; zooming out pads, img_valid says where). "*" applies to every other channel. Empty: off
    virtual_focal: dict[str, float] = field(default_factory=dict)


@dataclass
class AugmentConfig:
    """Training-time image and BEV augmentation (off at evaluation)."""

    resize_range: tuple[float, float] = (0.94, 1.25)  # random factor on the scale that makes the image cover the input
    bottom_crop: tuple[float, float] = (0.0, 0.0)  # fraction of the resized height cut from the bottom (range)
    flip: bool = True  # random horizontal image flip (p = 0.5)
    # independent: each camera flips on its own coin (BEVDepth); then in about half of the views the image shows
    # the world mirrored against the (augmented) labels. mirror_consistent: all cameras flip exactly when bev_aug
    # mirrors (an odd number of BEV flips), so every view is a real view of the augmented world (docs/differences.md)
    flip_mode: Literal["independent", "mirror_consistent"] = "independent"
    rotation: tuple[float, float] = (-5.4, 5.4)  # image rotation about its centre, degrees (range)
    bev_rotation: tuple[float, float] = (-22.5, 22.5)  # BEV rotation about ego z, degrees (the paper's "ext aug")
    bev_scale: tuple[float, float] = (0.95, 1.05)  # BEV isotropic scale (range)
    bev_flip_x: float = 0.5  # probability of mirroring x (x -> -x)
    bev_flip_y: float = 0.5  # probability of mirroring y (y -> -y)
    # the released code's "ext aug" (LyftYawAug, naug): each training frame appears this many more times per epoch, each
    # copy with its ego frame yawed by -90, 90 or 180 degrees (drawn per sample) under the BEV augmentation above; boxes,
    # extrinsics, LiDAR points and the previous frame turn with it (all through bev_aug), the images do not; 0: off
    yaw_copies: int = 0
    # camera-height augmentation (ours; udga/data/rig_height.py): each training sample's world is scaled vertically about
    # the road by a factor drawn from this range, its cameras raised or lowered with it and their images warped to
    # match (a stretch about the horizon for a level camera): exact views of a rig mounted that much higher or lower (boxes, LiDAR and the previous frame follow);
    # (1, 1): off
    height_scale: tuple[float, float] = (1.0, 1.0)


@dataclass
class FewLabelConfig:
    """How an adaptation run's few-label split of the target train set is drawn.

    The split itself is ``tools/adapt.py --split``: a fraction (``1pct`` ... ``100pct``, or a
    number in (0, 1]) drawn with these keys, or a saved token-list file (used as it is).
    """

    by: Literal["frame", "scene"] = "frame"  # draw frames, or whole scenes
    seed: int = 0  # the split is a deterministic function of this seed


@dataclass
class DataConfig:
    """Datasets, cameras and input pipeline."""

    source: DatasetConfig = field(default_factory=DatasetConfig)  # the domain pre-training learns from
    target: Optional[DatasetConfig] = None  # the domain adaptation learns from / generalisation is measured on
    train_domain: Literal["source", "target"] = "source"  # which domain the training loop reads (target for Oracle and adaptation)
    classes: list[str] = field(default_factory=lambda: ["car"])  # unified class names, in label order
    class_map: dict[str, str] = field(default_factory=lambda: {"vehicle.car": "car", "car": "car", "TYPE_VEHICLE": "car"})  # raw category -> unified class; unmapped categories are dropped
    input_size: tuple[int, int] = (256, 704)  # network input (height, width) after resize and crop; the model is built for it
    img_mean: tuple[float, float, float] = (0.485, 0.456, 0.406)  # RGB mean subtracted after scaling to [0, 1]
    img_std: tuple[float, float, float] = (0.229, 0.224, 0.225)  # RGB std divided after the mean
    box_range: tuple[float, float, float, float, float, float] = (-51.2, -51.2, -5.0, 51.2, 51.2, 3.0)  # keep boxes whose centre is in (xmin, ymin, zmin, xmax, ymax, zmax), augmented ego frame
    min_lidar_pts: int = 1  # drop training boxes with fewer LiDAR points (boxes with unknown count -1 are kept)
    augment: AugmentConfig = field(default_factory=AugmentConfig)  # training augmentation
    load_prev: bool = False  # also load the previous key frame (temporal pairs for the photometric loss)
    # decode JPEGs at 1/2, 1/4 or 1/8 of their size (OpenCV IMREAD_REDUCED_COLOR_*) where the resize still shrinks the
    # decoded image, and shrink the rest bilinearly where the factor is >= 1/2 (area filter below): the same geometry
    # (img_aug, intrinsics), pixels within about a level of full decode + area resize, faster loading (docs/benchmarks.md).
    # On in the real configs (configs/tasks), off in the synthetic ones (their result tables were made without it)
    reduced_decode: bool = False
    # camera-height normalisation (ours; udga/data/rig_height.py): each frame's world is scaled vertically about the road
    # so that its rig's mean camera height is this many metres, every camera raised or lowered with it and its image
    # warped to match (exact for the bird's-eye view); predictions are scaled back. Set it to the source rig's height
    # to leave the source images as they are. null = off
    camera_height: Optional[float] = None
    few_label: FewLabelConfig = field(default_factory=FewLabelConfig)  # how tools/adapt.py --split draws the few-label split
    batch_size: int = 1  # samples per step per process
    num_workers: int = 2  # DataLoader worker processes
    # folder of the nuScenes-schema readers' frame-index cache (udga/data/formats/index_cache.py): an entry per table
    # folder, rebuilt when a table's size or mtime changes; "" = $UDGA_INDEX_CACHE, else ~/.cache/udga/index; "off" = none
    index_cache: str = ""
    skip_missing: bool = False  # skip frames with missing/corrupt files (logged per process, dataset.skipped) instead of failing; evaluation drops them up front, never substitutes
