"""Plan cost as an expectation over what the vessel does not know when it sets off.

An open-loop plan (``gradient``) is executed blind: a current forecast that is 20 % off, or a
compass a degree off, moves its end point and may move its path into an obstacle, and nothing
corrects it. The ``gradient_robust`` planner scores every candidate in a small, fixed set of
scenarios -- sigma points of the forecast and start uncertainty -- and optimizes the mean of
their costs, so it prefers durations whose outcome is least sensitive to those errors and keeps
its path clear of obstacles under every scenario, not only the nominal one.

Scenarios (:func:`sigma_scenarios`): the unscented transform without a centre point (kappa =
0): each of the ``n`` uncertain quantities at +-sqrt(n) sigma, the others nominal, equal weights
1 / 2n; the set has the uncertainty's mean and covariance. For a quantity uniform on +-a,
sigma = a / sqrt(3), so with n = 3 each uniform quantity sits exactly at its bounds.

The uncertainty is an operator's assumption about the forecast and the compass; the values are
the bench's trial disturbances (``evaluate.trial_conditions``, whose constants this module
reads), which model the same thing. The hi-fi world's own unmodelled effects (its Gauss-Markov
current drift, waves, thruster lag) are not in the set: the planner does not know them.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.cost import CostTerms
from services.planning.engine import SETTLE_S, Batch, PlanEvaluator
from services.planning.evaluate import CURRENT_ROT_DEG, CURRENT_SCALE, START_YAW_SIGMA_RAD

# Uncertain quantities: current speed, current direction, start heading.
N_UNCERTAIN = 3


def sigma_scenarios(
    model: HybridSurrogate,
    mission: Mission,
    x0: Tensor,
) -> tuple[Tensor, Tensor]:
    """The ``2 n`` scenarios (n = :data:`N_UNCERTAIN`): start states ``(2n, S)`` from ``x0``
    ``(S,)`` and forcings ``(2n, FORCING_DIM)`` from the mission's forecast, in ``x0``'s
    dtype. Order: current speed +-, current direction +-, start heading +-."""
    r = math.sqrt(N_UNCERTAIN)
    env = mission.environment.dynamics()
    sigma_speed = CURRENT_SCALE / math.sqrt(3.0)  # uniform on +-a: sigma a / sqrt(3)
    sigma_dir = math.radians(CURRENT_ROT_DEG) / math.sqrt(3.0)
    # (speed factor, direction offset rad, start heading offset rad) per scenario
    offsets = [(1 + s * r * sigma_speed, 0.0, 0.0) for s in (1, -1)]
    offsets += [(1.0, s * r * sigma_dir, 0.0) for s in (1, -1)]
    offsets += [(1.0, 0.0, s * r * START_YAW_SIGMA_RAD) for s in (1, -1)]
    starts, forcings = [], []
    for speed, rot, yaw in offsets:
        forcings.append(env.with_current_error(speed, rot).forcing(x0.dtype))
        x = x0.clone()
        x[model.vehicle.yaw_idx] += yaw
        starts.append(x)
    return torch.stack(starts), torch.stack(forcings)


class ScenarioPlanEvaluator(PlanEvaluator):
    """A :class:`PlanEvaluator` whose :meth:`evaluate` is the mean of each candidate's cost
    terms over the scenarios of :func:`sigma_scenarios`. :meth:`rollout` (the planned path that
    is reported) stays nominal. Each evaluation rolls ``B x 2n`` candidates out in one batch."""

    def __init__(
        self,
        model: HybridSurrogate,
        mission: Mission,
        x0: Tensor,
        settle_s: float = SETTLE_S,
        compiled: bool = False,
    ) -> None:
        super().__init__(model, mission, x0, settle_s, compiled)
        self.starts, self.forcings = sigma_scenarios(model, mission, self.x0)  # (M, S), (M, F)

    def evaluate(self, batch: Batch, base: Tensor | None = None) -> CostTerms:
        """Scenario-mean cost terms ``(B,)`` (differentiable in ``batch.durations``); ``base``
        as in :meth:`PlanEvaluator.rollout`, per scenario."""
        M = self.starts.shape[0]
        B = batch.durations.shape[0]
        tiled = Batch(
            batch.macro_idx.repeat_interleave(M, 0), batch.durations.repeat_interleave(M, 0)
        )  # (B M, K): candidate-major
        if base is not None:  # each scenario's copy shares ticks with its parent's same scenario
            base = base.repeat_interleave(M) * M + torch.arange(M).repeat(B)
        P, _ = self.rollout(
            tiled,
            base,
            keep=tuple(self.model.vehicle.pos_idx),
            components=True,
            x0=self.starts.repeat(B, 1),
            forcing=self.forcings.repeat(B, 1),
        )
        t = self.score(P, tiled)

        def mean(v: Tensor) -> Tensor:
            return v.reshape(B, M, *v.shape[1:]).mean(1)

        return CostTerms(mean(t.J), mean(t.d_goal), mean(t.path), mean(t.coll), mean(t.final_pos))
