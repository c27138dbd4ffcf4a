"""The safety verdict: predicted entry into a box and a goal left short are flagged."""

from __future__ import annotations

import torch

from services.domain import Box, Mission
from services.planning.safety import assess, box_distances


def test_box_distances_outside_inside_and_corner() -> None:
    b = Box(center=[0.0, 0.0], half=[1.0, 2.0])
    p = torch.tensor([[3.0, 0.0], [0.0, 0.5], [4.0, 6.0]])
    d = box_distances([b], p)[:, 0]
    assert torch.allclose(d, torch.tensor([2.0, -1.0, 5.0]))


def test_a_path_through_a_box_or_short_of_the_goal_is_unsafe() -> None:
    m = Mission(
        platform="asv",
        start=[0, 0, 0],
        goal=[10, 0],
        boxes=[Box(center=[5.0, 0.0], half=[1.0, 1.0], label="tower")],
    )
    through = torch.stack([torch.linspace(0, 10, 101), torch.zeros(101)], dim=1)
    v = assess(m, through, d_goal_m=0.2)
    assert not v["safe"] and v["warnings"] == ["the predicted path enters obstacle box 0 (tower)"]
    assert v["min_clearance_m"] < 0 and v["closest_box"] == 0
    around = torch.stack([torch.linspace(0, 10, 101), torch.full((101,), 3.0)], dim=1)
    v = assess(m, around, d_goal_m=0.2)
    assert v["safe"] and v["warnings"] == [] and abs(v["min_clearance_m"] - (2.0 - 0.6)) < 1e-6
    v = assess(m, around, d_goal_m=1.7)
    assert not v["safe"] and "ends 1.70 m from the goal" in v["warnings"][0]
