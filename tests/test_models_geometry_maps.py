"""The DepthNet's geometry maps (udga/models/geometry_maps.py): the road's depth along each cell's ray against the
renderer's true depth on every rig with image augmentation on, Plücker moments against the lifted frustum, the maps
under flip, crop and resize, and the DepthNet built with them (default: none, the BEVDepth DepthNet unchanged)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from udga.data.build import build_dataset
from udga.data.config import AugmentConfig, DataConfig, DatasetConfig
from udga.data.depth import true_depth_cells
from udga.data.synthetic import generate
from udga.models.geometry_maps import GEOMETRY_MAPS, geometry_channels, geometry_maps
from udga.models.view_transform import LiftSplat, focal_depth_scale

RIGS = ("lyft", "nusc", "nusc_height", "nusc_pitch", "waymo")
INPUT, S, FAR = (64, 128), 8, 60.0


@pytest.fixture(scope="module")
def roots(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("geo")
    return generate(str(out), list(RIGS), scenes=2, frames=1, seed=0, width=256, height=144, save_depth=True)["roots"]


def maps_of(sample: dict, names=("ground_depth",), scale=None, frame=None) -> torch.Tensor:
    return geometry_maps(names, sample["intrinsics"][None], sample["img_aug"][None], sample["cam2ego"][None], INPUT,
                         (INPUT[0] // S, INPUT[1] // S), FAR, scale, frame)[0]


def road_matches(ground: torch.Tensor, true: np.ndarray, where: tuple) -> tuple[int, int]:
    """One camera's ground-depth map ``[2, h, w]`` (depth / FAR, below-horizon channel) against the true depth
    ``[h, w]`` of its cells within 30 m: (cells where the map is the true depth within 1 %, such cells in all). Asserts
    that nothing lies beyond the road along a ray below the horizon (objects stand on it); 5 %: at a depth edge the
    true depth is the nearest stored pixel's, up to half a pixel away, where the road's depth changes fast near the
    horizon. ``where`` names the camera in the assertion."""
    road = ground[0].numpy() * FAR
    valid = (ground[1].numpy() > 0) & (true > 0) & (road < 0.5 * FAR)
    within = np.abs(road - true) <= 0.01 * true
    assert np.all(within[valid] | (true[valid] < 1.05 * road[valid])), where
    return int(within[valid].sum()), int(valid.sum())


@pytest.mark.parametrize("rig", RIGS)
def test_the_ground_depth_is_the_true_depth_of_the_road(roots, rig) -> None:
    """Within 30 m, true depth never lies beyond the road along a ray below the horizon (objects stand on it); on the
    road cells (most of them) it equals the map within 1 %. Image augmentation (resize, crop, flip, rotation) is on;
    without it, no cell's true depth exceeds the map by more than 1 %. Under focal normalisation the map holds the
    road's depth times k."""
    aug = AugmentConfig(resize_range=(0.9, 1.2), rotation=(-5, 5), flip=True)
    cfg = DataConfig(source=DatasetConfig(format="nuscenes", root=roots[rig]), input_size=INPUT, augment=aug)
    ds = build_dataset(cfg, "source", "train", train=True, depth_stride=S)
    matched = total = 0
    for i in range(len(ds)):
        s, fr = ds[i], ds.frames[i % len(ds.frames)]
        g = maps_of(s)
        for n, cam in enumerate(fr.cameras):
            true = true_depth_cells(np.load(cam.image_path.replace("/samples/", "/depth/").rsplit(".", 1)[0] + ".npz")["depth"],
                                    s["img_aug"][n].numpy(), INPUT, S)
            m, t = road_matches(g[n], true, (rig, cam.name))
            matched, total = matched + m, total + t
    assert total > 200 and matched > 0.5 * total, (rig, matched, total)
    plain = build_dataset(cfg, "source", "val", train=False, depth_stride=S)
    s, fr = plain[0], plain.frames[0]
    g = maps_of(s)
    for n, cam in enumerate(fr.cameras):
        true = true_depth_cells(np.load(cam.image_path.replace("/samples/", "/depth/").rsplit(".", 1)[0] + ".npz")["depth"],
                                s["img_aug"][n].numpy(), INPUT, S)
        valid = (g[n, 1].numpy() > 0) & (true > 0) & (g[n, 0].numpy() < 0.5)
        assert np.all(true[valid] <= 1.01 * g[n, 0].numpy()[valid] * FAR), (rig, cam.name)
    k = focal_depth_scale(s["intrinsics"][None], s["img_aug"][None], 100.0)
    scaled = maps_of(s, scale=k)[..., 0, :, :]
    expect = torch.clamp(g[:, 0] * k[0, :, None, None], max=1.0)
    assert torch.allclose(scaled, expect, atol=1e-5)


def test_a_plucker_moment_is_the_same_for_every_point_of_the_ray() -> None:
    """Every frustum point of a cell, at every depth bin (the lift's own geometry), gives that cell's moment p x d
    and lies along its direction from the camera centre."""
    g = torch.Generator().manual_seed(0)
    K = torch.tensor([[80.0, 0, 64], [0, 80, 32], [0, 0, 1]]).expand(1, 2, 3, 3)
    R = torch.linalg.qr(torch.randn(2, 3, 3, generator=g))[0]
    cam2ego = torch.eye(4).repeat(1, 2, 1, 1)
    cam2ego[0, :, :3, :3], cam2ego[0, :, :3, 3] = R * torch.linalg.det(R)[:, None, None], torch.tensor([[1.0, 0.5, 1.6], [-0.3, 2.0, 1.9]])
    img_aug = torch.tensor([[0.9, 0.05, 3.0], [-0.05, 0.9, -2.0], [0, 0, 1]]).expand(1, 2, 3, 3)
    lift = LiftSplat((INPUT[0] // S, INPUT[1] // S), S, (1.0, 60.0, 0.5), 51.2, 0.8, (-5.0, 3.0))
    pts = lift.get_geometry(K, cam2ego, img_aug, torch.eye(4)[None])[0]  # [N, D, h, w, 3] ego frame
    p = geometry_maps(("plucker",), K, img_aug, cam2ego, INPUT, (INPUT[0] // S, INPUT[1] // S), FAR)[0]  # [N, 6, h, w]
    d, m = p[:, :3].permute(0, 2, 3, 1), p[:, 3:].permute(0, 2, 3, 1)  # [N, h, w, 3]
    moment = torch.cross(pts, d[:, None].expand_as(pts), dim=-1)
    assert torch.allclose(moment, m[:, None].expand_as(moment), atol=2e-4)
    along = pts - cam2ego[0, :, None, None, None, :3, 3]
    assert torch.allclose(torch.nn.functional.normalize(along, dim=-1), d[:, None].expand_as(along), atol=1e-5)
    assert torch.allclose(d.norm(dim=-1), torch.ones(()), atol=1e-6)


def _scene() -> tuple[torch.Tensor, torch.Tensor]:
    """A camera looking forward and 8 degrees down, 1.6 m above the road: K [1, 1, 3, 3], cam2ego [1, 1, 4, 4]."""
    a = math.radians(8.0)
    look = torch.tensor([[0.0, -math.sin(a), math.cos(a)], [-1.0, 0, 0], [0.0, -math.cos(a), -math.sin(a)]])  # cam -> ego
    cam2ego = torch.eye(4)
    cam2ego[:3, :3], cam2ego[:3, 3] = look, torch.tensor([1.5, 0.0, 1.6])
    K = torch.tensor([[70.0, 0, 63.5], [0, 70, 31.5], [0, 0, 1]])
    return K.view(1, 1, 3, 3), cam2ego.view(1, 1, 4, 4)


def _all(K, aug, cam2ego) -> torch.Tensor:
    return geometry_maps(tuple(GEOMETRY_MAPS), K, aug.view(1, 1, 3, 3), cam2ego, INPUT, (INPUT[0] // S, INPUT[1] // S), FAR)[0, 0]


def test_the_maps_follow_flip_crop_and_resize() -> None:
    """A flipped input's cell (r, w-1-c), a crop's (r - dr, c - dc) and a 2x resize's (2r, 2c) see the ray of the plain
    input's cell (r, c): the same ground depth and Plücker ray; the inverse focal lengths follow the resize only."""
    K, cam2ego = _scene()
    plain = _all(K, torch.eye(3), cam2ego)  # [10, h, w]
    h, w = plain.shape[-2:]
    flip = torch.tensor([[-1.0, 0, INPUT[1] - 1], [0, 1, 0], [0, 0, 1]])
    assert torch.allclose(_all(K, flip, cam2ego).flip(-1), plain, atol=1e-5)
    dr, dc = 2, 3
    crop = torch.tensor([[1.0, 0, -dc * S], [0, 1, -dr * S], [0, 0, 1]])
    assert torch.allclose(_all(K, crop, cam2ego)[:, : h - dr, : w - dc], plain[:, dr:, dc:], atol=1e-5)
    shift = -(S - 1) / 2  # the 2x resize that puts every other input cell centre on a plain one
    resize = torch.tensor([[2.0, 0, shift], [0, 2, shift], [0, 0, 1]])
    big = _all(K, resize, cam2ego)
    rows, cols = slice(0, h, 2), slice(0, w, 2)
    keep = [0, 1, *range(4, 10)]  # ground depth, validity, Plücker
    assert torch.allclose(big[keep][:, rows, cols], plain[keep][:, : h // 2, : w // 2], atol=1e-5)
    assert torch.allclose(big[2:4], plain[2:4] / 2, atol=1e-6)  # W / fx' with fx' doubled
    assert plain[1].any() and not plain[1].all()  # the horizon crosses this camera's view


def test_the_horizon_is_far_and_invalid() -> None:
    """Cells at or above the horizon: the far end (1) and validity 0; below it, the depth rises towards the horizon."""
    K, cam2ego = _scene()
    g = _all(K, torch.eye(3), cam2ego)
    above = g[1] == 0
    assert torch.all(g[0][above] == 1.0) and torch.all(g[0][~above] <= 1.0)
    col = g[0, :, 5]
    assert torch.all(col[1:] <= col[:-1] + 1e-6)  # down the image the road comes closer


def test_the_depthnet_takes_the_maps_as_input_channels() -> None:
    from udga.models.depthnet import DepthNet

    assert geometry_channels(()) == 0 and geometry_channels(("ground_depth", "plucker")) == 8
    with pytest.raises(ValueError, match="unknown or repeated"):
        geometry_channels(("ground", "plucker"))
    base, geo = DepthNet(16, 8, 4, 10), DepthNet(16, 8, 4, 10, geometry_maps=("inverse_focal",))
    assert base.reduce[0].in_channels == 16 and geo.reduce[0].in_channels == 18
    feats, cam = torch.randn(2, 16, 4, 6), torch.randn(2, 27)
    assert geo(feats, cam, torch.randn(2, 2, 4, 6))[0].shape == (2, 10, 4, 6)
    with pytest.raises(ValueError, match="was given geometry None"):
        geo(feats, cam)
    with pytest.raises(ValueError, match=r"was given geometry \(2, 2, 4, 6\)"):
        base(feats, cam, torch.randn(2, 2, 4, 6))


def test_the_export_holds_the_maps_as_constants_and_agrees_with_pytorch(roots, tmp_path) -> None:
    """A DepthNet with all three maps exported for one calibration: the maps are one [N, G, h, w] initializer of the
    graph, and ONNX Runtime's head maps equal PyTorch's within 1e-4."""
    pytest.importorskip("onnxruntime")
    import onnx

    from udga.data.dataset import collate
    from udga.engine.build import build_model
    from udga.deploy.export import export_detector, max_difference
    from udga.engine.schema import load_config

    over = [f"data.source.root={roots['nusc_height']}", f"data.target.root={roots['nusc']}", "data.num_workers=0",
            "model.depthnet.geometry_maps=[ground_depth,inverse_focal,plucker]", "model.depth_normalization=focal",
            "model.depth_focal_constant=62"]
    cfg = load_config("configs/synthetic/lyft2nusc_dt.yaml", over)
    torch.manual_seed(0)
    model = build_model(cfg, torch.device("cpu")).eval()
    ds = build_dataset(cfg.data, "source", "val", train=False, depth_stride=cfg.model.backbone.out_stride)
    batch = collate([ds[0]])
    names = [c.name for c in ds.frames[0].cameras]
    export_detector(model, batch, cfg, names, tmp_path / "geo.onnx")
    assert max_difference(tmp_path / "geo.onnx", model, batch) <= 1e-4
    N, (h, w) = len(names), (cfg.data.input_size[0] // 8, cfg.data.input_size[1] // 8)
    shapes = [tuple(t.dims) for t in onnx.load(str(tmp_path / "geo.onnx")).graph.initializer]
    assert (N, sum(GEOMETRY_MAPS.values()), h, w) in shapes


def test_the_channel_order_is_fixed_and_a_base_with_other_maps_is_refused() -> None:
    """ground_depth and inverse_focal both have 2 channels: the maps are concatenated in one order whatever order the
    config names them in, and adapting a base trained with other maps is refused before its weights load."""
    from udga.config.errors import ConfigError
    from udga.engine.build import check_base_model
    from udga.engine.schema import load_config

    K, cam2ego = _scene()
    a = geometry_maps(("inverse_focal", "ground_depth"), K, torch.eye(3).view(1, 1, 3, 3), cam2ego, INPUT, (8, 16), FAR)
    b = geometry_maps(("ground_depth", "inverse_focal"), K, torch.eye(3).view(1, 1, 3, 3), cam2ego, INPUT, (8, 16), FAR)
    assert torch.equal(a, b)
    cfg = load_config("configs/synthetic/lyft2nusc_dt.yaml", ["model.depthnet.geometry_maps=[inverse_focal]"]).model
    base = {"model": {"depthnet": {"geometry_maps": ["ground_depth"]}}}
    with pytest.raises(ConfigError, match=r"model.depthnet.geometry_maps=\[ground_depth\]"):
        check_base_model(cfg, base, "base.pt")
    check_base_model(cfg, {"model": {"depthnet": {"geometry_maps": ["inverse_focal"]}}}, "base.pt")
