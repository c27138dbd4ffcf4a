"""The current a vessel actually meets, estimated from its reports, to plan the rest with.

Between two reports the model predicts the vessel's position and velocity over ground at the
later one: from the state at the earlier report (the plan's start state for the first), through
the ticks it was sent, in the current the fit already believes. The report differs by an
innovation ``r`` (north, east m; the velocity's north, east m/s). The model's body velocities
are over ground with the current entering through the relative velocity, so an offset ``dc``
(NED, m/s) changes the prediction by ``J dc``; ``J`` (4x2) comes from a finite difference, the
three rollouts in one batch, because it is far from ``[dt I; I]`` on short intervals (the hull
takes seconds to settle into a new current).

Not every innovation is current. A hull whose thrust or drag differs from the model's (every
real one) falls behind or runs ahead *along* its heading, which the replans already absorb by
re-timing the steps; the part *across* the heading is mostly current. So the along-heading
components weigh ``along_weight`` and the across-heading ones 1 (``W``); an interval in which
the vessel barely moved through the water (a pivot turn, a hold) weighs both fully. Each
interval is one Gauss-Newton (information-form Kalman) update of a constant offset: the
innovation's covariance is both reports' navigation noise plus the model's own error growth
over the interval, on top of a prior at zero offset; legs in different directions make both
components observable. Reports every 2 s and reports once per step then weigh what they
actually tell. The estimate is bounded by ``max_offset_m_s``, and the rest of the plan is
re-optimized in ``mission current + dc``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.state_estimate import velocity_ned


@dataclass(frozen=True)
class AdaptParams:
    """The estimator's tunables; the defaults are what the service runs."""

    prior_std_m_s: float = 0.1  # prior at zero offset, each component
    # A report's noise, each horizontal component: the sensor models' ASV GPS and velocity
    # (models/dynamics/sensors.py; the AUV's DVL navigation is better, so this is conservative).
    position_std_m: float = 0.25
    velocity_std_m_s: float = 0.05
    # The model's own error growth that no current explains (hull, waves), per second of the
    # interval on the position and on the velocity.
    model_std_m_s: float = 0.03
    along_weight: float = 0.1  # weight of the along-heading innovation (hull, not current)
    moving_m_s: float = 0.1  # slower through the water than this: both components weigh 1
    max_offset_m_s: float = 0.3  # bound on the estimated offset's magnitude
    min_interval_s: float = 0.5  # shorter intervals are skipped (too little drift to read)
    probe_m_s: float = 0.05  # finite-difference step of the offset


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


def adapted(mission: Mission, fit: CurrentFit) -> Mission:
    """``mission`` with the fitted offset added to its current (the vertical is kept)."""
    if fit.offset == (0.0, 0.0):
        return mission
    env = mission.environment
    cur = list(env.current_ned)
    cur[0] += fit.offset[0]
    cur[1] += fit.offset[1]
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
    ``fit`` already believes; its sensitivity to the offset by a finite difference, the three
    rollouts in one batch (``compiled``: the planner's compiled step)."""
    dt = len(ticks) * model.dt
    if dt < params.min_interval_s:
        return fit
    dtype = model.feat_mean.dtype
    base = adapted(mission, fit).environment.dynamics().forcing(dtype)
    eps = params.probe_m_s
    forcing = base.repeat(3, 1)
    forcing[1, 0] += eps
    forcing[2, 1] += eps
    with torch.no_grad():
        traj = model.rollout(
            x_prev.to(dtype).expand(3, -1),
            ticks.to(dtype).expand(3, -1, -1),
            forcing,
            compiled=compiled,
        )
    z = _observed(model, traj[:, -1])  # (3, 4)
    J = ((z[1:] - z[0]) / eps).T  # (4, 2): d observation / d offset
    r = _observed(model, x_now.to(dtype)) - z[0]
    if not bool(torch.isfinite(r).all() and torch.isfinite(J).all()):
        return fit
    start = model.vehicle.position(x_prev)[:2].double()
    through_water = (z[0, :2] - start) / dt - base[:2].double()  # mean, relative to the water
    speed = float(through_water.norm())
    W = torch.eye(2, dtype=torch.float64)
    if speed > params.moving_m_s:
        n = through_water / speed
        W = W - (1.0 - params.along_weight) * torch.outer(n, n)
    # both reports' noise (the earlier one is the prediction's start) and the model's own error
    p = params
    pos_var = 2 * p.position_std_m**2 + (p.model_std_m_s * dt) ** 2
    vel_var = 2 * p.velocity_std_m_s**2 + p.model_std_m_s**2
    Wn = torch.block_diag(W / pos_var, W / vel_var)  # weighted inverse innovation covariance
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
