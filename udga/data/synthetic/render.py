"""Vectorised rasteriser of the synthetic world through one pinhole camera.

The ground is rendered by analytic ray/plane intersection (z = 0 in the global frame) and
a world-anchored texture lookup; every box (car bodies and cabins, pedestrians, props,
buildings, poles) by per-face convex-polygon rasterisation (``cv2.fillConvexPoly``) inside
the face's bounding rectangle, with the exact per-pixel plane depth and a z-buffer.
Depth is the camera-frame z (metres), 0 where no surface is hit (sky).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from udga.data.synthetic.textures import HAZE, MATERIALS, ground_colour_sd, object_colour_planar, set_columns, sky_colour_planar
from udga.data.synthetic.world import World
from udga.geometry import box_corners, invert_transform, project_points, rpy_to_rotmat, transform_points

__all__ = ["Primitives", "scene_primitives", "render_camera", "car_body_height", "FACES", "MAX_DEPTH", "NEAR"]

MAX_DEPTH = 200.0  # m; surfaces beyond are sky
NEAR = 0.05  # m; near clipping plane
FOG_DISTANCE = 250.0  # m; e-folding distance of the haze
# rendered faces (the bottom face lies on the road and is never seen): corner indices in
# udga.geometry.box_corners order and the outward normal in the box frame
FACES = np.array([[0, 1, 5, 4], [2, 3, 7, 6], [3, 0, 4, 7], [1, 2, 6, 5], [4, 5, 6, 7]])
FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=np.float64)


CAR_CABIN_REAR = -0.44  # rear end of a car's cabin, fraction of its length from the centre (+ is the front)
CAR_SCREEN_LENGTH = 0.10  # length of the windscreen step in front of the cabin, fraction of the car's length


def car_body_height(shape_height: np.ndarray) -> np.ndarray:
    """Body height fraction of a car (0.40-0.50 of its height) from the world's sampled value (0.50-0.62)."""
    return 0.40 + (np.asarray(shape_height) - 0.50) * (0.10 / 0.12)


@dataclass
class Primitives:
    """Renderable boxes at one instant, global frame: annotated objects (cars as body + cabin) then scenery."""

    boxes: np.ndarray  # [P, 7] (x, y, z, l, w, h, yaw) global
    owner: np.ndarray  # [P] int, index of the annotated object, -1 for scenery
    material: np.ndarray  # [P] int, MATERIALS code
    colour: np.ndarray  # [P, 3] base colour
    pattern: np.ndarray  # [P, 4] texture parameters
    reflectivity: np.ndarray  # [P] LiDAR reflectivity 0..1
    cache: dict = field(default_factory=dict, repr=False, compare=False)  # derived arrays, filled on first use


def _sub_boxes(boxes: np.ndarray, x0: np.ndarray, x1: np.ndarray, z0: np.ndarray, z1: np.ndarray, wfrac: float) -> np.ndarray:
    """Parts of boxes [K, 7]: local x from x0 to x1 (fractions of l, -0.5..0.5), z from z0 to z1
    (fractions of h above the bottom), width ``wfrac`` of w. Returns [K, 7], same frame."""
    out = boxes.copy()
    xc = (x0 + x1) / 2 * boxes[:, 3]
    out[:, 0] += xc * np.cos(boxes[:, 6])
    out[:, 1] += xc * np.sin(boxes[:, 6])
    out[:, 3] = (x1 - x0) * boxes[:, 3]
    out[:, 4] = wfrac * boxes[:, 4]
    out[:, 5] = (z1 - z0) * boxes[:, 5]
    out[:, 2] = boxes[:, 2] - boxes[:, 5] / 2 + (z0 + z1) / 2 * boxes[:, 5]
    return out


def scene_primitives(world: World, t: float) -> Primitives:
    """The world's boxes at time t (s), all inside their annotated boxes.

    A car is asymmetric front to back, so that its heading can be told from a few pixels: a
    body (the lower 40-50 %), a cabin that starts 6 % of the length from the rear (a near-vertical
    hatch) and ends 30-50 % of the length from the front (a long low bonnet), and a windscreen
    step half the cabin's height in front of it (a stepped sloped windscreen). A truck is a cargo
    box and a lower cab in front; other objects are one box each. Scenery (buildings, poles,
    trees) follows with owner -1.
    """
    objs = world.boxes_at(t)
    kinds = np.array(world.kinds)
    one = np.ones(len(objs))
    parts = []  # (object indices, boxes, material name)
    car, truck = np.nonzero(kinds == "car")[0], np.nonzero(kinds == "truck")[0]
    cl, bh = world.shape[car, 0], car_body_height(world.shape[car, 1])
    cabin_rear, cabin_front = CAR_CABIN_REAR * one[car], CAR_CABIN_REAR + cl  # fractions of l from the centre
    parts.append((car, _sub_boxes(objs[car], -0.5 * one[car], 0.5 * one[car], 0 * one[car], bh, 1.0), "car_body"))
    parts.append((car, _sub_boxes(objs[car], cabin_rear, cabin_front, bh, one[car], 0.92), "car_cabin"))
    parts.append((car, _sub_boxes(objs[car], cabin_front, cabin_front + CAR_SCREEN_LENGTH, bh, bh + 0.5 * (1 - bh), 0.92), "car_cabin"))
    parts.append((truck, _sub_boxes(objs[truck], -0.5 * one[truck], 0.22 * one[truck], 0 * one[truck], one[truck], 1.0), "truck_box"))
    parts.append((truck, _sub_boxes(objs[truck], 0.25 * one[truck], 0.5 * one[truck], 0 * one[truck], 0.82 * one[truck], 0.96), "truck_cab"))
    for kind in ("pedestrian", "cone", "barrier"):
        idx = np.nonzero(kinds == kind)[0]
        parts.append((idx, objs[idx], kind))
    boxes = [p[1] for p in parts] + [world.scenery]
    owner = [p[0] for p in parts] + [np.full(len(world.scenery), -1)]
    mat = [np.full(len(p[0]), MATERIALS[p[2]]) for p in parts] + [np.array([MATERIALS[k] for k in world.scenery_kind], dtype=np.int64)]
    colour = [world.colour[p[0]] for p in parts] + [world.scenery_colour]
    n_sc = len(world.scenery)
    rng = np.random.default_rng([world.seed, world.index, 99])
    # scenery pattern: texture offsets, window spacing (m) and storey height (m)
    pattern = [world.pattern[p[0]] for p in parts] + [np.stack(
        [rng.uniform(0, 50, n_sc), rng.uniform(0, 50, n_sc), rng.uniform(2.4, 4.0, n_sc), rng.uniform(2.8, 3.6, n_sc)], 1)]
    material = np.concatenate(mat).astype(np.int64)
    refl = np.select([material == MATERIALS["car_cabin"], material == MATERIALS["cone"], material == MATERIALS["barrier"]], [0.1, 0.9, 0.7], 0.35)
    return Primitives(np.concatenate(boxes), np.concatenate(owner).astype(np.int64), material, np.concatenate(colour).astype(np.float32),
                      np.concatenate(pattern).astype(np.float32), refl.astype(np.float32))


@functools.lru_cache(maxsize=32)
def _pixel_rays(K_key: tuple, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Planar camera-frame rays K^-1 (u, v, 1) of the pixel centres [3, H * W] float32 (z component 1)
    and their inverse norms [H * W] float32 (row-major pixel order)."""
    K = np.array(K_key).reshape(3, 3)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])  # [3, H * W]
    rays = np.linalg.inv(K) @ pix
    return np.ascontiguousarray(rays, dtype=np.float32), (1.0 / np.sqrt((rays * rays).sum(0))).astype(np.float32)


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Clip a convex polygon [V, 3] (camera frame) to z >= NEAR (Sutherland-Hodgman, one plane)."""
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ina, inb = a[2] >= NEAR, b[2] >= NEAR
        if ina:
            out.append(a)
        if ina != inb:
            f = (NEAR - a[2]) / (b[2] - a[2])
            out.append(a + f * (b - a))
    return np.array(out)


GROUND_CODE, SKY_CODE = -5, -10  # face codes (primitive * 5 + face) of the ground and the sky: code // 5 = -1, -2


def _corners(prims: Primitives) -> np.ndarray:
    """[P, 8, 3] global corners of the primitives (computed once per Primitives)."""
    if "corners" not in prims.cache:
        prims.cache["corners"] = box_corners(prims.boxes)
    return prims.cache["corners"]


def _rasterise(prims: Primitives, K: np.ndarray, T_cam_global: np.ndarray, zbuf: np.ndarray, code: np.ndarray) -> None:
    """Z-buffer every visible face of every primitive into zbuf and code (primitive * 5 + face) ([H, W]) in place."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        _rasterise_faces(prims, K, T_cam_global, zbuf, code)


def _face_list(prims: Primitives, K: np.ndarray, T_cam_global: np.ndarray, W: int, H: int) -> tuple:
    """The front faces that may show in a W x H image: (corners [P, 8, 3] camera frame, allfront [P],
    (primitive, face) pairs [F, 2], plane offsets [F], plane coefficients [F, 3], and for faces of
    primitives all in front of the camera their pixel rectangle [F, 4] and corners in it [F, 4, 2]
    (1/16 pixel fixed point)).

    A face's plane is ``n . X = offset`` (camera frame); along the pixel ray K^-1 (u, v, 1) the
    depth is offset / (a u + b v + c) with (a, b, c) = n K^-1.
    """
    corners = transform_points(T_cam_global, _corners(prims).reshape(-1, 3)).reshape(-1, 8, 3)  # [P, 8, 3] camera
    uv, z = project_points(K, corners)
    front = z > NEAR
    anyfront = front.any(1)
    allfront = front.all(1)
    umin = np.where(front, uv[..., 0], np.inf).min(1)
    umax = np.where(front, uv[..., 0], -np.inf).max(1)
    vmin = np.where(front, uv[..., 1], np.inf).min(1)
    vmax = np.where(front, uv[..., 1], -np.inf).max(1)
    outside = allfront & ((umax < -1) | (umin > W) | (vmax < -1) | (vmin > H))
    near_z = np.where(front, z, np.inf).min(1)
    keep = np.nonzero(anyfront & ~outside & (near_z < MAX_DEPTH))[0]
    yaw = prims.boxes[keep, 6]
    Rz = rpy_to_rotmat(np.zeros_like(yaw), np.zeros_like(yaw), yaw)  # [P', 3, 3] box -> global
    normals = np.einsum("fj,pij->pfi", FACE_NORMALS, T_cam_global[:3, :3] @ Rz)  # [P', 5, 3] camera frame
    offsets = np.einsum("pfi,pfi->pf", normals, corners[keep][:, FACES[:, 0]])  # plane n . X = offset
    coeffs = normals @ np.linalg.inv(K)  # [P', 5, 3]
    face_uv = uv[keep][:, FACES]  # [P', 5, 4, 2] (valid where the primitive lies in front)
    lo = np.floor(face_uv.min(2)).clip(0, None)  # [P', 5, 2]
    hi = np.minimum(np.ceil(face_uv.max(2)) + 1, [W, H])
    ok = (offsets < 0) & (((hi > lo).all(-1)) | ~allfront[keep, None])  # front faces (the camera is outside the plane)
    k, f = np.nonzero(ok)
    fin = allfront[keep[k]][:, None]  # elsewhere (near-clipped primitives) the projections are meaningless: zeros
    rect = np.where(fin, np.concatenate([lo[k, f], hi[k, f]], 1), 0).astype(np.int64)  # [F, 4] x0, y0, x1, y1
    rel16 = np.where(fin[..., None], np.round((face_uv[k, f] - lo[k, f, None]) * 16), 0).astype(np.int32)  # [F, 4, 2] corners in the rect
    return corners, allfront, np.stack([keep[k], f], 1), offsets[k, f], coeffs[k, f], rect, rel16


def _rasterise_faces(prims: Primitives, K: np.ndarray, T_cam_global: np.ndarray, zbuf: np.ndarray, code: np.ndarray) -> None:
    H, W = zbuf.shape
    corners, allfront, pf, offsets, coeffs, rect, rel16 = _face_list(prims, K, T_cam_global, W, H)
    us, vs = np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32)[:, None]
    for (p, f), off, (a, b, cc), (x0, y0, x1, y1), pts in zip(pf.tolist(), offsets.astype(np.float32), coeffs.astype(np.float32),
                                                              rect.tolist(), rel16):
        if not allfront[p]:  # clip to the near plane
            poly = _clip_near(corners[p, FACES[f]])
            if len(poly) < 3:
                continue
            puv, _ = project_points(K, poly)
            x0, y0 = np.floor(puv.min(0)).tolist()
            x1, y1 = np.ceil(puv.max(0)).tolist()
            x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1) + 1, W), min(int(y1) + 1, H)
            if x1 <= x0 or y1 <= y0:
                continue
            pts = np.round((puv - [x0, y0]) * 16).astype(np.int32)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, pts, 1, lineType=cv2.LINE_8, shift=4)
        depth = off / (a * us[x0:x1] + (b * vs[y0:y1] + cc))  # [h, w] camera z
        zb = zbuf[y0:y1, x0:x1]
        upd = depth < zb
        upd &= mask.view(bool)
        upd &= depth > 0
        np.copyto(zb, depth, where=upd)
        np.copyto(code[y0:y1, x0:x1], np.int32(p * 5 + f), where=upd)


def render_camera(world: World, prims: Primitives, K: np.ndarray, cam2global: np.ndarray, width: int, height: int) -> dict:
    """Render one camera.

    Args:
        K: [3, 3] intrinsics; cam2global: [4, 4] OpenCV camera frame -> global frame.
    Returns:
        dict with ``image`` uint8 [H, W, 3] RGB, ``depth`` float32 [H, W] camera z in metres
        (0 = sky), ``ids`` int32 [H, W] annotated-object index (-1 ground, sky or scenery).
    """
    K = np.asarray(K, dtype=np.float64)
    rays, inv_norm = _pixel_rays(tuple(K.ravel().tolist()), width, height)  # [3, H * W], [H * W]
    o = np.asarray(cam2global[:3, 3], dtype=np.float64)
    dirs = cam2global[:3, :3].astype(np.float32) @ rays  # [3, H * W] global directions, camera z = 1
    dz = dirs[2]
    with np.errstate(divide="ignore"):
        zbuf = np.float32(-o[2]) / dz  # [H * W] camera z of the ground hit
    zbuf[~((dz < -1e-6) & (zbuf <= MAX_DEPTH))] = np.inf
    code = np.where(np.isfinite(zbuf), np.int32(GROUND_CODE), np.int32(SKY_CODE))  # [H * W] primitive * 5 + face
    T_cam_global = invert_transform(cam2global)
    _rasterise(prims, K, T_cam_global, zbuf.reshape(height, width), code.reshape(height, width))
    img = np.empty((3, height * width), np.float32)  # planar linear RGB
    inv_fx = np.float32(1.0 / K[0, 0])
    g = np.flatnonzero(code == GROUND_CODE)
    if len(g):
        shadow = np.take(_shadow_mask(world, prims, K, T_cam_global, width, height).ravel(), g)
        set_columns(img, g, _shade_ground(world, o, np.take(dirs, g, axis=1), np.take(zbuf, g), np.take(inv_norm, g), inv_fx, shadow))
    b = np.flatnonzero(code >= 0)
    if len(b):
        zb = np.take(zbuf, b)
        pf = np.take(code, b).astype(np.int64)
        set_columns(img, b, _shade_objects(world, prims, pf, np.take(dirs, b, axis=1) * zb, o, zb * inv_fx))
    sky = np.flatnonzero(code == SKY_CODE)
    set_columns(img, sky, sky_colour_planar(np.take(dz, sky) * np.take(inv_norm, sky)))
    zbuf[sky] = 0.0
    owner_of = np.concatenate([np.full(-SKY_CODE, -1), np.repeat(prims.owner, 5)]).astype(np.int32)  # index code - SKY_CODE
    return {"image": _fog_expose(img, zbuf, world.exposure, height, width), "depth": zbuf.reshape(height, width),
            "ids": np.take(owner_of, code - SKY_CODE).reshape(height, width)}


def _shade_ground(world: World, o: np.ndarray, d: np.ndarray, z: np.ndarray, inv_norm: np.ndarray, inv_fx: np.float32,
                  shadow: np.ndarray) -> np.ndarray:
    """Lit colour [3, N] of ground pixels: global ray directions d [3, N] (camera z = 1) from the
    camera origin o [3] (global), camera z [N], inverse ray norms [N], shadow mask [N] (uint8)."""
    c, s = np.float32(math.cos(world.road_yaw)), np.float32(math.sin(world.road_yaw))
    s0, d0 = world.global_to_road(np.float64(o[0]), np.float64(o[1]))
    road_s = (d[0] * c + d[1] * s) * z + np.float32(s0)  # road coordinates of the hit point
    road_d = (d[1] * c - d[0] * s) * z + np.float32(d0)
    # ground metres per pixel: depth / fx, stretched by the grazing angle (geometric mean of the two axes)
    sin_elev = np.maximum(-d[2] * inv_norm, np.float32(1e-3))
    col, _ = ground_colour_sd(world, road_s, road_d, z * inv_fx / np.sqrt(sin_elev))
    light = np.array([0.55 + 0.45 * world.sun[2], 0.55], dtype=np.float32)  # sunlit, in shadow
    col *= np.take(light, shadow)
    return col


def _fog_expose(img: np.ndarray, depth: np.ndarray, exposure: float, height: int, width: int) -> np.ndarray:
    """uint8 [H, W, 3] image of planar linear colours img [3, H * W] (overwritten): blended towards
    the haze with distance depth [H * W] (m; 0 for the sky: no haze), times the exposure."""
    gain = np.exp(depth * np.float32(-1.0 / FOG_DISTANCE))
    gain *= np.float32(255.0 * exposure)
    haze = np.float32(255.0 * exposure) - gain  # the haze's share, scaled like the colours
    planes = []
    for c in range(3):
        ch = img[c]
        ch *= gain
        ch += haze * HAZE[c]
        ch += np.float32(0.5)
        planes.append(np.clip(ch, 0.0, 255.0, out=ch).astype(np.uint8).reshape(height, width))
    return cv2.merge(planes)


def _shadow_mask(world: World, prims: Primitives, K: np.ndarray, T_cam_global: np.ndarray, width: int, height: int) -> np.ndarray:
    """uint8 [H, W] mask of the ground in the sun shadow of the annotated objects (cars, pedestrians, props).

    A box's shadow on z = 0 is the convex hull of its 8 corners projected along the sun direction.
    """
    mask = np.zeros((height, width), np.uint8)
    cast = np.nonzero((prims.owner >= 0) & (prims.material != MATERIALS["car_cabin"]))[0]
    if not len(cast):
        return mask
    corners = _corners(prims)[cast]  # [C, 8, 3] global
    sun = world.sun / max(world.sun[2], 0.2)
    ground = corners[..., :2] - corners[..., 2:3] * sun[:2]  # [C, 8, 2] shadow points on z = 0
    pts = np.concatenate([ground, np.zeros(ground.shape[:2] + (1,))], -1)
    cam = transform_points(T_cam_global, pts.reshape(-1, 3)).reshape(-1, 8, 3)
    uv, z = project_points(K, cam)
    front = z > NEAR
    vis = front.any(1) & (np.where(front, z, np.inf).min(1) < 60.0)
    allf = front.all(1)
    off = allf & ((uv[..., 0].max(1) < 0) | (uv[..., 0].min(1) > width) | (uv[..., 1].max(1) < 0) | (uv[..., 1].min(1) > height))
    for c in np.nonzero(vis & ~off)[0]:
        hull = cv2.convexHull(ground[c].astype(np.float32)).reshape(-1, 2).astype(np.float64)
        poly = transform_points(T_cam_global, np.concatenate([hull, np.zeros((len(hull), 1))], 1))
        if not allf[c]:
            poly = _clip_near(poly)
            if len(poly) < 3:
                continue
        puv, _ = project_points(K, poly)
        puv = np.clip(puv, -4 * width, 4 * width)  # keep cv2's fixed-point coordinates in range
        cv2.fillConvexPoly(mask, np.round(puv * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return mask


def _object_tables(prims: Primitives, o: np.ndarray, sun: np.ndarray) -> dict:
    """Per (primitive, face) tables [P * 5] float32 that turn a point's offset r from the camera
    origin o [3] (global) into the face's surface coordinate ``a = ax * rx + ay * ry + a0``,
    plus per primitive [P] the offsets of the height (``h = rz + h0``) and of the box-frame y
    (``ly = lyx * rx + lyy * ry + ly0``), and the Lambert + ambient ``light`` per (primitive, face)."""
    box = prims.boxes
    c, s = np.cos(box[:, 6]), np.sin(box[:, 6])
    dx, dy = o[0] - box[:, 0], o[1] - box[:, 1]
    lx0, ly0 = dx * c + dy * s, dy * c - dx * s  # the camera in each box frame
    xface = np.arange(5) <= 1  # x faces: a = ly, else a = lx
    pick = lambda on_x, other: np.where(xface[None], on_x[:, None], other[:, None]).ravel().astype(np.float32)  # noqa: E731
    # face normals rotated by the box yaw (order of FACE_NORMALS)
    n = np.zeros((len(box), 5, 3))
    n[:, 0, :2] = np.stack([c, s], 1)
    n[:, 1, :2] = -n[:, 0, :2]
    n[:, 2, :2] = np.stack([-s, c], 1)
    n[:, 3, :2] = -n[:, 2, :2]
    n[:, 4, 2] = 1.0
    light = 0.38 + 0.62 * np.clip(n @ sun, 0, None) + 0.12 * n[..., 2]
    f32 = lambda x: np.ascontiguousarray(x, dtype=np.float32)  # noqa: E731
    return {"ax": pick(-s, c), "ay": pick(c, s), "a0": pick(ly0, lx0), "h0": f32(o[2] - (box[:, 2] - box[:, 5] / 2)),
            "lyx": f32(-s), "lyy": f32(c), "ly0": f32(ly0), "light": f32(light.ravel())}


def _shade_objects(world: World, prims: Primitives, pf: np.ndarray, r: np.ndarray, o: np.ndarray, pixel_size: np.ndarray) -> np.ndarray:
    """Shaded colour [3, N] of object pixels: face code pf = primitive * 5 + face [N] (int64), hit
    point offset from the camera origin r [3, N] (global axes), camera origin o [3] (global),
    metres per pixel [N]."""
    t = _object_tables(prims, o, world.sun)
    p = pf // 5
    f = pf - p * 5
    a = np.take(t["ax"], pf) * r[0]
    a += np.take(t["ay"], pf) * r[1]
    a += np.take(t["a0"], pf)
    height = r[2] + np.take(t["h0"], p)
    b = height.copy()  # side faces: (a, height); top: (lx, ly)
    top = np.flatnonzero(f == 4)
    if len(top):
        pt = p[top]
        b[top] = np.take(t["lyx"], pt) * r[0, top] + np.take(t["lyy"], pt) * r[1, top] + np.take(t["ly0"], pt)
    col = object_colour_planar(p, f, a, b, height, prims.material, prims.colour, prims.pattern, prims.boxes[:, 3:6].astype(np.float32), pixel_size)
    col *= np.take(t["light"], pf)
    return col
