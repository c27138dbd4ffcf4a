"""Generated mission families: seeded, unlike the five benchmark scenes, for measuring what a
user's missions get (latency, reach, soak and scale-out runs).

Each mission: a start pose with a random heading, a goal 15-40 m away in a random direction,
1-4 monopile towers (radius 0.5-1.5 m, true cylinders plus inflated planner boxes) placed near
the straight route so that they matter, a current up to 0.15 m/s; the AUV also changes depth
(2-12 m). Towers never cover the start or the goal.
"""

from __future__ import annotations

import math
import random

from services.domain import Cylinder, Environment, Mission
from services.scenarios import inflate


def generated_mission(platform: str, rng: random.Random, name: str = "generated") -> Mission:
    """One mission of the family from ``rng``."""
    dist = rng.uniform(15.0, 40.0)
    bearing = rng.uniform(-math.pi, math.pi)
    heading = rng.uniform(-math.pi, math.pi)
    start_xy = (rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0))
    goal_xy = (start_xy[0] + dist * math.cos(bearing), start_xy[1] + dist * math.sin(bearing))
    cur_speed, cur_dir = rng.uniform(0.0, 0.15), rng.uniform(-math.pi, math.pi)
    current = [cur_speed * math.cos(cur_dir), cur_speed * math.sin(cur_dir)]
    towers: list[Cylinder] = []
    for k in range(rng.randint(1, 4)):
        for _ in range(50):  # a place near the route, clear of start, goal and other towers
            f, off = rng.uniform(0.25, 0.8), rng.uniform(-3.0, 3.0)
            c = (
                start_xy[0] + f * (goal_xy[0] - start_xy[0]) - off * math.sin(bearing),
                start_xy[1] + f * (goal_xy[1] - start_xy[1]) + off * math.cos(bearing),
            )
            r = rng.uniform(0.5, 1.5)
            clear = r + 4.0
            if (
                math.dist(c, start_xy) > clear
                and math.dist(c, goal_xy) > clear
                and all(math.dist(c, t.center) > r + t.radius + 3.0 for t in towers)
            ):
                towers.append(Cylinder(center=list(c), radius=r, label=f"T{k + 1}"))
                break
    if platform == "asv":
        start, goal = [*start_xy, heading], list(goal_xy)
    else:
        z0, z1 = rng.uniform(2.0, 12.0), rng.uniform(2.0, 12.0)
        start, goal = [*start_xy, z0, 0.0, 0.0, heading], [*goal_xy, z1]
        current.append(0.0)
    boxes = inflate(platform, towers, [], cur_speed)
    return Mission(
        name=name,
        platform=platform,
        start=start,
        goal=goal,
        boxes=boxes,
        cylinders_true=towers,
        environment=Environment(current_ned=current),
        description="generated: 1-4 towers near a 15-40 m route",
    )


def generated_missions(platform: str, n: int, seed: int = 0) -> list[Mission]:
    """``n`` missions of the family for ``platform``, reproducible from ``seed``."""
    rng = random.Random(f"{platform}-{seed}")
    return [generated_mission(platform, rng, f"gen-{platform}-{seed}-{i}") for i in range(n)]
