"""The current a vessel actually meets, estimated from its reports, to plan the rest with.

Between two reports the model predicts the vessel's position and velocity over ground at the
later one: from the state at the earlier report (the plan's start state for the first), through
the ticks it was sent, in the current the fit already believes. The report differs by an
innovation ``r`` (north, east m; the velocity's north, east m/s). The model's body velocities
are over ground with the current entering through the relative velocity, so an offset ``dc``
(NED, m/s) changes the prediction by ``J dc``; ``J`` (4x2) comes from a finite difference (two
more rollouts in the batch), because it is far from ``[dt I; I]`` on short intervals (the hull
takes seconds to settle into a new current).

Not every innovation is current. A hull whose thrust or drag differs from the model's (every
real one) falls behind or runs ahead *along* its heading, which the replans already absorb by
re-timing the steps; the part *across* the heading is mostly current. So the along-heading
components weigh ``along_weight`` and the across-heading ones 1 (``W``); an interval in which
the vessel barely moved through the water (a pivot turn, a hold) weighs both fully. Each
interval is one Gauss-Newton (information-form Kalman) update of a constant offset, on top of
a prior at zero offset. The innovation's covariance is both reports' navigation noise (the
platform's sensor model; the earlier report's position carries over one to one, its heading,
velocities and rates by a finite difference of one sigma each, rows of the same batch: a
velocity error takes the hull seconds to shed, so it moves the predicted position too) and the
model's own error growth over the interval. Legs in different directions make both components
observable; reports every 2 s and reports once per step weigh what they actually tell.

The estimate is bounded by ``max_offset_m_s``. The rest of the plan is re-optimized in
``mission current + dc`` once ``dc`` is told from zero (a chi-square test on its information):
acting on an estimate that is mostly noise costs more than the small current it might catch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from models.dynamics.sensors import sensor_for
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.state_estimate import velocity_ned


@dataclass(frozen=True)
class AdaptParams:
    """The estimator's tunables; the defaults are what the service runs. A report's own noise is
    the platform's navigation sensor model (``models.dynamics.sensors``)."""

    prior_std_m_s: float = 0.1  # prior at zero offset, each component
    # The model's own error growth that no current explains (hull, waves), per second of the
    # interval on the position and on the velocity.
    model_std_m_s: float = 0.03
    along_weight: float = 0.1  # weight of the along-heading innovation (hull, not current)
    moving_m_s: float = 0.1  # slower through the water than this: both components weigh 1
    max_offset_m_s: float = 0.3  # bound on the estimated offset's magnitude
    min_interval_s: float = 0.5  # shorter intervals are skipped (too little drift to read)
    probe_m_s: float = 0.05  # finite-difference step of the offset
    # The offset is planned with only once it is told from zero: its squared Mahalanobis length
    # (offset' info offset) above the chi-square 99 % point of 2 degrees of freedom. Below it
    # the estimate is mostly noise, and a plan that chases noise of 0.03 m/s over 30 s of steps
    # ends a metre off.
    significant_chi2: float = 9.21


DEFAULT = AdaptParams()


@dataclass
class CurrentFit:
    """The estimate: ``offset`` NED m/s (north, east) added to the mission's current; ``info``
    its 2x2 information matrix, 1/(m/s)^2, the prior's included; ``intervals`` how many
    reports went into it; ``innovation_m`` the last one's position innovation (m, N, E)."""

    offset: tuple[float, float]
    info: tuple[tuple[float, float], tuple[float, float]]
    intervals: int = 0
    innovation_m: tuple[float, float] | None = None

    @classmethod
    def prior(cls, params: AdaptParams = DEFAULT) -> CurrentFit:
        p = 1.0 / params.prior_std_m_s**2
        return cls((0.0, 0.0), ((p, 0.0), (0.0, p)))

    def std_m_s(self) -> tuple[float, float]:
        """One-sigma of each component (north, east), m/s, under the noise model of
        :class:`AdaptParams`."""
        cov = torch.linalg.inv(torch.tensor(self.info, dtype=torch.float64))
        return (float(cov[0, 0]) ** 0.5, float(cov[1, 1]) ** 0.5)

    def significant(self, params: AdaptParams = DEFAULT) -> bool:
        """Is the offset told from zero (``offset' info offset`` over the chi-square bound)?"""
        o = torch.tensor(self.offset, dtype=torch.float64)
        return float(o @ torch.tensor(self.info, dtype=torch.float64) @ o) > params.significant_chi2

    def as_dict(self) -> dict:
        return {
            "offset": list(self.offset),
            "info": [list(r) for r in self.info],
            "intervals": self.intervals,
            "innovation_m": None if self.innovation_m is None else list(self.innovation_m),
        }

    @classmethod
    def from_dict(cls, d: dict) -> CurrentFit:
        inn = d.get("innovation_m")
        return cls(
            tuple(d["offset"]),
            tuple(tuple(r) for r in d["info"]),
            int(d["intervals"]),
            None if inn is None else tuple(inn),
        )


def adapted(mission: Mission, fit: CurrentFit, params: AdaptParams = DEFAULT) -> Mission:
    """The mission to plan the rest in: ``mission`` with the fitted offset added to its current
    (the vertical kept) once the offset is significant (:attr:`AdaptParams.significant_chi2`),
    else ``mission`` itself."""
    return with_offset(mission, fit.offset if fit.significant(params) else (0.0, 0.0))


def with_offset(mission: Mission, offset: tuple[float, float]) -> Mission:
    """``mission`` with ``offset`` (north, east m/s) added to its current."""
    if offset == (0.0, 0.0):
        return mission
    env = mission.environment
    cur = list(env.current_ned)
    cur[0] += offset[0]
    cur[1] += offset[1]
    return mission.model_copy(update={"environment": env.model_copy(update={"current_ned": cur})})


def _observed(model: HybridSurrogate, x: Tensor) -> Tensor:
    """What a report tells of a state ``(..., S)``: ``(..., 4)`` north, east (m) and the
    velocity over ground north, east (m/s)."""
    rows = x.reshape(-1, x.shape[-1])
    v = torch.tensor([velocity_ned(model.vehicle.name, r) for r in rows], dtype=torch.float64)
    ne = model.vehicle.position(rows)[:, :2].double()
    return torch.cat((ne, v), -1).reshape(*x.shape[:-1], 4)


def update(
    fit: CurrentFit,
    model: HybridSurrogate,
    mission: Mission,
    x_prev: Tensor,
    ticks: Tensor,
    x_now: Tensor,
    params: AdaptParams = DEFAULT,
    compiled: bool = False,
) -> CurrentFit:
    """The estimate after one more interval: from state ``x_prev`` ``(S,)`` the vessel was sent
    ``ticks`` ``(K, A)`` (one per control tick) and then reported the state ``x_now`` ``(S,)``
    (its position and velocity over ground are read). The prediction runs in the current
    ``fit`` already believes; its sensitivity to the offset and to the earlier report's noise by
    finite differences, every rollout in one batch (``compiled``: the planner's compiled step)."""
    dt = len(ticks) * model.dt
    if dt < params.min_interval_s:
        return fit
    dtype = model.feat_mean.dtype
    base = with_offset(mission, fit.offset).environment.dynamics().forcing(dtype)
    eps = params.probe_m_s
    # rows: the believed current, +eps north, +eps east, then the earlier report one sigma off
    # in each sensed component that is not a position (positions carry over one to one)
    sigma = sensor_for(mission.platform).sigma
    noisy = [i for i, s in enumerate(sigma) if s > 0 and i not in model.vehicle.pos_idx]
    x0 = x_prev.to(dtype).repeat(3 + len(noisy), 1)
    x1 = x_now.to(dtype).repeat(1 + len(noisy), 1)
    for row, i in enumerate(noisy, start=1):
        x0[row + 2, i] += sigma[i]
        x1[row, i] += sigma[i]
    forcing = base.repeat(len(x0), 1)
    forcing[1, 0] += eps
    forcing[2, 1] += eps
    with torch.no_grad():
        traj = model.rollout(
            x0, ticks.to(dtype).expand(len(x0), -1, -1), forcing, compiled=compiled
        )
    z = _observed(model, traj[:, -1])  # (3 + len(noisy), 4)
    J = ((z[1:3] - z[0]) / eps).T  # (4, 2): d observation / d offset
    carried = (z[3:] - z[0]).T  # (4, len(noisy)): one sigma of each, carried to this report
    z1 = _observed(model, x1)
    read = (z1[1:] - z1[0]).T  # (4, len(noisy)): one sigma of each, as this report reads it
    r = z1[0] - z[0]
    if not bool(torch.isfinite(r).all() and torch.isfinite(J).all()):
        return fit
    start = model.vehicle.position(x_prev)[:2].double()
    through_water = (z[0, :2] - start) / dt - base[:2].double()  # mean, relative to the water
    speed = float(through_water.norm())
    # W^(1/2): the along-heading part of the innovation weighs along_weight (W = S S)
    S = torch.eye(2, dtype=torch.float64)
    if speed > params.moving_m_s:
        n = through_water / speed
        S = S - (1.0 - params.along_weight**0.5) * torch.outer(n, n)
    # the innovation's covariance: both reports' positions (the earlier one's carries over one
    # to one), both reports' other components (the earlier one's as carried), the model's own
    # error growth over the interval
    pos = [sigma[i] ** 2 for i in model.vehicle.pos_idx[:2]]
    m = params.model_std_m_s
    diag = [2 * pos[0] + (m * dt) ** 2, 2 * pos[1] + (m * dt) ** 2, m**2, m**2]
    R = torch.diag(torch.tensor(diag, dtype=torch.float64))
    R = R + carried @ carried.T + read @ read.T
    S4 = torch.block_diag(S, S)
    Wn = S4 @ torch.linalg.inv(R) @ S4  # weighted inverse innovation covariance
    info = torch.tensor(fit.info, dtype=torch.float64)
    new_info = info + J.T @ Wn @ J
    offset = torch.tensor(fit.offset, dtype=torch.float64)
    offset = offset + torch.linalg.solve(new_info, J.T @ Wn @ r)
    mag = float(offset.norm())
    if mag > params.max_offset_m_s:
        offset = offset * (params.max_offset_m_s / mag)
    return CurrentFit(
        (float(offset[0]), float(offset[1])),
        tuple(tuple(row) for row in new_info.tolist()),
        fit.intervals + 1,
        (float(r[0]), float(r[1])),
    )
