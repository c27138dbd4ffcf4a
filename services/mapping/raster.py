"""Georeferenced chart rasters and their 1 m cell grid.

Frames: the mission's local NED frame (x north, y east, metres). Image rows run south, columns
east. A georeference gives metres per pixel and where the image's top-left corner lies: either
in the local frame (``top_left_ned``) or geographically (``top_left_latlon``, WGS-84); with
``origin_latlon`` (the local frame's origin) cells also get latitude/longitude, which the live
forecast adapters need. Geographic offsets use a local flat-earth approximation, accurate to
centimetres over the few hundred metres a mission map covers.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
from PIL import Image, UnidentifiedImageError
from pydantic import BaseModel, ConfigDict, Field, model_validator

from services.geo import LocalFrame
from services.mapping.classes import CellPatch

CELL_M = 1.0  # the paper's 1 m x 1 m cells
MAX_PIXELS = 6000 * 6000  # refuse larger rasters (decoded RGB ~ 100 MB)
MAX_M_PER_PX = 0.25  # a cell must span at least 4 pixels to be classified
MIN_M_PER_PX = 0.01
CONSISTENT_M = 1.0  # top_left_ned and top_left_latlon may disagree by at most this


class MapInputError(ValueError):
    """The image or its georeference cannot be used (the message says what and how to fix)."""


def latlon_offset_m(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """(north, east) metres from (lat0, lon0) to (lat, lon) (:mod:`services.geo`)."""
    return LocalFrame(lat0, lon0).to_ned(lat, lon)


def ned_to_latlon(lat0: float, lon0: float, north: float, east: float) -> tuple[float, float]:
    return LocalFrame(lat0, lon0).to_latlon(north, east)


class Georef(BaseModel):
    """Where the image lies. ``m_per_px``: ground size of one pixel (m). Exactly one of
    ``top_left_ned`` ([north, east] m in the mission frame) or ``top_left_latlon`` ([lat, lon]
    deg) is required; ``origin_latlon`` ([lat, lon]) places the mission frame on the globe (with
    only ``top_left_latlon`` the frame's origin is the image's top-left corner)."""

    model_config = ConfigDict(extra="forbid")
    m_per_px: float = Field(ge=MIN_M_PER_PX, le=MAX_M_PER_PX)
    top_left_ned: list[float] | None = Field(None, min_length=2, max_length=2)
    top_left_latlon: list[float] | None = Field(None, min_length=2, max_length=2)
    origin_latlon: list[float] | None = Field(None, min_length=2, max_length=2)

    @model_validator(mode="after")
    def _check(self) -> Georef:
        for name in ("top_left_ned", "top_left_latlon", "origin_latlon"):
            v = getattr(self, name)
            if v is not None and not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be finite numbers")
        for name in ("top_left_latlon", "origin_latlon"):
            v = getattr(self, name)
            if v is not None and not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
                raise ValueError(f"{name} must be [lat, lon] in degrees")
        if self.top_left_ned is None and self.top_left_latlon is None:
            raise ValueError("georeference needs top_left_ned or top_left_latlon")
        if self.top_left_ned is not None and self.top_left_latlon is not None:
            if self.origin_latlon is None:
                raise ValueError("top_left_ned with top_left_latlon needs origin_latlon")
            n, e = latlon_offset_m(*self.origin_latlon, *self.top_left_latlon)
            err = math.hypot(n - self.top_left_ned[0], e - self.top_left_ned[1])
            if err > CONSISTENT_M:
                raise ValueError(
                    f"inconsistent georeference: top_left_latlon is {err:.1f} m "
                    "from top_left_ned (given origin_latlon)"
                )
        return self

    def top_left(self) -> tuple[float, float]:
        """NED (north, east) of the image's top-left corner, m."""
        if self.top_left_ned is not None:
            return self.top_left_ned[0], self.top_left_ned[1]
        if self.origin_latlon is None:
            return 0.0, 0.0
        return latlon_offset_m(*self.origin_latlon, *self.top_left_latlon)

    def cell_of(self, north: float, east: float) -> tuple[int, int]:
        """Grid (row, col) of a NED point (may lie outside the raster)."""
        n0, e0 = self.top_left()
        return int(math.floor((n0 - north) / CELL_M)), int(math.floor((east - e0) / CELL_M))

    def frame_origin_latlon(self) -> tuple[float, float] | None:
        if self.origin_latlon is not None:
            return self.origin_latlon[0], self.origin_latlon[1]
        if self.top_left_latlon is not None and self.top_left_ned is None:
            return self.top_left_latlon[0], self.top_left_latlon[1]
        return None


@dataclass(frozen=True)
class GeoRaster:
    """An RGB chart raster (``pixels`` uint8 ``(H, W, 3)``) with its georeference."""

    pixels: np.ndarray
    georef: Georef

    @property
    def rows(self) -> int:
        """Whole 1 m cells from top to bottom."""
        return int(math.floor(self.pixels.shape[0] * self.georef.m_per_px / CELL_M + 1e-9))

    @property
    def cols(self) -> int:
        return int(math.floor(self.pixels.shape[1] * self.georef.m_per_px / CELL_M + 1e-9))

    def cell_of(self, north: float, east: float) -> tuple[int, int]:
        """Grid (row, col) of a NED point (may lie outside the grid)."""
        return self.georef.cell_of(north, east)

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        n0, e0 = self.georef.top_left()
        return n0 - (row + 0.5) * CELL_M, e0 + (col + 0.5) * CELL_M

    def cell_bounds(self, row: int, col: int) -> tuple[float, float, float, float]:
        """(north_min, north_max, east_min, east_max) of a cell, m."""
        n0, e0 = self.georef.top_left()
        return (
            n0 - (row + 1) * CELL_M,
            n0 - row * CELL_M,
            e0 + col * CELL_M,
            e0 + (col + 1) * CELL_M,
        )

    def contains_cell(self, row: int, col: int) -> bool:
        return 0 <= row < self.rows and 0 <= col < self.cols

    def _px(self, row: int, col: int, margin: int) -> np.ndarray:
        k = CELL_M / self.georef.m_per_px
        r0, r1 = round((row - margin) * k), round((row + 1 + margin) * k)
        c0, c1 = round((col - margin) * k), round((col + 1 + margin) * k)
        H, W = self.pixels.shape[:2]
        return self.pixels[max(r0, 0) : min(r1, H), max(c0, 0) : min(c1, W)]

    def patch(self, row: int, col: int) -> CellPatch:
        n, e = self.cell_center(row, col)
        return CellPatch(row, col, n, e, self._px(row, col, 0), self._px(row, col, 1))

    def latlon(self, north: float, east: float) -> tuple[float, float] | None:
        o = self.georef.frame_origin_latlon()
        return None if o is None else ned_to_latlon(o[0], o[1], north, east)


def probe_image(data: bytes, georef: Georef, points: list[list[float]]) -> tuple[int, int]:
    """Check an upload without decoding its pixels: format, size, at least one cell, and that
    ``points`` ([north, east, ...] m) lie on the map. Returns (width, height) px."""
    try:
        img = Image.open(io.BytesIO(data))
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as exc:
        raise MapInputError(f"the image cannot be read: {exc}") from None
    if img.format not in ("PNG", "JPEG"):
        raise MapInputError(f"image format {img.format} is not supported (PNG or JPEG)")
    if img.width * img.height > MAX_PIXELS:
        raise MapInputError(
            f"raster {img.width}x{img.height} px is too large (at most "
            f"{MAX_PIXELS} px); crop it to the mission area"
        )
    n0, e0 = georef.top_left()
    h_m, w_m = img.height * georef.m_per_px, img.width * georef.m_per_px
    if h_m < CELL_M or w_m < CELL_M:
        raise MapInputError("the raster covers less than one 1 m cell; check m_per_px")
    for p in points:
        if not (n0 - h_m <= p[0] <= n0 and e0 <= p[1] <= e0 + w_m):
            raise MapInputError(
                f"point {p[:2]} lies outside the map (north {n0 - h_m:.1f}.."
                f"{n0:.1f}, east {e0:.1f}..{e0 + w_m:.1f} m)"
            )
    return img.width, img.height


def load_raster(data: bytes, georef: Georef) -> GeoRaster:
    """Decode a PNG/JPEG; raises :class:`MapInputError` for unreadable or oversized images."""
    try:
        img = Image.open(io.BytesIO(data))
        if img.format not in ("PNG", "JPEG"):
            raise MapInputError(f"image format {img.format} is not supported (PNG or JPEG)")
        if img.width * img.height > MAX_PIXELS:
            raise MapInputError(
                f"raster {img.width}x{img.height} px is too large (at most "
                f"{MAX_PIXELS} px); crop it to the mission area"
            )
        pixels = np.asarray(img.convert("RGB"))
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as exc:
        raise MapInputError(f"the image cannot be read: {exc}") from None
    raster = GeoRaster(pixels, georef)
    if raster.rows < 1 or raster.cols < 1:
        raise MapInputError("the raster covers less than one 1 m cell; check m_per_px")
    return raster
