"""The legs a waypoint follower flies: the predicted path reduced to its turn points, each leg
with the ground speed the plan holds on it.

Ramer-Douglas-Peucker on the 1 Hz predicted path: a point is kept where dropping it would move
the path by more than ``TURN_TOLERANCE_M``, so straight runs become one leg and a turning arc
several. Each leg's speed is its length over its duration, and a speed command goes out where
that changes by more than ``SPEED_STEP_MPS`` (a speed change on a straight run is averaged over
the run: the macro skeletons change speed where they turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TURN_TOLERANCE_M = 0.25  # under the ASV's 0.6 m radius and the benchmarks' 1 m goal radius
SPEED_STEP_MPS = 0.1  # a change of speed below this is not a new speed command
MIN_SPEED_MPS = 0.05  # slower legs (turns in place, holds) keep the previous speed command


@dataclass(frozen=True)
class Leg:
    """A leg ending at ``end`` (local NED m, 2 or 3 values) after ``t_end`` s of the plan,
    flown at ``speed_mps`` over the ground (its length over its duration)."""

    end: list[float]
    t_end: float
    speed_mps: float


def _dist_to_segment(p: list[float], a: list[float], b: list[float]) -> float:
    ab = [y - x for x, y in zip(a, b, strict=True)]
    ap = [y - x for x, y in zip(a, p, strict=True)]
    L2 = sum(c * c for c in ab)
    dot = sum(x * y for x, y in zip(ap, ab, strict=True))
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, dot / L2))
    return math.dist(p, [x + t * c for x, c in zip(a, ab, strict=True)])


def _rdp(path: list[list[float]], lo: int, hi: int, keep: set[int]) -> None:
    stack = [(lo, hi)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        k, d = max(
            ((m, _dist_to_segment(path[m], path[i], path[j])) for m in range(i + 1, j)),
            key=lambda x: x[1],
        )
        if d > TURN_TOLERANCE_M:
            keep.add(k)
            stack += [(i, k), (k, j)]


def _speed(path: list[list[float]], i: int, j: int) -> float:
    return sum(math.dist(path[m], path[m + 1]) for m in range(i, j)) / max(j - i, 1)


def legs(path: list[list[float]]) -> list[Leg]:
    """The legs of a path sampled at 1 Hz (``path[k]`` at ``k`` s; at least one point)."""
    if len(path) < 2:
        return []
    keep = {0, len(path) - 1}
    _rdp(path, 0, len(path) - 1, keep)
    idx = sorted(keep)
    return [
        Leg(end=list(path[j]), t_end=float(j), speed_mps=_speed(path, i, j))
        for i, j in zip(idx, idx[1:], strict=False)
    ]


def speed_commands(ls: list[Leg]) -> list[float | None]:
    """Per leg, the speed to command before flying it, or None where the previous command
    holds (a change below ``SPEED_STEP_MPS``, or a leg slower than ``MIN_SPEED_MPS``)."""
    out: list[float | None] = []
    current: float | None = None
    for leg in ls:
        s = leg.speed_mps
        if s >= MIN_SPEED_MPS and (current is None or abs(s - current) > SPEED_STEP_MPS):
            current = round(s, 2)
            out.append(current)
        else:
            out.append(None)
    return out
