"""Batched RK4 integration and the truth simulator.

One call advances every candidate of a batch together: the leading dimensions of the state are
the batch, so a rollout is one tensor op sequence per time step, never a Python loop over
candidates.
"""

from __future__ import annotations

import torch
from torch import Tensor

from models.dynamics.vehicle import Vehicle

TRUTH_DT = 0.01  # s, fine resolution of the truth simulator (issue: "about 0.01 s")
CONTROL_DT = 0.1  # s, period at which commands change (the planner's step)


def rk4_step(vehicle: Vehicle, x: Tensor, a: Tensor, forcing: Tensor, dt: float) -> Tensor:
    """One classical RK4 step with the command held constant (zero-order hold).

    Args:
        x: ``(..., S)`` state. a: ``(..., A)`` command. forcing: ``(..., FORCING_DIM)``.
        dt: step, s.
    Returns:
        ``(..., S)`` next state, angles wrapped and state of charge non-increasing.
    """
    return rk4_stages(vehicle, x, a, forcing, dt)[0]


def rk4_stages(
    vehicle: Vehicle, x: Tensor, a: Tensor, forcing: Tensor, dt: float
) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor, Tensor]]:
    """:func:`rk4_step` and its four stage derivatives ``k1..k4`` (each ``(..., S)``, state
    units per second), which the surrogate's residual reads (``models.surrogate``)."""
    f = vehicle.deriv
    k1 = f(x, a, forcing)
    k2 = f(x + (0.5 * dt) * k1, a, forcing)
    k3 = f(x + (0.5 * dt) * k2, a, forcing)
    k4 = f(x + dt * k3, a, forcing)
    x_next = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return vehicle.finish_step(x_next, x), (k1, k2, k3, k4)


def simulate(
    vehicle: Vehicle,
    x0: Tensor,
    actions: Tensor,
    forcing: Tensor,
    dt: float = CONTROL_DT,
    substeps: int = 1,
) -> Tensor:
    """Roll many candidates out at once.

    Args:
        x0: ``(B, S)`` initial states.
        actions: ``(B, T, A)`` or ``(T, A)`` commands, each held for ``dt`` seconds.
        forcing: ``(FORCING_DIM,)`` or ``(B, FORCING_DIM)``.
        dt: control period, s. substeps: RK4 steps per control period (integration step
            ``dt / substeps``).
    Returns:
        ``(B, T + 1, S)`` states at the control instants, including ``x0``.
    """
    if actions.dim() == 2:
        actions = actions.expand(x0.shape[0], *actions.shape)
    h = dt / substeps
    x = x0
    out = [x0]
    for t in range(actions.shape[1]):
        a = actions[:, t]
        for _ in range(substeps):
            x = rk4_step(vehicle, x, a, forcing, h)
        out.append(x)
    return torch.stack(out, 1)


def simulate_truth(
    vehicle: Vehicle,
    x0: Tensor,
    actions: Tensor,
    forcing: Tensor,
    dt: float = CONTROL_DT,
) -> Tensor:
    """The truth simulator: :func:`simulate` at ``TRUTH_DT`` resolution, sampled every ``dt``.

    Same shapes as :func:`simulate`. ``dt`` must be a multiple of ``TRUTH_DT``.
    """
    substeps = round(dt / TRUTH_DT)
    if substeps < 1 or abs(substeps * TRUTH_DT - dt) > 1e-9:
        raise ValueError(f"dt={dt} s must be a positive multiple of TRUTH_DT={TRUTH_DT} s")
    return simulate(vehicle, x0, actions, forcing, dt=dt, substeps=substeps)
