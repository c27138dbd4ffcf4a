"""Mission validation and the benchmark scenarios."""

import math
import re

import pytest
from pydantic import ValidationError

from services.domain import Mission, Skeleton, Step
from services.planning.evaluate import collided
from services.scenarios import MISSION_NAMES, all_missions, load_mission

OBSTACLE_MISSIONS = {
    "auv": ("avoid_turbine", "slalom", "obstacle_field"),
    "asv": ("avoid_tower", "slalom", "obstacle_field"),
}


@pytest.mark.parametrize("platform", ["auv", "asv"])
def test_five_missions_load(platform: str) -> None:
    ms = all_missions(platform)
    assert [m.name for m in ms] == list(MISSION_NAMES[platform])


@pytest.mark.parametrize("platform", ["auv", "asv"])
def test_straight_line_collides_on_obstacle_missions(platform: str) -> None:
    for name in OBSTACLE_MISSIONS[platform]:
        m = load_mission(platform, name)
        d = m.dim
        a, b = m.start[:d], m.goal
        hits = sum(
            collided(m, [a[k] + (b[k] - a[k]) * i / 200 for k in range(d)]) for i in range(201)
        )
        assert hits > 0, f"{platform} {name}: the straight line must collide"


@pytest.mark.parametrize("platform", ["auv", "asv"])
def test_planner_boxes_cover_the_true_obstacles(platform: str) -> None:
    for m in all_missions(platform):
        for c in m.cylinders_true:
            assert any(
                b.contains([*c.center, *(b.center[2:] if m.dim == 3 else [])]) for b in m.boxes
            )


def _asv(**kw) -> dict:
    doc = {"platform": "asv", "start": [0, 0, 0], "goal": [10, 0]}
    doc.update(kw)
    return doc


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_asv(goal=[float("nan"), 0]), "goal[0] must be a finite number"),
        (_asv(start=[900, 0, 0]), "start is outside the workspace"),
        (_asv(goal=[1, 2, 3]), "goal must have 2 values for asv"),
        (_asv(boxes=[{"center": [10, 0], "half": [1, 1]}]), "goal is inside obstacle box 0"),
        (_asv(boxes=[{"center": [10, 0], "half": [-1, 1]}]), "half extents must be in"),
        (_asv(platform="rov"), "Input should be 'auv' or 'asv'"),
        (_asv(environment={"current_ned": [5, 0]}), "current speed above 3 m/s"),
        (_asv(boxes=[{"center": [5, 5], "half": [1, 1]}] * 65), "at most 64 items"),
        ({"platform": "auv", "start": [0, 0, 400, 0], "goal": [1, 1, 1]}, "depth must be in"),
    ],
)
def test_invalid_missions_name_the_problem(doc: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=re.escape(message)):
        Mission.model_validate(doc)


def test_auv_short_pose_is_expanded() -> None:
    m = Mission.model_validate({"platform": "auv", "start": [0, 0, 2, 1.0], "goal": [5, 0, 2]})
    assert m.start == [0, 0, 2, 0.0, 0.0, 1.0]


def test_skeleton_rejects_sway_for_the_asv() -> None:
    sk = Skeleton(steps=[Step(macro="sway_left", duration=2.0)])
    with pytest.raises(ValueError, match="'sway_left' is not a asv macro"):
        sk.validate_for("asv")
    assert sk.validate_for("auv") is sk


def test_cylinder_distance() -> None:
    m = load_mission("asv", "avoid_tower")
    c = m.cylinders_true[0]
    assert c.distance(c.center) == 0.0
    assert math.isclose(c.distance([c.center[0] + c.radius + 1.0, c.center[1]]), 1.0)
