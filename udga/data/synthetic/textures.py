"""Surface appearance of the synthetic world: world-anchored ground texture, object materials, sky.

All textures are functions of *world-fixed* surface coordinates (global xy for the ground,
box-local metres for objects), so the same surface point has the same colour from every
camera and every frame, which is what photometric and overlap losses need. Colours are
float32 RGB in [0, 1].
"""

from __future__ import annotations

import functools
import math
from typing import Optional

import cv2
import numpy as np

from udga.data.synthetic.world import LANE_WIDTH, SIDEWALK_WIDTH, World

__all__ = ["noise_tile", "noise_mips", "ground_colour", "MATERIALS", "object_colour", "sky_colour", "HAZE", "set_columns", "scale_columns",
           "mip_atlas", "sample_atlas", "wrap_period", "ground_colour_sd", "ground_reflectivity", "object_colour_planar", "sky_colour_planar"]

HAZE = np.array([0.72, 0.78, 0.86], dtype=np.float32)  # colour distant surfaces fade to
MATERIALS = {"car_body": 0, "car_cabin": 1, "pedestrian": 2, "cone": 3, "barrier": 4, "building": 5, "pole": 6,
             "truck_box": 7, "truck_cab": 8, "trunk": 9, "foliage": 10}
FINE_TEXEL = 0.04  # m per texel of the fine ground noise
OBJECT_TEXEL = 0.03  # m per texel of the object surface noise
COARSE_TEXEL = 0.37  # m per texel of the coarse ground noise (incommensurate with the fine period)


def set_columns(dst: np.ndarray, idx: np.ndarray, values) -> None:
    """``dst[:, idx] = values`` for planar [C, N] arrays, one contiguous row at a time (several times
    faster than numpy's 2-D fancy assignment). values: [C, n], [C, 1] (one colour), [n] or a scalar."""
    v = np.asarray(values, dtype=dst.dtype)
    for c in range(dst.shape[0]):
        dst[c][idx] = v[c] if v.ndim == 2 else v


def scale_columns(dst: np.ndarray, idx: np.ndarray, factor) -> None:
    """``dst[:, idx] *= factor`` (factor a scalar or [len(idx)]) for planar [C, N] arrays, row by row."""
    for c in range(dst.shape[0]):
        row = dst[c]
        row[idx] = np.take(row, idx) * factor


@functools.lru_cache(maxsize=4)
def noise_tile(size: int, blur: float, seed: int) -> np.ndarray:
    """[size, size] float32 band-limited noise, zero mean, unit std, periodic (wraps seamlessly)."""
    rng = np.random.default_rng(seed)
    spec = np.fft.fft2(rng.normal(size=(size, size)))
    k = np.fft.fftfreq(size)
    k2 = k[:, None] ** 2 + k[None, :] ** 2
    out = np.zeros((size, size))
    for sigma, weight in ((blur, 1.0), (blur * 4, 0.6)):  # two octaves: structure at several scales
        octave = np.real(np.fft.ifft2(spec * np.exp(-2 * (np.pi * sigma) ** 2 * k2)))  # periodic Gaussian blur
        out += weight * octave / (octave.std() + 1e-9)
    return ((out - out.mean()) / (out.std() + 1e-9)).astype(np.float32)


MIP_LEVELS = 4  # pre-filtered copies of each noise tile: level k averages about 2^k texels


@functools.lru_cache(maxsize=8)
def noise_mips(size: int, blur: float, seed: int) -> tuple[np.ndarray, ...]:
    """``noise_tile`` and MIP_LEVELS - 1 periodic Gaussian-filtered copies (sigma 0.6 * 2^k texels)."""
    base = noise_tile(size, blur, seed)
    spec = np.fft.fft2(base)
    k = np.fft.fftfreq(size)
    k2 = k[:, None] ** 2 + k[None, :] ** 2
    levels = [base]
    for level in range(1, MIP_LEVELS):
        sigma = 0.6 * 2 ** level
        levels.append(np.real(np.fft.ifft2(spec * np.exp(-2 * (np.pi * sigma) ** 2 * k2))).astype(np.float32))
    return tuple(levels)


def wrap_period(x: np.ndarray, period: float) -> np.ndarray:
    """``x mod period`` [N] float32 in [0, period] (via floor: np.mod is several times slower)."""
    x = np.asarray(x, np.float32)
    return x - np.floor(x * np.float32(1.0 / period)) * np.float32(period)


@functools.lru_cache(maxsize=8)
def mip_atlas(size: int, blur: float, seed: int) -> np.ndarray:
    """[MIP_LEVELS * (size + 1), size + 1] float32: the ``noise_mips`` levels stacked vertically,
    each with one wrapped extra row and column, so that one bilinear ``cv2.remap`` of wrapped
    coordinates reads any level (level k starts at row k * (size + 1))."""
    return np.ascontiguousarray(np.concatenate([np.pad(m, ((0, 1), (0, 1)), mode="wrap") for m in noise_mips(size, blur, seed)]))


def _remap(atlas: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup [N] float32 of ``atlas`` at in-range texel coordinates u (column), v (row) [N].

    Uses OpenCV's fixed-point maps (1/32 texel), several times faster than float maps.
    """
    n = len(u)
    if n == 0:
        return np.zeros(0, np.float32)
    cols = min(n, 2048)
    rows = -(-n // cols)
    pad = rows * cols - n
    mu = (np.concatenate([u, np.zeros(pad, np.float32)]) if pad else u).reshape(rows, cols)
    mv = (np.concatenate([v, np.zeros(pad, np.float32)]) if pad else v).reshape(rows, cols)
    m1, m2 = cv2.convertMaps(mu, mv, cv2.CV_16SC2)
    return cv2.remap(atlas, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()[:n]


def sample_atlas(atlas: np.ndarray, size: int, u: np.ndarray, v: np.ndarray, texels_per_pixel: Optional[np.ndarray] = None) -> np.ndarray:
    """Wrapping bilinear lookup [N] of a ``mip_atlas`` of a periodic ``size`` tile at texel coordinates u, v [N].

    With ``texels_per_pixel`` [N], each point reads the mip level matching its pixel
    footprint (floor(log2), clipped to the levels); without it, the full-resolution level 0.
    """
    uu = wrap_period(u, size)
    vv = wrap_period(v, size)
    if texels_per_pixel is not None and len(vv):
        levels = atlas.shape[0] // (size + 1)
        lvl = np.floor(np.log2(np.maximum(np.asarray(texels_per_pixel, np.float32), np.float32(1.0))))
        vv += np.minimum(lvl, np.float32(levels - 1)) * np.float32(size + 1)
    return _remap(atlas, uu, vv)


# ground regions across the road (by |d|) and their colour, noise gain and LiDAR reflectivity
_ASPHALT, _YELLOW, _DASH, _WHITE, _PARKING, _CURB, _SIDEWALK, _GRASS = range(8)
_REGION_COLOUR = np.array([[0.30, 0.30, 0.31], [0.90, 0.75, 0.15], [0.92, 0.92, 0.92], [0.92, 0.92, 0.92],
                           [0.34, 0.34, 0.35], [0.75, 0.75, 0.75], [0.62, 0.62, 0.62], [0.25, 0.42, 0.15]], dtype=np.float32)
_REGION_GAIN = np.array([1.0, 0.5, 0.5, 0.5, 1.0, 0.6, 0.8, 1.8], dtype=np.float32)
_REGION_REFL = np.array([0.08, 0.8, 0.8, 0.8, 0.08, 0.3, 0.25, 0.15], dtype=np.float32)


@functools.lru_cache(maxsize=8)
def _region_bounds(lanes: int, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Upper |d| bounds (m) and region codes of the road cross-section."""
    seg = [(0.06, _ASPHALT), (0.20, _YELLOW)]
    for k in range(1, lanes):  # dashed dividers between same-direction lanes
        seg += [(k * LANE_WIDTH - 0.07, _ASPHALT), (k * LANE_WIDTH + 0.07, _DASH)]
    edge = lanes * LANE_WIDTH
    seg += [(edge - 0.18, _ASPHALT), (edge - 0.02, _WHITE), (half, _PARKING), (half + 0.25, _CURB),
            (half + SIDEWALK_WIDTH, _SIDEWALK), (np.inf, _GRASS)]
    return np.array([b for b, _ in seg], dtype=np.float32), np.array([c for _, c in seg], dtype=np.int64)


def _ground_region(world: World, s: np.ndarray, ad: np.ndarray) -> np.ndarray:
    """Region code [N] of ground points at road coordinates s and |d| [N] float32."""
    bounds, codes = _region_bounds(world.lanes_each_way, float(world.road_half_width))
    region = codes[np.searchsorted(bounds, ad, side="right")]
    gap = np.flatnonzero(region == _DASH)
    region[gap[wrap_period(s[gap], 9.0) >= 3.0]] = _ASPHALT
    return region


def ground_reflectivity(world: World, s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """LiDAR reflectivity [N] (0..1) of the ground at road coordinates (s, d) [N] (see ``ground_colour``)."""
    s = np.asarray(s, np.float32)
    return _REGION_REFL[_ground_region(world, s, np.abs(np.asarray(d, np.float32)))]


def ground_colour_sd(world: World, s: np.ndarray, d: np.ndarray, pixel_size: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Planar colour [3, N] float32 and LiDAR reflectivity [N] of the ground at road coordinates (s, d) [N].

    ``pixel_size`` [N] (metres on the ground per image pixel) selects the anti-aliasing level.
    See ``ground_colour`` for the look.
    """
    s = np.asarray(s, np.float32)
    d = np.asarray(d, np.float32)
    ad = np.abs(d)
    region = _ground_region(world, s, ad)
    off = np.float32((world.seed * 7.31 + world.index * 3.17) % 512)
    u, v = s * np.float32(1 / FINE_TEXEL) + off, d * np.float32(1 / FINE_TEXEL)
    tpp = None if pixel_size is None else pixel_size * np.float32(1 / FINE_TEXEL)
    noise = sample_atlas(mip_atlas(512, 1.2, 11), 512, u, v, tpp)
    noise *= np.float32(0.12)
    coarse = sample_atlas(mip_atlas(256, 2.0, 12), 256, s * np.float32(1 / COARSE_TEXEL), d * np.float32(1 / COARSE_TEXEL) + off)
    noise += np.float32(0.08) * coarse
    noise *= np.take(_REGION_GAIN, region)
    shade = np.add(noise, np.float32(1.0), out=noise)
    walk = np.flatnonzero(region == _SIDEWALK)
    joint = (wrap_period(s[walk], 1.5) < 0.05) | (wrap_period(ad[walk] - np.float32(world.road_half_width), 1.5) < 0.05)
    shade[walk[joint]] *= np.float32(0.72)
    col = np.empty((3, len(s)), np.float32)
    for c in range(3):
        np.multiply(np.take(_REGION_COLOUR[:, c], region), shade, out=col[c])
    return np.clip(col, 0.0, 1.0, out=col), _REGION_REFL[region]


def ground_colour(world: World, x: np.ndarray, y: np.ndarray, pixel_size: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Colour [N, 3] and LiDAR reflectivity [N] (0..1) of the ground at global (x, y) [N] (z = 0).

    ``pixel_size`` [N] (metres on the ground per image pixel) selects the anti-aliasing level.

    Asphalt with lane markings (double yellow centre line, dashed dividers, white edge
    lines), a parking strip, a curb and a tiled sidewalk, grass beyond. Everything is a
    function of the road coordinates (s, d), i.e. anchored in the world.
    """
    s, d = world.global_to_road(np.asarray(x, np.float64), np.asarray(y, np.float64))
    col, refl = ground_colour_sd(world, s, d, pixel_size)
    return np.ascontiguousarray(col.T), refl


def object_colour(p: np.ndarray, face: np.ndarray, a: np.ndarray, b: np.ndarray, height: np.ndarray,
                  material: np.ndarray, colour: np.ndarray, pattern: np.ndarray, dims: np.ndarray,
                  pixel_size: Optional[np.ndarray] = None) -> np.ndarray:
    """Unshaded colour [N, 3] float32 of object surface points.

    Args:
        p: [N] primitive of each point; face: [N] face index (0 +x front, 1 -x back, 2 +y, 3 -y, 4 top);
        a, b: [N] surface coordinates on the face in metres (box frame: y, z on the x faces,
            x, z on the y faces, x, y on the top); height: [N] metres above the primitive's bottom;
        material [P], colour [P, 3], dims [P, 3] (l, w, h) and pattern [P, 4] per primitive:
            texture offsets u, v and, for cars, stripe frequency and phase, for buildings,
            window spacing and storey height.
        pixel_size: [N] metres per image pixel on the surface (anti-aliasing), or None.
    """
    col = object_colour_planar(np.asarray(p, np.int64), face, a, b, height, material, colour, pattern, dims, pixel_size)
    return np.ascontiguousarray(col.T)


def object_colour_planar(p: np.ndarray, face: np.ndarray, a: np.ndarray, b: np.ndarray, height: np.ndarray,
                         material: np.ndarray, colour: np.ndarray, pattern: np.ndarray, dims: np.ndarray,
                         pixel_size: Optional[np.ndarray] = None) -> np.ndarray:
    """``object_colour`` as a planar [3, N] float32 array (p [N] int64; the other arguments as there)."""
    pat0, pat1 = np.take(pattern[:, 0], p), np.take(pattern[:, 1], p)
    inv = np.float32(1 / OBJECT_TEXEL)
    u = (a + pat0) * inv
    v = (b + pat1) * inv
    n = sample_atlas(mip_atlas(256, 1.5, 21), 256, u, v, None if pixel_size is None else pixel_size * inv)
    gain = n * np.float32(0.10) + np.float32(1.0)
    col = np.empty((3, len(p)), np.float32)
    for c in range(3):
        np.multiply(np.take(np.ascontiguousarray(colour[:, c], dtype=np.float32), p), gain, out=col[c])
    mat = np.take(material, p)
    counts = np.bincount(mat, minlength=len(MATERIALS))
    present = np.nonzero(counts)[0]
    order = np.argsort(mat.astype(np.uint8), kind="stable")  # points grouped by material (radix sort), ascending within each
    ends = np.cumsum(counts)
    per_prim = {"l": dims[:, 0], "w": dims[:, 1], "h": dims[:, 2], "p2": pattern[:, 2], "p3": pattern[:, 3]}
    per_prim = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in per_prim.items()}
    for code in present:
        painter = _PAINTERS.get(int(code))
        if painter is not None:
            idx = order[ends[code] - counts[code]:ends[code]]
            sub = np.take(p, idx)
            painter(col, idx, np.take(face, idx), np.take(a, idx), np.take(b, idx), np.take(height, idx),
                    lambda key, sub=sub: np.take(per_prim[key], sub), np.take(n, idx))
    return col


def _rgb(r: float, g: float, b: float) -> np.ndarray:
    return np.array([[r], [g], [b]], dtype=np.float32)  # [3, 1] for planar colours


_HEAD_LIGHT, _TAIL_LIGHT, _GLASS = _rgb(0.97, 0.96, 0.85), _rgb(0.80, 0.05, 0.04), _rgb(0.09, 0.11, 0.15)
_SKIN, _BARRIER_RED, _WINDOW = _rgb(0.80, 0.62, 0.50), _rgb(0.85, 0.12, 0.10), _rgb(0.16, 0.20, 0.28)

# Painters: (planar colours col [3, N] modified in place, their columns idx [n], face [n], surface
# coordinates a, b [n], height z [n], get(key) -> [n] the points' primitive dimension ("l", "w",
# "h") or pattern value ("p2", "p3"), noise n [n]).


def _paint_car_body(col, idx, face, a, b, z, get, n) -> None:
    """Paint stripes, wheels, bumpers, head and tail lights on car bodies (in place)."""
    scale_columns(col, idx, 1.0 + 0.08 * np.sin((2 * math.pi) * get("p2") * (a + 0.3 * b) + get("p3")))
    l, w, h = get("l"), get("w"), get("h")
    side = (face == 2) | (face == 3)
    r = np.minimum(0.34, 0.42 * h)
    axle = np.abs(a) - (l / 2 - 0.9)
    wheel = side & (axle ** 2 + (z - r) ** 2 < r ** 2)
    set_columns(col, idx[wheel], 0.05 + 0.02 * n[wheel])
    # The ends differ in colour whatever the paint, so the heading shows at 30 m in a few pixels:
    # the front (+x) has a bright bar of head lights and chrome grille over its upper half, the
    # back (-x) a red bar of tail lights over its upper half and a dark bumper below.
    front, back = face == 0, face == 1
    band = (np.abs(a) < w / 2 - 0.06) & (z > 0.5 * h) & (z < 0.92 * h)
    set_columns(col, idx[(front | back) & (z < 0.22 * h)], 0.12)  # bumpers
    set_columns(col, idx[front & band], _HEAD_LIGHT * (1.0 - 0.08 * (np.abs(a[front & band]) < w[front & band] / 2 - 0.45)))
    set_columns(col, idx[back & band], _TAIL_LIGHT)
    set_columns(col, idx[back & (z >= 0.22 * h) & (z <= 0.5 * h)], 0.2)  # rear panel, darker than the paint


def _paint_car_cabin(col, idx, face, a, b, z, get, n) -> None:
    """Glass with body-coloured pillars and sill on car cabins (in place)."""
    l, w, h = get("l"), get("w"), get("h")
    half_a = np.where(face <= 1, w / 2, l / 2)
    glass = (face != 4) & (np.abs(a) < half_a - 0.12) & (z > 0.12 * h) & (z < 0.9 * h)
    if (face >= 2).any():  # a B-pillar in the middle of the side windows
        glass &= ~((face >= 2) & (face <= 3) & (np.abs(a + 0.05 * l) < 0.06))
    set_columns(col, idx[glass], _GLASS * (1.0 + 0.35 * n[glass]))


def _paint_truck_cab(col, idx, face, a, b, z, get, n) -> None:
    """Windscreen and side windows in the upper part of the cab, front wheels (in place)."""
    l, w, h = get("l"), get("w"), get("h")
    half_a = np.where(face <= 1, w / 2, l / 2)
    glass = ((face == 0) | (face >= 2) & (face <= 3)) & (z > 0.55 * h) & (z < 0.92 * h) & (np.abs(a) < half_a - 0.12)
    set_columns(col, idx[glass], _GLASS * (1.0 + 0.35 * n[glass]))
    wheel = (face >= 2) & (face <= 3) & (a ** 2 + (z - 0.45) ** 2 < 0.45 ** 2)
    set_columns(col, idx[wheel], 0.05)
    set_columns(col, idx[(face == 0) & (z < 0.2 * h)], 0.12)  # bumper


def _paint_truck_box(col, idx, face, a, b, z, get, n) -> None:
    """Rear wheels and a dark chassis strip under the cargo box; a lighter door frame at the back (in place)."""
    l, h = get("l"), get("h")
    side = (face >= 2) & (face <= 3)
    rear = side & ((np.abs(a + l / 2 - 1.3) < 0.5) | (np.abs(a + l / 2 - 2.4) < 0.5)) & (z < 0.9)
    scale_columns(col, idx[side & (z < 0.35 * h) & ~rear], 0.35)
    set_columns(col, idx[rear & ((np.abs(a + l / 2 - 1.3) < 0.45) | (np.abs(a + l / 2 - 2.4) < 0.45)) & (z < 0.9)], 0.05)
    scale_columns(col, idx[(face == 1) & (np.abs(np.abs(a) - 0.02) < 0.04)], 0.5)  # rear door seam


def _paint_foliage(col, idx, face, a, b, z, get, n) -> None:
    scale_columns(col, idx, 0.75 + 0.5 * np.clip(n, -1, 1) * 0.5 + 0.25)


def _paint_pedestrian(col, idx, face, a, b, z, get, n) -> None:
    frac = z / np.maximum(get("h"), 1e-3)
    scale_columns(col, idx[frac < 0.47], 0.35)  # trousers
    set_columns(col, idx[frac > 0.86], _SKIN)  # head


def _paint_cone(col, idx, face, a, b, z, get, n) -> None:
    frac = z / np.maximum(get("h"), 1e-3)
    set_columns(col, idx[(frac > 0.45) & (frac < 0.65)], 0.95)  # reflective band


def _paint_barrier(col, idx, face, a, b, z, get, n) -> None:
    set_columns(col, idx[wrap_period(a + b, 0.8) < 0.4], _BARRIER_RED)


def _paint_building(col, idx, face, a, b, z, get, n) -> None:
    """Window grid (per-building spacing and storey height) and a darker plinth and roof (in place)."""
    ua = a / get("p2") + 0.5
    uz = z / get("p3")
    fa, fz = np.floor(ua), np.floor(uz)
    ma, mz = ua - fa, uz - fz  # position inside the window cell, 0..1
    wall = face != 4
    win = np.nonzero(wall & (ma > 0.25) & (ma < 0.75) & (mz > 0.3) & (mz < 0.78) & (fz >= 1))[0]
    scale_columns(col, idx[wall & (uz < 0.25)], 0.7)  # plinth
    scale_columns(col, idx[~wall], 0.6)  # flat roofs
    glow = 0.6 + 0.4 * np.sin(fa[win] * 12.9898 + fz[win] * 78.233) ** 2
    set_columns(col, idx[win], _WINDOW * glow)


_PAINTERS = {
    MATERIALS["car_body"]: _paint_car_body, MATERIALS["car_cabin"]: _paint_car_cabin, MATERIALS["pedestrian"]: _paint_pedestrian,
    MATERIALS["cone"]: _paint_cone, MATERIALS["barrier"]: _paint_barrier, MATERIALS["building"]: _paint_building,
    MATERIALS["truck_cab"]: _paint_truck_cab, MATERIALS["truck_box"]: _paint_truck_box, MATERIALS["foliage"]: _paint_foliage,
}


def sky_colour(dz: np.ndarray) -> np.ndarray:
    """Sky colour [N, 3] for unit ray directions with vertical component dz [N] (global frame)."""
    t = np.clip(dz, 0.0, 1.0)[:, None] ** 0.5
    zenith = np.array([0.30, 0.50, 0.85], dtype=np.float32)
    return (HAZE * (1 - t) + zenith * t).astype(np.float32)


_ZENITH = np.array([0.30, 0.50, 0.85], dtype=np.float32)


def sky_colour_planar(dz: np.ndarray) -> np.ndarray:
    """``sky_colour`` as a planar [3, N] float32 array."""
    t = np.sqrt(np.clip(np.asarray(dz, np.float32), 0.0, 1.0))
    return HAZE[:, None] + (_ZENITH - HAZE)[:, None] * t
