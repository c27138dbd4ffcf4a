"""Thruster and battery models shared by both vehicles.

Both vehicles use Blue Robotics T200 thrusters. Actuation is a first-order lag on thrust
(``f_dot = (f_cmd - f) / tau_a``) and electrical power follows momentum theory
(``P ~ |f|^1.5``), integrated into a state of charge that can only decrease.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

# T200 at 16 V: about 5.25 kgf forward and 4.1 kgf reverse (vehicles.md section 3.4, Blue Robotics
# datasheet, unverified); 1 kgf = 9.80665 N.
T200_MAX_FORWARD_N = 5.25 * 9.80665
T200_MAX_REVERSE_N = 4.1 * 9.80665
# T200 at 16 V draws about 24 A at full thrust (Blue Robotics T200 performance data, unverified).
T200_MAX_POWER_W = 16.0 * 24.0
# Blue Robotics 14.8 V 18 Ah lithium-ion pack (Blue Robotics product page, unverified): 266.4 Wh.
BATTERY_PACK_J = 14.8 * 18.0 * 3600.0


@dataclass(frozen=True)
class BatteryParams:
    """Battery capacity and loads. ``capacity_j`` in J, ``hotel_w`` (electronics) in W."""

    capacity_j: float
    hotel_w: float
    thruster_max_power_w: float = T200_MAX_POWER_W
    thruster_ref_thrust_n: float = T200_MAX_FORWARD_N


def t200_thrust(cmd: Tensor, f_fwd: float, f_rev: float) -> Tensor:
    """T200 static thrust for a normalized command (propeller-speed demand).

    Thrust of a fixed-pitch propeller is ``rho D^4 K_T |n| n`` (Fossen 2021, eq. 9.2), so thrust is
    quadratic in the normalized speed command, with different forward / reverse maxima.

    Args:
        cmd: ``(..., n)`` commands; clamped to [-1, 1] (saturation).
        f_fwd, f_rev: maximum forward / reverse thrust, N (positive numbers).
    Returns:
        ``(..., n)`` thrust, N.
    """
    c = cmd.clamp(-1.0, 1.0)
    sq = c * c.abs()
    return torch.where(c >= 0, f_fwd * sq, f_rev * sq)


def t200_command(thrust: Tensor, f_fwd: float, f_rev: float) -> Tensor:
    """Inverse of :func:`t200_thrust` (within the limits): command for a thrust in N."""
    lim = torch.where(thrust >= 0, torch.full_like(thrust, f_fwd), torch.full_like(thrust, f_rev))
    return torch.sign(thrust) * torch.sqrt((thrust.abs() / lim).clamp(max=1.0))


def relative_power(thrust: Tensor, p: BatteryParams) -> Tensor:
    """Momentum-theory power of one thruster as a share of its power at the reference thrust,
    ``(|thrust| / ref)^1.5``, same shape as ``thrust`` (N). Written ``u sqrt(u)``, not
    ``u ** 1.5``: the compiled rollout vectorizes ``pow`` as a library call, and the planner's
    AUV step took 32 of them per tick (8 thrusters x 4 RK4 stages) for a state it never reads."""
    u = thrust.abs() / p.thruster_ref_thrust_n + 1e-12
    return u * torch.sqrt(u)


def electrical_power(thrust: Tensor, p: BatteryParams) -> Tensor:
    """Total electrical power, W, shape ``(...)`` for thrusts ``(..., n)`` in N."""
    return p.hotel_w + p.thruster_max_power_w * relative_power(thrust, p).sum(-1)
