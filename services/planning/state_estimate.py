"""The model's full state from what a vessel measures, and the plan it was flying.

A vessel measures its position, heading, velocity over ground and turn rate (AUV: also depth,
roll, pitch and their rates), and maybe its thruster outputs and battery. The model's state
also holds what no sensor reads: the thrust after each thruster's first-order lag, the state
of charge, and (ASV) the autopilot's heading-hold error. Those are estimated from the plan's
commanded control ticks up to the report (:func:`executed_ticks`), which is what the vessel was
told to do:

- lagged thrust: the lag ``n_dot = (target - n) / tau`` run over the last ``LAG_WINDOW_TAU``
  time constants of ticks, each tick's target the vehicle's own ``thrust_target`` at the
  measured motion (older ticks are forgotten to below ``exp(-5)``);
- heading-hold error: the autopilot's reference turns at each tick's set turn rate from the
  mission's start heading, ``e_psi = wrap(psi_ref - psi)``;
- state of charge: 1 minus the electrical energy of each tick's settled thrust (hotel load
  included) over the pack's capacity, unless a battery level is reported.

The model's body velocities are over ground (the current enters through ``nu - nu_c``), so
they are the measured NED velocity rotated into the body by the measured attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch
from torch import Tensor

from models.dynamics.frames import rzyx, wrap_angle
from models.dynamics.integrate import CONTROL_DT
from models.dynamics.macros import macro_set, make_vehicle
from models.dynamics.thrusters import electrical_power
from models.dynamics.vehicle import Vehicle
from services.domain import Mission
from services.planning.engine import Batch, tick_commands

LAG_WINDOW_TAU = 5.0  # thrust lag history kept, in time constants
MEASURED, ESTIMATED, REPORTED = "measured", "estimated", "reported"


@dataclass(frozen=True)
class Measurement:
    """What a vessel measured, SI, in the mission's local frame: ``position`` NED m (2 values
    ASV, 3 AUV with the depth), ``heading`` rad, ``velocity_ned`` m/s over ground (3 values;
    the vertical 0 when not measured), ``yaw_rate`` rad/s; AUV ``roll``/``pitch`` rad and their
    rates rad/s (None: not measured, taken as 0); ``thrust_fraction`` per thruster in [-1, 1]
    and ``soc`` in [0, 1] (None: estimated)."""

    position: tuple[float, ...]
    heading: float
    velocity_ned: tuple[float, float, float]
    yaw_rate: float
    roll: float | None = None
    pitch: float | None = None
    roll_rate: float | None = None
    pitch_rate: float | None = None
    thrust_fraction: tuple[float, ...] | None = None
    soc: float | None = None
    vertical_measured: bool = False


def executed_ticks(
    platform: str, macros: list[str], durations: list[float], elapsed_s: float
) -> Tensor:
    """The control-tick commands ``(K, A)`` the plan ``macros``/``durations`` sent in its first
    ``elapsed_s`` seconds (the ticks the executor sends, ``engine.tick_commands``)."""
    ms = macro_set(platform)
    cmds = ms.commands(torch.float64)
    n = max(0, round(elapsed_s / CONTROL_DT))
    if n == 0 or not macros:
        return cmds[:0]
    b = Batch(torch.tensor([[ms.index(m) for m in macros]]), torch.tensor([durations]).double())
    return tick_commands(cmds, cmds[ms.index("stabilize")], b, n, CONTROL_DT)[0]


def _kinematics(vehicle: Vehicle, m: Measurement) -> dict[str, float]:
    phi, theta = m.roll or 0.0, m.pitch or 0.0
    R = rzyx(*(torch.tensor(a, dtype=torch.float64) for a in (phi, theta, m.heading)))
    body = (R.T @ torch.tensor(m.velocity_ned, dtype=torch.float64)).tolist()
    out = dict(zip(("x", "y", "z"), m.position, strict=False))
    out.update(psi=m.heading, u=body[0], v=body[1], r=m.yaw_rate)
    if "w" in vehicle.state_names:
        out.update(phi=phi, theta=theta, w=body[2], p=m.roll_rate or 0.0, q=m.pitch_rate or 0.0)
    return out


def _sources(vehicle: Vehicle, m: Measurement) -> dict[str, str]:
    src = {}
    optional = {
        "phi": m.roll,
        "theta": m.pitch,
        "p": m.roll_rate,
        "q": m.pitch_rate,
        "w": 0.0 if m.vertical_measured else None,
    }
    thrusts = vehicle.state_names[vehicle.thrust_idx]
    for name in vehicle.state_names:
        if name in thrusts:
            measured = m.thrust_fraction is not None
        elif name == "soc":
            measured = m.soc is not None
        elif name == "e_psi":
            measured = False
        else:
            measured = optional.get(name, 0.0) is not None
        src[name] = MEASURED if measured else ESTIMATED
    return src


def _steady_thrust(vehicle: Vehicle, ticks: Tensor) -> Tensor:
    """Per tick ``(K, n)``, the thrust once the motion has settled to the command: the ASV
    turning at its set rate with no heading error (its rate loop then cancels the turn's
    open-loop moment), the AUV at the open-loop thrust (its loops hold rates near zero)."""
    if "e_psi" not in vehicle.state_names:
        return vehicle.thrust_command(ticks)
    x = torch.zeros(len(ticks), vehicle.state_dim, dtype=ticks.dtype)
    x[:, vehicle.state_names.index("r")] = vehicle.turn_rate_set(ticks[:, 0], ticks[:, 1])
    return vehicle.thrust_target(x, ticks)


@lru_cache(maxsize=2)
def _vehicle(platform: str) -> Vehicle:
    """The analytical model in float64 (its own copy: the planner's stays float32)."""
    return make_vehicle(platform).double()


def estimate_state(
    platform: str, start_heading: float, ticks: Tensor, m: Measurement
) -> tuple[list[float], dict[str, str]]:
    """The full state (the platform's ``state_names`` order) at the report, and per name
    whether it was ``measured`` or ``estimated``. ``ticks`` ``(K, A)``: :func:`executed_ticks`;
    ``start_heading``: the mission's start heading, rad (where the autopilot's reference
    began)."""
    vehicle = _vehicle(platform)
    names = vehicle.state_names
    ticks = ticks.double()
    kin = _kinematics(vehicle, m)
    x = torch.zeros(len(names), dtype=torch.float64)
    for k, name in enumerate(names):
        if name in kin:
            x[k] = kin[name]
    dt = CONTROL_DT
    if "e_psi" in names:
        rate = vehicle.turn_rate_set(ticks[:, 0], ticks[:, 1]) if len(ticks) else ticks[:0, 0]
        psi_ref = torch.tensor(start_heading, dtype=torch.float64) + rate.sum() * dt
        x[names.index("e_psi")] = wrap_angle(psi_ref - m.heading)
    thrust = slice(vehicle.thrust_idx.start, vehicle.thrust_idx.stop)
    if m.thrust_fraction is not None:
        x[thrust] = vehicle.thrust_command(torch.tensor(m.thrust_fraction, dtype=torch.float64))
    elif len(ticks):
        window = ticks[-max(1, math.ceil(LAG_WINDOW_TAU * vehicle.tau_a / dt)) :]
        n = vehicle.thrust_target(x, window[0])
        decay = math.exp(-dt / vehicle.tau_a)
        for a in window:
            target = vehicle.thrust_target(x, a)
            n = target + (n - target) * decay
        x[thrust] = n
    battery = vehicle.params.battery
    if m.soc is not None:
        x[vehicle.soc_idx] = m.soc
    else:
        used = electrical_power(_steady_thrust(vehicle, ticks), battery).sum() * dt
        x[vehicle.soc_idx] = (1.0 - used / battery.capacity_j).clamp(0.0, 1.0)
    return x.tolist(), _sources(vehicle, m)


def velocity_ned(platform: str, x: Tensor) -> tuple[float, float]:
    """Velocity over ground (m/s north, east) of a state ``x`` ``(S,)``."""
    if platform == "asv":
        psi, u, v = float(x[2]), float(x[3]), float(x[4])
        return u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)
    vn, ve, _ = (rzyx(*x[3:6].double()) @ x[6:9].double()).tolist()
    return vn, ve


def from_sensor(mission: Mission, sensed: Tensor, sent: Tensor) -> Tensor:
    """What a vessel reports of the sensor's reading ``sensed`` ``(S,)`` -- position, heading,
    velocity over ground, turn rate (AUV: depth, attitude and rates too), no thrust, charge or
    autopilot state -- turned back into a full state by the service's estimator from the tick
    commands ``sent`` ``(K, A)``."""
    s = sensed.tolist()
    if mission.platform == "asv":
        m = Measurement((s[0], s[1]), s[2], (*velocity_ned("asv", sensed), 0.0), s[5])
        heading0 = mission.start[2]
    else:
        v_ned = (rzyx(*sensed[3:6]) @ sensed[6:9]).tolist()
        m = Measurement(
            tuple(s[:3]),
            s[5],
            tuple(v_ned),
            s[11],
            roll=s[3],
            pitch=s[4],
            roll_rate=s[9],
            pitch_rate=s[10],
            vertical_measured=True,
        )
        heading0 = mission.start[5]
    state, _ = estimate_state(mission.platform, heading0, sent, m)
    return torch.tensor(state, dtype=sensed.dtype)
