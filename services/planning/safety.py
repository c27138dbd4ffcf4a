"""Is a predicted path safe to fly? A verdict a GUI cannot miss, beside the cost.

The cost's collision term is a smooth penalty, so a plan can be the best found and still cross
an obstacle box; this says so in plain words from the predicted positions themselves.
"""

from __future__ import annotations

import torch
from torch import Tensor

from services.domain import VEHICLE_RADIUS_M, Box, Mission

GOAL_TOLERANCE_M = 1.0  # the benchmarks' "goal reached" radius (services.planning.evaluate)


def box_distances(boxes: list[Box], positions: Tensor) -> Tensor:
    """Euclidean distance (m) from each position ``(T, D)`` to each box, ``(T, N)``; negative
    inside (minus the depth to the nearest face)."""
    c = torch.tensor([b.center for b in boxes], dtype=positions.dtype)  # (N, D)
    h = torch.tensor([b.half for b in boxes], dtype=positions.dtype)
    d = (positions[:, None, :] - c).abs() - h  # (T, N, D) per-axis excess over the half extent
    outside = d.clamp(min=0.0).norm(dim=-1)
    return torch.where(outside > 0, outside, d.amax(dim=-1))


def assess(mission: Mission, positions: Tensor, d_goal_m: float) -> dict:
    """The verdict on ``positions`` (``(T, D)`` m, the predicted path at the model's rate) and
    its predicted final goal distance: ``safe`` (no predicted entry into an obstacle box and the
    goal predicted within :data:`GOAL_TOLERANCE_M`), ``warnings`` (why not), and the smallest
    clearance (m) between the vehicle's hull (``VEHICLE_RADIUS_M``) and any box, and which."""
    warnings: list[str] = []
    out: dict = {"goal_tolerance_m": GOAL_TOLERANCE_M}
    if mission.boxes:
        dist = box_distances(mission.boxes, positions.detach())  # (T, N)
        per_box = dist.amin(dim=0)
        for i in (per_box <= 0).nonzero().flatten().tolist():
            label = mission.boxes[i].label or "unnamed"
            warnings.append(f"the predicted path enters obstacle box {i} ({label})")
        k = int(per_box.argmin())
        out["min_clearance_m"] = round(float(per_box[k]) - VEHICLE_RADIUS_M[mission.platform], 3)
        out["closest_box"] = k
    if d_goal_m > GOAL_TOLERANCE_M:
        warnings.append(
            f"the predicted path ends {d_goal_m:.2f} m from the goal (more than "
            f"{GOAL_TOLERANCE_M} m)"
        )
    return {"safe": not warnings, "warnings": warnings, **out}
