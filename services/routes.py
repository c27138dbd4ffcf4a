"""Collision-free horizontal routes around a mission's boxes, shared by planning (the
geometric candidates) and mapping (the corridor the chart is classified along).

A visibility graph over the box corners, pushed out by :data:`CORNER_MARGIN_M`, searched with
Dijkstra, plus alternatives that forbid one corner of the best route at a time (other
topologies: the other side of a tower).
"""

from __future__ import annotations

import heapq
import math
from itertools import pairwise

from services.domain import Mission

CORNER_MARGIN_M = 1.0  # corners sit this far outside each box (sigmoid field ~1e-4 there)
MAX_ROUTES = 4


def _boxes_2d(m: Mission) -> list[tuple[float, float, float, float]]:
    """Planner boxes as (xmin, xmax, ymin, ymax) that matter for the horizontal route."""
    out = []
    if m.platform == "auv":
        zs = (m.start[2], m.goal[2])
        z_lo, z_hi = min(zs) - 1.0, max(zs) + 1.0
    for b in m.boxes:
        if m.platform == "auv" and (
            b.center[2] + b.half[2] < z_lo or b.center[2] - b.half[2] > z_hi
        ):
            continue  # entirely above or below the depths we travel at
        cx, cy = b.center[0], b.center[1]
        out.append((cx - b.half[0], cx + b.half[0], cy - b.half[1], cy + b.half[1]))
    return out


def _seg_hits_box(
    p: tuple[float, float], q: tuple[float, float], box: tuple[float, float, float, float]
) -> bool:
    """Segment p-q intersects the open box (Liang-Barsky clipping)."""
    x0, x1, y0, y1 = box
    eps = 1e-9
    t0, t1 = 0.0, 1.0
    dx, dy = q[0] - p[0], q[1] - p[1]
    for pk, qk in ((-dx, p[0] - x0), (dx, x1 - p[0]), (-dy, p[1] - y0), (dy, y1 - p[1])):
        if abs(pk) < eps:
            if qk <= eps:
                return False
        else:
            t = qk / pk
            if pk < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
    return t1 - t0 > eps


def _free(p, q, boxes) -> bool:
    return not any(_seg_hits_box(p, q, b) for b in boxes)


def _shortest(nodes: list[tuple[float, float]], boxes, banned: set[int]) -> list[int] | None:
    """Dijkstra from node 0 to node 1 over the visibility graph."""
    dist = {0: 0.0}
    prev: dict[int, int] = {}
    heap = [(0.0, 0)]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if u == 1:
            path = [1]
            while path[-1] != 0:
                path.append(prev[path[-1]])
            return path[::-1]
        for v in range(len(nodes)):
            if v in done or v in banned or not _free(nodes[u], nodes[v], boxes):
                continue
            nd = d + math.dist(nodes[u], nodes[v])
            if nd < dist.get(v, math.inf):
                dist[v], prev[v] = nd, u
                heapq.heappush(heap, (nd, v))
    return None


def routes(m: Mission) -> list[list[tuple[float, float]]]:
    """Up to MAX_ROUTES distinct horizontal waypoint routes, shortest first."""
    boxes = _boxes_2d(m)
    start, goal = (m.start[0], m.start[1]), (m.goal[0], m.goal[1])
    nodes = [start, goal]
    c = CORNER_MARGIN_M
    for x0, x1, y0, y1 in boxes:
        for x, y in ((x0 - c, y0 - c), (x0 - c, y1 + c), (x1 + c, y0 - c), (x1 + c, y1 + c)):
            if not any(b[0] < x < b[1] and b[2] < y < b[3] for b in boxes):
                nodes.append((x, y))
    best = _shortest(nodes, boxes, set())
    if best is None:
        return []
    found = [best]
    for n in best[1:-1]:
        alt = _shortest(nodes, boxes, {n})
        if alt is not None and alt not in found:
            found.append(alt)
    found.sort(key=lambda p: sum(math.dist(nodes[a], nodes[b]) for a, b in pairwise(p)))
    return [[nodes[i] for i in p] for p in found[:MAX_ROUTES]]
