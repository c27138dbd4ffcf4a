"""Which cells to classify: a corridor around the candidate routes, grown along obstacles.

The paper queries only cells within 3x the vehicle beam of the candidate routes (about 400 per
mission). Routes come from the straight line and the geometric candidates
(:func:`services.routes.routes`) around the boxes found so far. An obstacle cut by
the corridor edge would give a truncated box, so the corridor then grows into every unclassified
neighbour of a non-traversable cell until each obstacle is ringed by traversable cells.
"""

from __future__ import annotations

import numpy as np

from services.mapping.raster import GeoRaster

BLUEBOAT_BEAM_M = 0.6  # hull beam, about 0.6 m (reference/vehicles.md, unverified there)
CORRIDOR_BEAMS = 3.0  # the paper: cells within 3x the vehicle beam of a route


def corridor_cells(
    raster: GeoRaster,
    routes: list[list[tuple[float, float]]],
    half_width_m: float = CORRIDOR_BEAMS * BLUEBOAT_BEAM_M,
) -> set[tuple[int, int]]:
    """Cells (row, col) whose centre is within ``half_width_m`` of any route segment; routes
    are NED (north, east) waypoint lists."""
    rows, cols = np.meshgrid(np.arange(raster.rows), np.arange(raster.cols), indexing="ij")
    n0, e0 = raster.georef.top_left()
    cn, ce = n0 - (rows + 0.5), e0 + (cols + 0.5)
    near = np.zeros(rows.shape, dtype=bool)
    for route in routes:
        for (an, ae), (bn, be) in zip(route[:-1], route[1:], strict=True):
            dn, de = bn - an, be - ae
            L2 = dn * dn + de * de
            t = (
                np.zeros_like(cn)
                if L2 == 0
                else np.clip(((cn - an) * dn + (ce - ae) * de) / L2, 0, 1)
            )
            d2 = (cn - (an + t * dn)) ** 2 + (ce - (ae + t * de)) ** 2
            near |= d2 <= half_width_m**2
    return {(int(r), int(c)) for r, c in zip(*np.nonzero(near), strict=True)}


def growth(
    raster: GeoRaster, blocked: set[tuple[int, int]], known: set[tuple[int, int]]
) -> set[tuple[int, int]]:
    """Unclassified 8-neighbours (inside the raster) of the ``blocked`` cells."""
    out = set()
    for r, c in blocked:
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                q = (r + dr, c + dc)
                if q not in known and raster.contains_cell(*q):
                    out.add(q)
    return out
