"""The five benchmark missions per platform, stages of a wind-farm inspection.

The data lives in ``auv.json`` / ``asv.json`` next to this file: start pose, goal, environment,
the true obstacle geometry (vertical cylinders for turbine towers / monopiles, boxes for cable
trays, scour protection and moored vessels) and the planner's inflated boxes. Inflation follows
the paper's ``r_inflate = r_vehicle + r_safety + v_c * t_step`` (see :func:`inflate`).
"""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

from services.domain import VEHICLE_RADIUS_M, Box, Cylinder, Mission

_DIR = Path(__file__).resolve().parent
MISSION_NAMES = {
    "auv": ("straight_line", "diagonal_descent", "avoid_turbine", "slalom", "obstacle_field"),
    "asv": ("straight_line", "diagonal_survey", "avoid_tower", "slalom", "obstacle_field"),
}
SAFETY_M = {"auv": 0.3, "asv": 0.4}  # r_safety: navigation uncertainty margin (assumption)
T_STEP_S = 1.0  # t_step: drift time allowed between replans


def inflation_m(platform: str, current_speed: float) -> float:
    """The paper's ``r_inflate = r_vehicle + r_safety + v_c * t_step`` (m)."""
    return VEHICLE_RADIUS_M[platform] + SAFETY_M[platform] + current_speed * T_STEP_S


def inflate(
    platform: str,
    cylinders: list[Cylinder],
    boxes: list[Box],
    current_speed: float,
    workspace_z: tuple[float, float] = (0.0, 30.0),
) -> list[Box]:
    """Planner boxes: each true obstacle's bounding box grown by ``r_inflate``."""
    r = inflation_m(platform, current_speed)
    out = []
    for c in cylinders:
        h = c.radius + r
        if platform == "asv":
            out.append(Box(center=list(c.center), half=[h, h], label=c.label))
        else:
            z0, z1 = max(c.z[0], workspace_z[0]), min(c.z[1], workspace_z[1])
            out.append(
                Box(
                    center=[*c.center, 0.5 * (z0 + z1)],
                    half=[h, h, 0.5 * (z1 - z0) + r],
                    label=c.label,
                )
            )
    for b in boxes:
        out.append(Box(center=list(b.center), half=[x + r for x in b.half], label=b.label))
    return out


@cache
def _load(platform: str) -> dict[str, Mission]:
    raw = json.loads((_DIR / f"{platform}.json").read_text())
    return {m["name"]: Mission.model_validate(m) for m in raw["missions"]}


def load_mission(platform: str, name: str) -> Mission:
    """A benchmark mission; ``KeyError`` names the known missions."""
    missions = _load(platform)
    if name not in missions:
        raise KeyError(f"unknown {platform} mission {name!r}; known: {', '.join(missions)}")
    return missions[name].model_copy(deep=True)


def all_missions(platform: str) -> list[Mission]:
    return [load_mission(platform, n) for n in MISSION_NAMES[platform]]


def current_speed(m: Mission) -> float:
    return math.hypot(*m.environment.current_ned)
