"""A macro as the autopilot's own set point.

ArduRover in GUIDED takes ``SET_POSITION_TARGET_LOCAL_NED`` with velocity and yaw rate (the
type mask ignores position, acceleration and yaw) in the body frame: the macro's steady surge
speed and turn rate in calm water (``macros.steady_rates``, from the truth simulator), so the
boat is asked for the motion the plan's model predicted. ArduSub without a position source
takes ``MANUAL_CONTROL`` sticks (x, y, r in -1000..1000; z 0..1000, 500 neutral): the macro's
wrench over the largest wrench the thrusters give on that axis (the allocation matrix and the
T200 limits), i.e. the share of the vehicle's authority the macro used in the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from models.dynamics.bluerov2 import BlueROV2Params
from models.dynamics.macros import macro_set, steady_rates

# SET_POSITION_TARGET_LOCAL_NED.type_mask: ignore x, y, z (1, 2, 4), afx, afy, afz (64, 128,
# 256) and yaw (1024); vx, vy, vz and yaw_rate are used (MAVLink POSITION_TARGET_TYPEMASK).
VELOCITY_YAW_RATE_MASK = 1 | 2 | 4 | 64 | 128 | 256 | 1024
MAV_FRAME_BODY_NED = 8  # velocities along the vehicle's heading, yaw rate about down


@dataclass(frozen=True)
class RoverSetpoint:
    """Body-frame velocity (m/s, forward / starboard) and yaw rate (rad/s, + clockwise)."""

    vx: float
    vy: float
    yaw_rate: float


@dataclass(frozen=True)
class SubSticks:
    """``MANUAL_CONTROL`` axes: x forward, y right, r yaw right in -1000..1000; z 0..1000 with
    500 neutral (above 500 rises)."""

    x: int
    y: int
    z: int
    r: int


STOP_ROVER = RoverSetpoint(0.0, 0.0, 0.0)
STOP_SUB = SubSticks(0, 0, 500, 0)


@cache
def rover_setpoints() -> dict[str, RoverSetpoint]:
    """Each ASV macro's set point (its steady body velocity)."""
    rates = steady_rates("asv")
    return {
        name: RoverSetpoint(round(u, 3), 0.0, round(r, 4)) for name, (u, _v, r) in rates.items()
    }


@cache
def _axis_max() -> np.ndarray:
    """The largest wrench per axis (N, N, N, -, -, N m) with every thruster at its limit in
    the direction that helps: sum over thrusters of |B[axis, i]| times the forward limit."""
    p = BlueROV2Params()
    return np.abs(p.allocation_matrix()).sum(1) * p.f_fwd


@cache
def sub_sticks() -> dict[str, SubSticks]:
    """Each AUV macro's sticks (its wrench as a share of the axis's authority)."""
    top = _axis_max()
    out = {}
    for m in macro_set("auv").macros:
        X, Y, Z, _, _, N = m.wrench
        share = [round(1000 * w / t) for w, t in ((X, top[0]), (Y, top[1]), (N, top[5]))]
        z = 500 - round(500 * Z / top[2])  # +Z is down in NED; the stick's up is above 500
        out[m.name] = SubSticks(share[0], share[1], z, share[2])
    return out
