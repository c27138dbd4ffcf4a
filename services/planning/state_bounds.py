"""Physical plausibility of a reported state vector, per state name.

These are bounds of physics, not of the vehicles' envelopes: a value outside them is a broken
sensor, a unit error or a wrong field, and planning from it would only produce nonsense (a
``u`` of 1e4 m/s overflows the drag terms into NaN). Thrust bounds are the T200's datasheet
maximum (``models.dynamics.thrusters``), the analytical model's symmetric limit.
"""

from __future__ import annotations

import math

from models.dynamics.thrusters import T200_MAX_FORWARD_N
from services.domain import MAX_DEPTH_M, WORKSPACE_HALF_M

SPEED_MPS = 5.0  # through the water; the Blueboat and the BlueROV2 make well under half of it
RATE_RADPS = 3.0  # body angular rates (p, q, r)
TWO_PI = 2.0 * math.pi
THRUST_N = T200_MAX_FORWARD_N * 1.01  # a lagged thrust state never exceeds the thruster's limit
# name -> (low, high, unit)
BOUNDS: dict[str, tuple[float, float, str]] = {
    "x": (-WORKSPACE_HALF_M, WORKSPACE_HALF_M, "m"),
    "y": (-WORKSPACE_HALF_M, WORKSPACE_HALF_M, "m"),
    "z": (-1.0, MAX_DEPTH_M, "m (NED depth)"),
    "phi": (-1.5, 1.5, "rad"),
    "theta": (-1.5, 1.5, "rad"),
    "psi": (-TWO_PI, TWO_PI, "rad"),
    "e_psi": (-TWO_PI, TWO_PI, "rad"),
    "u": (-SPEED_MPS, SPEED_MPS, "m/s"),
    "v": (-SPEED_MPS, SPEED_MPS, "m/s"),
    "w": (-SPEED_MPS, SPEED_MPS, "m/s"),
    "p": (-RATE_RADPS, RATE_RADPS, "rad/s"),
    "q": (-RATE_RADPS, RATE_RADPS, "rad/s"),
    "r": (-RATE_RADPS, RATE_RADPS, "rad/s"),
    "soc": (0.0, 1.0, "(state of charge)"),
}
for _name in ("n_p", "n_s", *(f"f{i}" for i in range(1, 9))):
    BOUNDS[_name] = (-THRUST_N, THRUST_N, "N")


def implausible(state_names: tuple[str, ...], state: list[float]) -> list[dict]:
    """Field errors (``{"field": "state[i]", "message"}``) for each value out of its bounds."""
    errors = []
    for i, (name, v) in enumerate(zip(state_names, state, strict=True)):
        lo, hi, unit = BOUNDS[name]
        if not lo <= v <= hi:
            errors.append(
                {
                    "field": f"state[{i}]",
                    "message": f"{name} = {v:.6g} is outside [{lo:.4g}, {hi:.4g}] {unit}",
                }
            )
    return errors
