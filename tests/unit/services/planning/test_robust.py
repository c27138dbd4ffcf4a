"""The scenario-mean plan cost of ``gradient_robust`` (services/planning/robust.py)."""

import math
from dataclasses import replace

import pytest
import torch

from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission
from services.planning.engine import Batch, PlanEvaluator, pad
from services.planning.optimizer import DEFAULT, optimize
from services.planning.robust import START_YAW_SIGMA_RAD, ScenarioPlanEvaluator, sigma_scenarios


def _mission(**extra) -> Mission:
    doc = {
        "platform": "asv",
        "start": [0, 0, 0],
        "goal": [8, 0],
        "environment": {"current_ned": [0.1, 0.3, 0.0]},
    }
    return Mission.model_validate({**doc, **extra})


def test_sigma_scenarios_put_each_uniform_error_at_its_bound() -> None:
    """Unscented points with n = 3: the uniform current errors sit at their bounds (speed
    +-20 %, direction +-10 deg), the start heading at +-sqrt(3) sigma; one error each."""
    model = physics_only_model("asv")
    m = _mission()
    x0 = model.vehicle.rest_state(torch.zeros(1, 3))[0]
    starts, forcings = sigma_scenarios(model, m, x0)
    assert starts.shape == (6, x0.shape[0]) and forcings.shape[0] == 6
    cur = forcings[:, :2].double()
    speed = cur.norm(dim=1) / math.hypot(0.1, 0.3)
    turn = torch.atan2(cur[:, 1], cur[:, 0]) - math.atan2(0.3, 0.1)
    assert speed.tolist() == pytest.approx([1.2, 0.8, 1, 1, 1, 1], abs=1e-6)
    assert torch.rad2deg(turn).tolist() == pytest.approx([0, 0, 10, -10, 0, 0], abs=1e-4)
    yaw = starts[:, model.vehicle.yaw_idx].tolist()
    r = math.sqrt(3) * START_YAW_SIGMA_RAD
    assert yaw == pytest.approx([0, 0, 0, 0, r, -r], abs=1e-7)
    # everything else is the mission's own: start position, wind, sea
    nominal = m.environment.dynamics().forcing(x0.dtype)
    assert torch.equal(forcings[:, 2:], nominal[2:].expand(6, -1))
    keep = [i for i in range(x0.shape[0]) if i != model.vehicle.yaw_idx]
    assert torch.equal(starts[:, keep], x0[keep].expand(6, -1))


def test_the_scenario_cost_is_the_mean_of_each_scenarios_own_evaluation() -> None:
    """Each term equals the mean over plain evaluators, one per scenario; the shared-prefix
    path (``base``) gives the same numbers."""
    model = physics_only_model("asv")
    m = _mission(boxes=[{"center": [4, 0.8], "half": [0.5, 0.5]}])
    x0 = model.vehicle.rest_state(torch.zeros(1, 3))[0]
    ev = ScenarioPlanEvaluator(model, m, x0, settle_s=1.0)
    # forward; forward, turn; forward with a longer second step (shares candidate 1's prefix)
    batch = pad([[1], [1, 3], [1, 3]], [[6.0], [4.0, 0.5], [4.0, 1.5]], torch.float32)
    got = ev.evaluate(batch)
    shared = ev.evaluate(batch, base=torch.tensor([0, 1, 1]))
    per = []
    for k in range(ev.starts.shape[0]):
        plain = PlanEvaluator(model, m, x0, settle_s=1.0)
        plain.x0, plain.forcing = ev.starts[k], ev.forcings[k]
        per.append(plain.evaluate(batch))
    for name in ("J", "d_goal", "path", "coll", "final_pos"):
        want = torch.stack([getattr(t, name) for t in per]).mean(0)
        assert torch.allclose(getattr(got, name), want, atol=1e-5), name
        assert torch.allclose(getattr(shared, name), want, atol=1e-5), name
    nominal = PlanEvaluator(model, m, x0, settle_s=1.0).evaluate(batch)
    assert not torch.allclose(got.J, nominal.J, atol=1e-3)  # the scenarios do move the cost


def test_robust_durations_cost_less_over_the_scenarios_than_the_nominal_ones() -> None:
    """Optimized on the scenario mean, the plan's scenario cost is lower than that of the plan
    optimized on the nominal forecast (which is, in turn, better on the nominal forecast)."""
    model = physics_only_model("asv")
    m = _mission(goal=[10, 2])
    x0 = model.vehicle.rest_state(torch.zeros(1, 3))[0]
    batch = pad([[1, 3, 1]], [[5.0, 0.3, 5.0]], torch.float32)  # fwd, turn_left, fwd
    plain = PlanEvaluator(model, m, x0, settle_s=1.0)
    robust = ScenarioPlanEvaluator(model, m, x0, settle_s=1.0)
    short = replace(DEFAULT, max_cd_rounds=6, adam_iters=2)
    d_nom = optimize(plain, batch, [3], params=short).durations
    d_rob = optimize(robust, batch, [3], params=short).durations
    with torch.no_grad():
        rob_of = [float(robust.evaluate(Batch(batch.macro_idx, d)).J[0]) for d in (d_nom, d_rob)]
        nom_of = [float(plain.evaluate(Batch(batch.macro_idx, d)).J[0]) for d in (d_nom, d_rob)]
    assert rob_of[1] < rob_of[0] - 1e-3
    assert nom_of[0] < nom_of[1] + 1e-6
