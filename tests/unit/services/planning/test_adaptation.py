"""The current fit: a current the model did not expect is found from the reports' positions,
an along-heading shortfall (a weak hull) is mostly not taken for current, and the fit is
bounded."""

from __future__ import annotations

import math

import torch

from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission
from services.planning.adaptation import AdaptParams, CurrentFit, adapted, update
from services.planning.planner import start_state
from services.planning.state_estimate import executed_ticks

MACROS = ["move_forward", "turn_left", "move_forward", "turn_left", "move_forward"]
DURS = [8.0, 4.0, 8.0, 4.0, 8.0]


def _mission(current: tuple[float, float]) -> Mission:
    return Mission(
        platform="asv",
        start=[0.0, 0.0, 0.0],
        goal=[10.0, 10.0],
        environment={"current_ned": [*current, 0.0]},
    )


def _fly(model, truth: Mission, ticks: torch.Tensor, report_every: int, scale: float = 1.0):
    """Fly ``ticks`` in ``truth``'s current through the model itself (the 'vessel'), its
    commands scaled by ``scale`` (a weaker hull); the positions every ``report_every`` ticks."""
    forcing = truth.environment.dynamics().forcing(torch.float32)
    x0 = start_state(model, truth)
    traj = model.rollout(x0[None], (ticks * scale)[None].float(), forcing)[0]
    ends = list(range(report_every, len(ticks) + 1, report_every))
    return traj, ends


def _fit_all(
    model, believed: Mission, ticks, traj, ends, params: AdaptParams | None = None
) -> CurrentFit:
    params = params or AdaptParams()
    fit, prev = CurrentFit.prior(params), 0
    x_prev = start_state(model, believed)
    for e in ends:
        fit = update(fit, model, believed, x_prev, ticks[prev:e], traj[e], params)
        x_prev, prev = traj[e], e
    return fit


def test_an_unexpected_current_is_found_from_the_positions() -> None:
    model = physics_only_model("asv")
    ticks = executed_ticks("asv", MACROS, DURS, sum(DURS))
    believed, truth = _mission((0.05, 0.0)), _mission((0.15, -0.10))
    with torch.no_grad():
        traj, ends = _fly(model, truth, ticks, 20)
    fit = _fit_all(model, believed, ticks, traj, ends)
    assert fit.intervals == len(ends)
    dn, de = fit.offset
    # truth offset (0.10, -0.10); the 10 s prior and the along-heading down-weighting shrink it
    assert 0.04 < dn <= 0.11 and -0.11 <= de < -0.04, fit.offset
    assert adapted(believed, fit).environment.current_ned[:2] == [0.05 + dn, de]
    assert max(fit.std_m_s()) < AdaptParams().prior_std_m_s  # tighter than the prior alone


def test_a_weak_hull_in_still_water_is_mostly_not_current() -> None:
    model = physics_only_model("asv")
    ticks = executed_ticks("asv", MACROS, DURS, sum(DURS))
    still = _mission((0.0, 0.0))
    with torch.no_grad():
        traj, ends = _fly(model, still, ticks, 20, scale=0.8)
        along_only = _fit_all(model, still, ticks, traj, ends)
        isotropic = _fit_all(model, still, ticks, traj, ends, AdaptParams(along_weight=1.0))
    assert math.hypot(*along_only.offset) < 0.5 * math.hypot(*isotropic.offset)


def test_the_fit_is_bounded_and_skips_short_intervals() -> None:
    model = physics_only_model("asv")
    m = _mission((0.0, 0.0))
    x0 = start_state(model, m)
    ticks = executed_ticks("asv", ["stabilize"], [10.0], 10.0)
    far = x0.clone()
    far[0] = 50.0  # 5 m/s of "drift"
    fit = update(CurrentFit.prior(), model, m, x0, ticks, far)
    assert math.isclose(math.hypot(*fit.offset), AdaptParams().max_offset_m_s, rel_tol=1e-6)
    assert update(fit, model, m, x0, ticks[:2], far) is fit  # 0.2 s: nothing to read
    again = CurrentFit.from_dict(fit.as_dict())
    assert again == fit


def test_navigation_noise_alone_is_not_planned_with() -> None:
    """The vessel meets exactly the forecast current and reports through the GPS sensor model:
    the fit is noise, and the chi-square test keeps it out of the plan; the same reports with
    a real 0.15 m/s offset are planned with."""
    from models.dynamics.sensors import sensor_for

    model = physics_only_model("asv")
    ticks = executed_ticks("asv", MACROS, DURS, sum(DURS))
    believed = _mission((0.05, 0.0))
    gps = sensor_for("asv")
    planned, found = [], []
    with torch.no_grad():
        nominal, ends = _fly(model, believed, ticks, 20)
        off, _ = _fly(model, _mission((0.05, 0.15)), ticks, 20)
        for seed in range(12):
            g = torch.Generator().manual_seed(seed)
            for traj, out in ((nominal, planned), (off, found)):
                noisy = gps.measure(traj.double(), generator=g).float()
                fit = _fit_all(model, believed, ticks, noisy, ends)
                out.append(adapted(believed, fit) is not believed)
    assert sum(planned) <= 1, planned  # the test's false-alarm rate is 1 % per report
    assert all(found), found
