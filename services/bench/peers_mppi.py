"""The alternative parametrization for ``wmplan perf --peers``: ``pytorch_mppi`` planning
per-tick commands (one command a 0.1 s control tick, in the macros' command envelope) through
the same world model, instead of macros and their durations.

The horizon is the best shot skeleton's duration plus the evaluator's settle time, and the
command sequence starts as that skeleton's tick commands (the same seed the duration methods
get). Each sampled trajectory is scored by the planner's cost at the horizon's end
(:func:`~services.planning.engine.score_positions`: goal distance, path length, collision
sum), in MPPI's terminal cost, where the samples' trajectories are all at hand; every sample is
a command sequence a vessel could fly, so the best one scored is what the method would answer.
Repeated ``command`` calls on the same start state (``shift_nominal_trajectory=False``) are its
iterations.
"""

from __future__ import annotations

import math

import torch
from pytorch_mppi import MPPI
from torch import Tensor

from services.bench.peers import Problem, score
from services.planning.cost import plan_cost
from services.planning.engine import Batch, score_positions

SAMPLES = 256
NOISE = 0.3  # sigma, as a share of each command's envelope
LAMBDA = 1.0  # MPPI temperature, in J units (m)


def run_mppi(prob: Problem, budget_s: float, seed: int) -> None:
    ev, model = prob.ev, prob.ev.model
    b = int(score(prob, prob.nominal.durations).argmin())
    seed_batch = Batch(prob.nominal.macro_idx[b : b + 1], prob.nominal.durations[b : b + 1])
    H = math.ceil((float(seed_batch.durations.sum()) + ev.settle_s) / ev.dt)
    U0 = ev.actions(seed_batch, H)[0]  # (H, A): the seed skeleton's tick commands, then hold
    umax = ev.commands.abs().amax(0)  # (A,)
    x0 = ev.x0
    pos = list(model.vehicle.pos_idx)
    torch.manual_seed(seed)
    with torch.no_grad():
        step = model.plain_step(True, x0.expand(2, -1), U0.expand(2, -1, -1), ev.forcing)

    def dynamics(x: Tensor, u: Tensor) -> Tensor:
        return step(x, u, ev.forcing)

    def terminal(states: Tensor, actions: Tensor) -> Tensor:
        traj = torch.cat((x0.expand(states.shape[1], 1, -1), states[0]), 1)  # (K, H + 1, S)
        P = traj[..., pos].permute(2, 1, 0)  # (D, H + 1, K)
        P = torch.cat((P, P[:, -1:]), 1)  # read at tick H exactly (the cost interpolates)
        t_eval = torch.full((P.shape[2],), float(H), dtype=P.dtype)
        J = plan_cost(*score_positions(P, t_eval, ev.goal, ev.centers, ev.halves)).J
        ev.n_rollouts += P.shape[2]
        prob.trace.note(float(J.min()))
        return J

    ctrl = MPPI(
        dynamics,
        lambda x, u: torch.zeros(x.shape[0], dtype=x.dtype),
        x0.shape[0],
        torch.diag((NOISE * umax) ** 2),
        num_samples=SAMPLES,
        horizon=H,
        terminal_state_cost=terminal,
        lambda_=LAMBDA,
        u_min=-umax,
        u_max=umax,
        U_init=U0.clone(),
        sample_null_action=True,
    )
    with torch.no_grad():
        while prob.trace.elapsed() < budget_s:
            ctrl.command(x0, shift_nominal_trajectory=False)
