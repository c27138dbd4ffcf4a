"""Non-traversable cells -> tight axis-aligned obstacle boxes for the planner.

A rectangle cover, not one bounding box per blob: row runs of obstacle cells are extended
downward while the next row has the same run, so every box covers only obstacle cells and the
union of boxes is exactly the obstacle cells. If that gives more boxes than the planner accepts,
the pair whose merged bounding box adds the least free area is merged until it fits. Each box is
then inflated by the paper's ``r_inflate = r_vehicle + r_safety + v_c * t_step``
(:func:`services.scenarios.inflation_m`, the same rule as the hand-specified boxes).
"""

from __future__ import annotations

from dataclasses import dataclass

from services.domain import MAX_OBSTACLES, Box
from services.mapping.raster import GeoRaster


@dataclass
class CellRect:
    """Rows r0..r1-1, cols c0..c1-1 of the cell grid, and the cells it covers."""

    r0: int
    r1: int
    c0: int
    c1: int

    def area(self) -> int:
        return (self.r1 - self.r0) * (self.c1 - self.c0)

    def union(self, o: CellRect) -> CellRect:
        return CellRect(
            min(self.r0, o.r0), max(self.r1, o.r1), min(self.c0, o.c0), max(self.c1, o.c1)
        )


def rectangle_cover(cells: set[tuple[int, int]]) -> list[CellRect]:
    """Disjoint rectangles whose union is exactly ``cells`` ((row, col) pairs)."""
    left = set(cells)
    out: list[CellRect] = []
    for r, c in sorted(cells):
        if (r, c) not in left:
            continue
        c1 = c
        while (r, c1 + 1) in left:
            c1 += 1
        r1 = r
        while all((r1 + 1, k) in left for k in range(c, c1 + 1)):
            r1 += 1
        for rr in range(r, r1 + 1):
            for k in range(c, c1 + 1):
                left.discard((rr, k))
        out.append(CellRect(r, r1 + 1, c, c1 + 1))
    return out


def limit_boxes(
    rects: list[CellRect], cells: set[tuple[int, int]], max_boxes: int = MAX_OBSTACLES
) -> list[CellRect]:
    """Merge rectangles (least added free-cell area first) until at most ``max_boxes``."""
    rects = list(rects)
    while len(rects) > max_boxes:
        best = None
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                u = rects[i].union(rects[j])
                free = u.area() - sum(
                    1 for r in range(u.r0, u.r1) for c in range(u.c0, u.c1) if (r, c) in cells
                )
                if best is None or free < best[0]:
                    best = (free, i, j, u)
        _, i, j, u = best
        rects = [r for k, r in enumerate(rects) if k not in (i, j)] + [u]
    return rects


def to_boxes(
    raster: GeoRaster, rects: list[CellRect], r_inflate: float, labels: list[str] | None = None
) -> list[Box]:
    """NED boxes ([north, east] centre and half extents) of the rectangles, inflated."""
    out = []
    for k, rc in enumerate(rects):
        n_lo, _, e_lo, _ = raster.cell_bounds(rc.r1 - 1, rc.c0)
        _, n_hi, _, e_hi = raster.cell_bounds(rc.r0, rc.c1 - 1)
        out.append(
            Box(
                center=[0.5 * (n_lo + n_hi), 0.5 * (e_lo + e_hi)],
                half=[0.5 * (n_hi - n_lo) + r_inflate, 0.5 * (e_hi - e_lo) + r_inflate],
                label=labels[k] if labels else "",
            )
        )
    return out


def box_error_m(reference: Box, derived: list[Box]) -> float | None:
    """Largest edge distance (m) between ``reference`` and the bounding box of the derived
    boxes centred inside it (the pieces of that obstacle's rectangle cover); None when there
    are none (the obstacle was missed)."""
    hits = [b for b in derived if reference.contains(b.center)]
    if not hits:
        return None
    err = 0.0
    for k in range(len(reference.center)):
        lo = min(b.center[k] - b.half[k] for b in hits)
        hi = max(b.center[k] + b.half[k] for b in hits)
        err = max(
            err,
            abs(lo - (reference.center[k] - reference.half[k])),
            abs(hi - (reference.center[k] + reference.half[k])),
        )
    return err
