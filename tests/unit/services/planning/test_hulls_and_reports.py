"""The hull family, replans inside steps, and replans from measured telemetry in the executor."""

from __future__ import annotations

from dataclasses import replace

import torch

from models.sim.hifi import ASV_HIFI, make_hifi_vehicle
from models.sim.hulls import FACTORS, THRUSTER_GAIN, perturbed_hull
from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission, Skeleton, Step
from services.planning import replan
from services.planning.evaluate import execute_trials


def test_hulls_are_seeded_and_within_their_ranges() -> None:
    a, b = perturbed_hull("asv", 3), perturbed_hull("asv", 4)
    assert a == perturbed_hull("asv", 3) and a != b
    for hull in (a, b, perturbed_hull("auv", 0)):
        base = ASV_HIFI if len(hull.thruster_gains) == 2 else None
        if base is not None:
            for k, (lo, hi) in FACTORS.items():
                assert lo * getattr(base, k) <= getattr(hull, k) <= hi * getattr(base, k)
        assert all(THRUSTER_GAIN[0] <= g <= THRUSTER_GAIN[1] for g in hull.thruster_gains)
    veh = make_hifi_vehicle("asv", replace(ASV_HIFI, thruster_gains=(1.0, 0.5)))
    f = veh.thruster_curve(torch.tensor([0.5, 0.5]))
    assert f[1] == 0.5 * f[0]  # the starboard thruster pulls half


def test_reports_inside_steps_retime_them_from_measured_telemetry(monkeypatch) -> None:
    monkeypatch.setattr(replan, "DEFAULT", replace(replan.DEFAULT, rounds=1))
    m = Mission.model_validate(
        {"name": "leg", "platform": "asv", "start": [0, 0, 0], "goal": [8, 0]}
    )
    sk = Skeleton(steps=[Step(macro="move_forward", duration=11.0)], source="test")
    model = physics_only_model("asv")
    kw = dict(model=model, mpc=True, sim="hifi", telemetry="measured")
    end_only, every_2s = (
        execute_trials(m, sk, [0], report_s=r, hull=perturbed_hull("asv", 0), **kw)[0]
        for r in (0.0, 2.0)
    )
    assert end_only.replans == []  # one step: nothing ends before the plan does
    mids = [r for r in every_2s.replans if r["mid_step"]]
    assert len(mids) >= 3  # every 2 s of the (re-timed, so longer or shorter) step
    # the re-timed step ends nearer the goal than the plan that was never corrected
    assert every_2s.d_goal_m < end_only.d_goal_m, (every_2s.d_goal_m, end_only.d_goal_m)
