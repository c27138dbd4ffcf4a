"""Chart-style renderings of mission scenes, with per-cell ground truth.

Stand-in for Kartverket's ``sjokartraster`` where no chart can be fetched: a scene's features
are drawn with nautical-chart conventions (INT 1 / IHO S-52 day palette, approximated):
white deep water, blue shallow-depth tint, grey dredged-channel tint with dashed black limits,
black filled structures (turbine foundations carry a magenta turbine symbol), black rock
crosses, magenta hatched restricted areas, scattered black depth soundings; then anti-aliased,
noised and JPEG-compressed like a scan. Ground truth per cell is the class covering the largest
area of the cell (the cell holding a rock point is ``submerged_rock``).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

import numpy as np
from PIL import Image

from services.domain import Mission
from services.mapping.raster import CELL_M, GeoRaster, Georef

# Palette (RGB). Approximations of the S-52 day colours as Kartverket charts print them.
DEEP = (252, 252, 250)  # depth area beyond the safety contour: white
SHALLOW = (168, 207, 236)  # depth area 0-5 m: blue tint
CHANNEL = (218, 219, 222)  # dredged / maintained channel: light grey
LAND = (240, 221, 152)  # land and drying structures: buff
INK = (28, 28, 30)  # black: structures, rocks, soundings, limits
MAGENTA = (190, 40, 150)  # turbines, restricted-area limits and hatch

PX_PER_M = 10  # 0.1 m/px: a cell is 10 x 10 pixels
SUPERSAMPLE = 2


@dataclass(frozen=True)
class Disc:
    """A structure seen from above: centre (north, east) m, radius m."""

    north: float
    east: float
    radius: float
    turbine: bool = True
    label: str = ""


@dataclass(frozen=True)
class Rect:
    """Axis-aligned area: north/east ranges (m)."""

    n0: float
    n1: float
    e0: float
    e1: float


@dataclass(frozen=True)
class Ellipse:
    north: float
    east: float
    rn: float
    re: float


@dataclass
class Scene:
    """Everything drawn on one chart. ``bounds`` = (north_min, north_max, east_min, east_max)."""

    name: str
    bounds: tuple[float, float, float, float]
    structures: list[Disc] = field(default_factory=list)
    shallows: list[Ellipse] = field(default_factory=list)
    channels: list[Rect] = field(default_factory=list)
    restricted: list[Rect] = field(default_factory=list)
    hulls: list[Rect] = field(default_factory=list)  # moored vessels, platforms: no turbine
    rocks: list[tuple[float, float]] = field(default_factory=list)
    soundings_per_m2: float = 1 / 10
    noise_sigma: float = 4.0
    jpeg_quality: int = 88

    def georef(self) -> Georef:
        return Georef(m_per_px=1 / PX_PER_M, top_left_ned=[self.bounds[1], self.bounds[2]])

    def classes_at(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Ground-truth class index (TRUTH_ORDER) at NED points (any shape)."""
        out = np.zeros(n.shape, dtype=np.int8)  # open water
        for s in self.shallows:
            out[((n - s.north) / s.rn) ** 2 + ((e - s.east) / s.re) ** 2 <= 1] = 1
        for r in self.channels:
            out[(n >= r.n0) & (n <= r.n1) & (e >= r.e0) & (e <= r.e1)] = 4
        for r in self.restricted:
            out[(n >= r.n0) & (n <= r.n1) & (e >= r.e0) & (e <= r.e1)] = 5
        for d in self.structures:
            out[(n - d.north) ** 2 + (e - d.east) ** 2 <= d.radius**2] = 3
        for r in self.hulls:
            out[(n >= r.n0) & (n <= r.n1) & (e >= r.e0) & (e <= r.e1)] = 3
        return out


# index -> class name used by Scene.classes_at
TRUTH_ORDER = (
    "open_water",
    "shallow_water",
    "submerged_rock",
    "surface_obstacle",
    "navigable_channel",
    "restricted_zone",
)

# 3x5 bitmaps of the digits drawn as soundings
_DIGITS = [
    "111101101101111",
    "010110010010111",
    "111001111100111",
    "111001111001111",
    "101101111001001",
    "111100111001111",
    "111100111101111",
    "111001001001001",
    "111101111101111",
    "111101111001111",
]


def _grid(scene: Scene, k: int) -> tuple[np.ndarray, np.ndarray]:
    """NED coordinates of pixel centres at ``k`` pixels per metre."""
    n0, n1, e0, e1 = scene.bounds
    H, W = round((n1 - n0) * k), round((e1 - e0) * k)
    n = n1 - (np.arange(H) + 0.5) / k
    e = e0 + (np.arange(W) + 0.5) / k
    return np.meshgrid(n, e, indexing="ij")


def render(scene: Scene, seed: int = 0) -> GeoRaster:
    """Draw ``scene`` as a chart raster at PX_PER_M (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    k = PX_PER_M * SUPERSAMPLE
    N, E = _grid(scene, k)
    img = np.empty((*N.shape, 3), dtype=np.float32)
    img[:] = DEEP
    for s in scene.shallows:
        img[((N - s.north) / s.rn) ** 2 + ((E - s.east) / s.re) ** 2 <= 1] = SHALLOW
    for r in scene.channels:
        inside = (r.n0 <= N) & (r.n1 >= N) & (r.e0 <= E) & (r.e1 >= E)
        img[inside] = CHANNEL
        dash = (np.floor((E - r.e0) / 0.6) % 2 == 0) & (r.e0 <= E) & (r.e1 >= E)
        for n_edge in (r.n0, r.n1):  # dashed limits along the long (east) sides
            img[(np.abs(N - n_edge) <= 0.05) & dash] = INK
    for r in scene.restricted:
        inside = (r.n0 <= N) & (r.n1 >= N) & (r.e0 <= E) & (r.e1 >= E)
        hatch = np.abs(((N + E) / 0.7) % 1.0 - 0.5) < 0.09
        img[inside & hatch] = MAGENTA
        edge = inside & (
            (np.minimum(N - r.n0, r.n1 - N) <= 0.08) | (np.minimum(E - r.e0, r.e1 - E) <= 0.08)
        )
        img[edge] = MAGENTA
    for rn, re_ in scene.rocks:  # INT 1 K13-style cross with dots: ~0.9 m across
        dn, de = N - rn, E - re_
        arm = ((np.abs(dn) <= 0.08) & (np.abs(de) <= 0.45)) | (
            (np.abs(de) <= 0.08) & (np.abs(dn) <= 0.45)
        )
        dots = np.zeros_like(arm)
        for sn, se in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            dots |= (dn - sn * 0.25) ** 2 + (de - se * 0.25) ** 2 <= 0.08**2
        img[arm | dots] = INK
    for r in scene.hulls:
        img[(r.n0 <= N) & (r.n1 >= N) & (r.e0 <= E) & (r.e1 >= E)] = INK
    for d in scene.structures:
        dn, de = N - d.north, E - d.east
        img[dn**2 + de**2 <= d.radius**2] = INK
        if d.turbine:  # magenta three-blade symbol on the foundation
            ang = np.arctan2(de, dn)
            rr = np.hypot(dn, de)
            blade = (np.abs(((ang / (2 * math.pi / 3)) % 1.0) - 0.5) > 0.44) & (
                rr <= 0.8 * d.radius
            )
            img[blade | (rr <= 0.25 * d.radius) & (rr >= 0.18 * d.radius)] = MAGENTA
    _soundings(scene, img, N, E, k, rng)
    # anti-alias, scan noise, JPEG
    H, W = img.shape[0] // SUPERSAMPLE, img.shape[1] // SUPERSAMPLE
    img = img[: H * SUPERSAMPLE, : W * SUPERSAMPLE].reshape(H, SUPERSAMPLE, W, SUPERSAMPLE, 3)
    img = img.mean(axis=(1, 3)) + rng.normal(0.0, scene.noise_sigma, (H, W, 3))
    pil = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
    buf = io.BytesIO()
    pil.save(buf, format="JPEG", quality=scene.jpeg_quality)
    pixels = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
    return GeoRaster(pixels, scene.georef())


def _soundings(
    scene: Scene, img: np.ndarray, N: np.ndarray, E: np.ndarray, k: int, rng: np.random.Generator
) -> None:
    """Scatter depth figures (2 digits, 0.1 m strokes) over open and shallow water."""
    n0, n1, e0, e1 = scene.bounds
    count = int((n1 - n0) * (e1 - e0) * scene.soundings_per_m2)
    px = k // PX_PER_M  # supersampled pixels per final pixel
    for _ in range(count):
        n, e = rng.uniform(n0 + 1, n1 - 1), rng.uniform(e0 + 1, e1 - 1)
        if scene.classes_at(np.array(n), np.array(e)) not in (0, 1):
            continue
        r0, c0 = int((n1 - n) * k), int((e - e0) * k)
        for d, digit in enumerate(rng.integers(0, 10, size=2)):
            bits = np.array([int(b) for b in _DIGITS[digit]], dtype=bool).reshape(5, 3)
            glyph = np.kron(bits, np.ones((px, px), dtype=bool))
            rr, cc = r0, c0 + d * 4 * px
            sub = img[rr : rr + glyph.shape[0], cc : cc + glyph.shape[1]]
            sub[glyph[: sub.shape[0], : sub.shape[1]]] = INK


def truth(scene: Scene, raster: GeoRaster, row: int, col: int) -> tuple[str, bool]:
    """Ground-truth (class, wind_turbine) of a cell: largest-area class on a 10x10 sample."""
    nmin, nmax, emin, emax = raster.cell_bounds(row, col)
    s = (np.arange(10) + 0.5) / 10
    N, E = np.meshgrid(nmin + s * CELL_M, emin + s * CELL_M, indexing="ij")
    for rn, re_ in scene.rocks:
        if nmin <= rn < nmax and emin <= re_ < emax:
            return "submerged_rock", False
    idx = scene.classes_at(N, E)
    counts = np.bincount(idx.ravel(), minlength=len(TRUTH_ORDER))
    cls = TRUTH_ORDER[int(np.argmax(counts))]
    turbine = False
    if cls == "surface_obstacle":
        cn, ce = 0.5 * (nmin + nmax), 0.5 * (emin + emax)
        turbine = any(
            math.hypot(cn - d.north, ce - d.east) <= d.radius + 0.71
            for d in scene.structures
            if d.turbine
        )
    return cls, turbine


# Extra chart features per ASV mission (beyond its towers), placed in the route corridors so the
# evaluation sees all six classes. Dev scenes (for tuning the chart classifier) and evaluation
# scenes (held out) are different missions and different seeds.
SCENE_EXTRAS: dict[str, dict] = {
    "avoid_tower": dict(
        shallows=[Ellipse(6.0, -1.0, 3.0, 2.5)],
        channels=[Rect(22.0, 35.0, -1.5, 1.5)],
        restricted=[Rect(24.0, 30.0, -6.5, -3.0)],
        rocks=[(5.4, -1.6), (27.3, 4.4)],
    ),
    "slalom": dict(
        shallows=[Ellipse(30.0, 3.0, 3.0, 2.0)],
        channels=[Rect(0.0, 6.0, -1.2, 1.2)],
        restricted=[Rect(4.0, 8.0, -7.0, -3.5)],
        rocks=[(18.4, 2.7), (31.6, -2.4)],
    ),
    "obstacle_field": dict(
        shallows=[Ellipse(4.0, 4.0, 2.5, 3.0)],
        channels=[Rect(30.0, 38.0, 4.0, 7.5)],
        restricted=[Rect(14.0, 18.0, -7.0, -4.0)],
        rocks=[(15.5, 3.5)],
    ),
    "diagonal_survey": dict(
        shallows=[Ellipse(12.0, 9.0, 3.0, 3.0)],
        channels=[Rect(0.0, 5.0, -1.0, 2.0)],
        restricted=[Rect(18.0, 22.0, 8.0, 11.0)],
        rocks=[(7.3, 6.6), (20.5, 15.2)],
    ),
}
EVAL_MISSIONS = ("avoid_tower", "slalom")
DEV_MISSIONS = ("obstacle_field", "diagonal_survey")
MARGIN_M = 8.0


def scene_for(m: Mission, extras: bool = True) -> Scene:
    """The chart scene of an ASV mission: its true towers (and moored boxes), plus the extra
    features of SCENE_EXTRAS unless ``extras`` is False (then the chart shows exactly the
    obstacles the hand-specified boxes stand for)."""
    extras = SCENE_EXTRAS.get(m.name, {}) if extras else {}
    structures = [Disc(c.center[0], c.center[1], c.radius, True, c.label) for c in m.cylinders_true]
    hulls = [
        Rect(
            b.center[0] - b.half[0],
            b.center[0] + b.half[0],
            b.center[1] - b.half[1],
            b.center[1] + b.half[1],
        )
        for b in m.boxes_true
    ]
    pts = [m.start[:2], m.goal[:2]] + [[d.north, d.east] for d in structures]
    for r in extras.get("channels", []) + extras.get("restricted", []) + hulls:
        pts += [[r.n0, r.e0], [r.n1, r.e1]]
    ns, es = [p[0] for p in pts], [p[1] for p in pts]
    bounds = (
        math.floor(min(ns) - MARGIN_M),
        math.ceil(max(ns) + MARGIN_M),
        math.floor(min(es) - MARGIN_M),
        math.ceil(max(es) + MARGIN_M),
    )
    return Scene(name=m.name, bounds=bounds, structures=structures, hulls=hulls, **extras)
