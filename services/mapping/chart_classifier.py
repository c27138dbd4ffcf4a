"""Deterministic chart-colour classifier: the fallback when the VLM is unavailable.

Reads a cell the way a navigator reads a paper chart (INT 1 / S-52 conventions, see
:mod:`services.mapping.render` for the palette): every pixel is snapped to the nearest chart
colour, then

- mostly black/magenta ink -> a charted structure (``surface_obstacle``; a magenta symbol on it
  -> ``wind_turbine``); mostly buff -> land (``surface_obstacle``);
- magenta hatch without solid ink -> ``restricted_zone``;
- a rock cross (a horizontal and a vertical ink stroke of at least ROCK_ARM_M crossing, not
  inside solid ink) centred in the cell -> ``submerged_rock``; depth figures and dashed limits
  have shorter strokes and are ignored;
- otherwise the majority tint: white ``open_water``, blue ``shallow_water``, grey
  ``navigable_channel``.

Confidence is the purity of the deciding evidence, so mixed cells at feature edges score low and
are flagged for review.
"""

from __future__ import annotations

import numpy as np

from services.mapping.classes import TRAVERSABILITY, CellClass, CellPatch
from services.mapping.render import CHANNEL, DEEP, INK, LAND, MAGENTA, SHALLOW

_PALETTE = np.array([DEEP, SHALLOW, CHANNEL, LAND, INK, MAGENTA], dtype=np.float32)
_DEEP, _SHALLOW, _CHANNEL, _LAND, _INK, _MAG = range(6)
STRUCTURE_MIN = 0.5  # ink+magenta share of a cell that makes it a structure
LAND_MIN = 0.5
RESTRICTED_MIN = 0.06  # magenta hatch share (full hatch ~0.2)
ROCK_ARM_M = 0.75  # rock crosses are ~0.9 m across; digits 0.5 m, dashes 0.6 m
ROCK_MAX_M = 1.2


def _labels(px: np.ndarray) -> np.ndarray:
    """Chart colour index per pixel, ``(h, w)`` int: saturated red-blue -> magenta, dark ->
    ink (anti-aliased grey edges of black strokes count as ink, not as a tint), otherwise the
    nearest tint."""
    x = px.astype(np.float32)
    d = ((x[..., None, :] - _PALETTE[:4]) ** 2).sum(-1)
    out = d.argmin(-1)
    lum = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    out[lum < 120] = _INK
    magenta = (x[..., 0] - x[..., 1] > 70) & (x[..., 2] - x[..., 1] > 40)
    out[magenta] = _MAG
    return out


def _run_lengths(mask: np.ndarray) -> np.ndarray:
    """Length of the horizontal run of True each pixel belongs to, ``(h, w)``."""
    h, w = mask.shape
    out = np.zeros((h, w), dtype=np.int32)
    for r in range(h):
        row = np.concatenate(([0], mask[r].astype(np.int8), [0]))
        d = np.diff(row)
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        for s, e in zip(starts, ends, strict=True):
            out[r, s:e] = e - s
    return out


def _rock_centre_in_core(ink: np.ndarray, core_box: tuple[int, int, int, int], arm_px: int) -> bool:
    """A long horizontal and a long vertical ink stroke cross inside the core cell."""
    h_len, v_len = _run_lengths(ink), _run_lengths(ink.T).T
    longest = int(arm_px * ROCK_MAX_M / ROCK_ARM_M)  # longer strokes are edges of solid ink
    horiz = (h_len >= arm_px) & (h_len <= longest)
    vert = (v_len >= arm_px) & (v_len <= longest)
    r0, r1, c0, c1 = core_box
    for r, c in zip(*np.nonzero(horiz & vert), strict=True):
        if not (r0 <= r < r1 and c0 <= c < c1):
            continue
        win = ink[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3]
        if win.mean() <= 0.7:  # a cross, not the inside of a solid structure
            return True
    return False


class ChartColourClassifier:
    name = "chart"

    def classify(self, patches: list[CellPatch]) -> list[CellClass]:
        return [self._one(p) for p in patches]

    def _one(self, p: CellPatch) -> CellClass:
        core = _labels(np.asarray(p.core))
        ctx_px = np.asarray(p.context)
        ctx = _labels(ctx_px)
        f = np.bincount(core.ravel(), minlength=6) / core.size
        structure = f[_INK] + f[_MAG]
        if structure >= STRUCTURE_MIN and f[_INK] >= 0.3:
            fc = np.bincount(ctx.ravel(), minlength=6) / ctx.size
            turbine = bool(fc[_MAG] >= 0.01)
            return self._answer("surface_obstacle", turbine, 0.5 + min(0.5, structure - 0.25))
        if f[_LAND] >= LAND_MIN:
            return self._answer("surface_obstacle", False, 0.5 + min(0.5, f[_LAND] - 0.25))
        if f[_MAG] >= RESTRICTED_MIN and f[_INK] < 0.3:
            return self._answer("restricted_zone", False, min(1.0, 0.55 + 2.5 * f[_MAG]))
        # rock cross: locate the core inside the context patch
        h, w = core.shape
        r0 = h if p.row > 0 else 0  # the context has one cell of margin unless at the edge
        c0 = w if p.col > 0 else 0
        arm_px = max(3, round(ROCK_ARM_M * w))
        if f[_INK] > 0.02 and _rock_centre_in_core(ctx == _INK, (r0, r0 + h, c0, c0 + w), arm_px):
            return self._answer("submerged_rock", False, 0.9)
        water = f[[_DEEP, _SHALLOW, _CHANNEL]]
        total = water.sum()
        if total <= 0:
            return self._answer("surface_obstacle", False, 0.3)
        k = int(np.argmax(water))
        cls = ("open_water", "shallow_water", "navigable_channel")[k]
        purity = float(water[k] / total)
        return self._answer(cls, False, purity * (1.0 - min(0.3, structure)))

    @staticmethod
    def _answer(cls: str, turbine: bool, conf: float) -> CellClass:
        return CellClass(cls, turbine, TRAVERSABILITY[cls], float(round(conf, 3)), "chart")
