"""Higher-fidelity simulators (``--sim hifi``): a documented stand-in for the paper's GazeboSim.

GazeboSim + ArduPilot SITL cannot run here, so this is a second simulator with dynamics the
analytical model (and so the surrogate) does not capture. Same state and action layouts as the
analytical vehicles; its own parameters (:class:`HifiParams`, all stand-in values chosen to be
physically plausible, none measured):

- thrusters: first-order lag with a longer time constant (ASV 0.55 s as the issue specifies,
  AUV 0.30 s) plus a slew-rate limit (the nonlinear part of the transient: large steps ramp),
  an asymmetric thrust curve (forward / reverse gains below the analytical model's, reverse
  weaker, mildly convex in the command) and an ESC deadband;
- drag: damping scaled up and coupling terms the analytical model lacks (surge drag from sway,
  sway-yaw coupling in surge, speed-dependent yaw damping);
- environment (:class:`HifiWorld`): a Gauss-Markov current around the mission's mean current, and
  first-order wave forcing from a Pierson-Moskowitz spectrum (Hs, Tp) plus a mean drift force,
  attenuated with depth for the AUV.

The time-varying environment enters through the forcing vector, extended to HIFI_FORCING_DIM:
the FORCING_DIM entries of ``environment.py`` (current now, wind, sea state) followed by the wave
force ``[n, e, d]`` (N); the analytical vehicles read only the first PHYSICS_FORCING_DIM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from models.dynamics.blueboat import Blueboat
from models.dynamics.bluerov2 import BlueROV2Heavy
from models.dynamics.environment import FORCING_DIM, Environment
from models.dynamics.frames import rzyx
from models.dynamics.thrusters import T200_MAX_FORWARD_N, T200_MAX_REVERSE_N

HIFI_FORCING_DIM = FORCING_DIM + 3
G = 9.81


@dataclass(frozen=True)
class HifiParams:
    """Stand-in parameters of the hi-fi simulators (see the module docstring)."""

    tau_a: float  # s, thruster lag
    slew_n_per_s: float  # N/s, thrust rate limit
    deadband: float = 0.02  # |command| below this gives no thrust (ESC deadband ~8 of 400 us)
    fwd_gain: float = 0.97  # thrust / analytical thrust at full forward command
    rev_gain: float = 0.88  # ... at full reverse (the T200 pushes less in reverse)
    convexity: float = 0.05  # thrust ~ a (1 - k + k |a|): weaker at part command
    damping_scale: float = 1.2
    k_surge_from_sway: float = 20.0  # N s^2/m^2: X = -k v|v|
    k_surge_sway_yaw: float = 6.0  # kg: X = +k v r
    k_yaw_speed: float = 1.5  # N m s^2/m: N = -k |u| r
    current_sigma: float = 0.01  # m/s, stationary std of the Gauss-Markov current
    current_tau_s: float = 60.0  # s, its correlation time
    wave_components: int = 16
    wave_force_per_slope: float = 157.0  # N per unit wave slope (rho g V_displaced)
    wave_drift_per_hs2: float = 0.5  # N/m^2, mean drift force per Hs^2 (small hull, long waves)
    depth_attenuation: bool = False
    thruster_gains: tuple[float, ...] | None = None  # per-thruster thrust scale (a hull family)


ASV_HIFI = HifiParams(tau_a=0.55, slew_n_per_s=60.0)
AUV_HIFI = HifiParams(
    tau_a=0.30,
    slew_n_per_s=120.0,
    damping_scale=1.15,
    k_surge_from_sway=30.0,
    k_surge_sway_yaw=4.0,
    k_yaw_speed=0.8,
    current_sigma=0.008,
    wave_force_per_slope=132.0,
    depth_attenuation=True,
)


def _hifi_thrust(base: Tensor, a: Tensor, hp: HifiParams) -> Tensor:
    """Hi-fi thrust from the analytical thrust ``base`` of commands ``a``: deadband, convexity,
    asymmetric gains (N)."""
    c = a.clamp(-1.0, 1.0).abs()
    live = ((c - hp.deadband).clamp(min=0.0) / (1.0 - hp.deadband)) / c.clamp(min=1e-6)
    shape = 1.0 - hp.convexity + hp.convexity * c
    gain = torch.where(
        base >= 0, torch.full_like(base, hp.fwd_gain), torch.full_like(base, hp.rev_gain)
    )
    return base * live * shape * gain


def _wave_force(forcing: Tensor, x: Tensor) -> Tensor:
    """The NED wave force ``(..., 3)`` N of a hi-fi forcing vector; zero for an analytical one."""
    if forcing.shape[-1] > FORCING_DIM:
        return forcing[..., FORCING_DIM : FORCING_DIM + 3].expand(*x.shape[:-1], 3)
    return torch.zeros(*x.shape[:-1], 3, dtype=x.dtype, device=x.device)


class BlueboatHifi(Blueboat):
    """The Blueboat with the hi-fi thrusters, drag and wave forcing."""

    components_match_deriv = False  # deriv adds terms deriv_components does not have

    def __init__(self, hp: HifiParams = ASV_HIFI) -> None:
        super().__init__(damping_scale=hp.damping_scale)
        self.hp = hp
        self.tau_a = hp.tau_a

    def thruster_curve(self, a: Tensor) -> Tensor:
        f = _hifi_thrust(super().thruster_curve(a), a, self.hp)
        if self.hp.thruster_gains is None:
            return f
        return f * torch.tensor(self.hp.thruster_gains, dtype=f.dtype, device=f.device)

    def thrust_limits(self) -> tuple[float, float]:
        return (-T200_MAX_REVERSE_N, T200_MAX_FORWARD_N)

    def deriv(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        d = super().deriv(x, a, forcing)
        hp = self.hp
        n_dot = d[..., 6:8].clamp(-hp.slew_n_per_s, hp.slew_n_per_s)
        psi = x[..., 2]
        u, v, r = x[..., 3], x[..., 4], x[..., 5]
        c, s = torch.cos(psi), torch.sin(psi)
        fx, fy, _ = _wave_force(forcing, x).unbind(-1)
        extra = torch.stack(
            (
                -hp.k_surge_from_sway * v * v.abs() + hp.k_surge_sway_yaw * v * r + c * fx + s * fy,
                -s * fx + c * fy,
                -hp.k_yaw_speed * u.abs() * r,
            ),
            -1,
        )
        nu_dot = d[..., 3:6] + extra @ self.Minv.T
        return torch.cat((d[..., :3], nu_dot, n_dot, d[..., 8:]), -1)


class BlueROV2Hifi(BlueROV2Heavy):
    """The BlueROV2 Heavy with the hi-fi thrusters, drag and (depth-attenuated) wave forcing."""

    components_match_deriv = False  # deriv adds terms deriv_components does not have

    def __init__(self, hp: HifiParams = AUV_HIFI) -> None:
        super().__init__(damping_scale=hp.damping_scale)
        self.hp = hp
        self.tau_a = hp.tau_a

    def thruster_curve(self, a: Tensor) -> Tensor:
        f = _hifi_thrust(super().thruster_curve(a), a, self.hp)
        if self.hp.thruster_gains is None:
            return f
        return f * torch.tensor(self.hp.thruster_gains, dtype=f.dtype, device=f.device)

    def deriv(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        d = super().deriv(x, a, forcing)
        hp = self.hp
        f_dot = d[..., 12:20].clamp(-hp.slew_n_per_s, hp.slew_n_per_s)
        u, v, r = x[..., 6], x[..., 7], x[..., 11]
        wave = _wave_force(forcing, x)
        R = rzyx(x[..., 3], x[..., 4], x[..., 5])
        wave_body = (R.transpose(-1, -2) @ wave.unsqueeze(-1)).squeeze(-1)
        z = torch.zeros_like(u)
        extra = torch.stack(
            (
                -hp.k_surge_from_sway * v * v.abs()
                + hp.k_surge_sway_yaw * v * r
                + wave_body[..., 0],
                wave_body[..., 1],
                wave_body[..., 2],
                z,
                z,
                -hp.k_yaw_speed * u.abs() * r,
            ),
            -1,
        )
        nu_dot = d[..., 6:12] + extra @ self.Minv.T
        return torch.cat((d[..., :6], nu_dot, f_dot, d[..., 20:]), -1)


def make_hifi_vehicle(platform: str, hp: HifiParams | None = None) -> BlueboatHifi | BlueROV2Hifi:
    """The platform's hi-fi stand-in, with its own parameters or ``hp`` (a perturbed hull)."""
    if platform == "asv":
        return BlueboatHifi(hp or ASV_HIFI)
    if platform == "auv":
        return BlueROV2Hifi(hp or AUV_HIFI)
    raise KeyError(f"unknown platform {platform!r}")


class HifiWorld:
    """Time-varying forcing for ``B`` parallel worlds, one per environment of ``envs``: a
    Gauss-Markov current around each world's mean current and Pierson-Moskowitz waves from its
    wind direction.

    Args: ``envs`` (B mean conditions), ``hp`` (the platform's :class:`HifiParams`),
    ``generator`` (seeded), ``mean_current`` ``(B, 3)`` overriding the envs' (trial perturbations).
    """

    def __init__(
        self,
        envs: list[Environment],
        hp: HifiParams,
        generator: torch.Generator | None = None,
        mean_current: Tensor | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        self.hp, self.g, self.dtype = hp, generator, dtype
        B, k = len(envs), hp.wave_components
        self.base = torch.stack([e.forcing(dtype) for e in envs])  # (B, FORCING_DIM)
        if mean_current is not None:
            self.base[:, :3] = mean_current.to(dtype)
        self.current = self.base[:, :3].clone()
        self.t = 0.0
        # waves: k components over [0.6, 3] wp per world, random phases; Hs = 0: no waves
        self.amp = torch.zeros(B, k, dtype=dtype)
        self.w = torch.ones(B, k, dtype=dtype)
        for b, e in enumerate(envs):
            if e.wave_hs > 0 and e.wave_tp > 0:
                wp = 2 * math.pi / e.wave_tp
                w = torch.linspace(0.6 * wp, 3.0 * wp, k, dtype=dtype)
                S = 5.0 / 16.0 * e.wave_hs**2 * wp**4 * w**-5 * torch.exp(-1.25 * (wp / w) ** 4)
                self.amp[b] = torch.sqrt(2 * S * float(w[1] - w[0]))  # m
                self.w[b] = w
        self.kw = self.w * self.w / G  # deep-water wavenumbers (B, k)
        self.phase = torch.rand(B, k, generator=generator, dtype=dtype) * 2 * math.pi
        ang = torch.tensor([math.radians(e.wind_from_deg) for e in envs], dtype=dtype)
        self.dir_to = torch.stack((-torch.cos(ang), -torch.sin(ang), torch.zeros_like(ang)), -1)
        self.drift = torch.tensor([hp.wave_drift_per_hs2 * e.wave_hs**2 for e in envs], dtype=dtype)

    def step(self, dt: float) -> None:
        """Advance the current process by ``dt`` s (exact discretization of the OU process)."""
        hp = self.hp
        a = math.exp(-dt / hp.current_tau_s)
        noise = torch.randn(self.current.shape, generator=self.g, dtype=self.dtype)
        noise[:, 2] *= 0.2  # vertical current is small
        mean = self.base[:, :3]
        self.current = (
            mean + a * (self.current - mean) + hp.current_sigma * math.sqrt(1 - a * a) * noise
        )
        self.t += dt

    def forcing(self, depth: Tensor | None = None) -> Tensor:
        """``(B, HIFI_FORCING_DIM)`` forcing now; ``depth`` ``(B,)`` m attenuates waves (AUV)."""
        out = torch.zeros(self.base.shape[0], HIFI_FORCING_DIM, dtype=self.dtype)
        out[:, :FORCING_DIM] = self.base
        out[:, :3] = self.current
        slope = self.amp * self.kw * torch.cos(self.w * self.t + self.phase)  # (B, k)
        drift = self.drift
        if self.hp.depth_attenuation and depth is not None:
            z = depth.clamp(min=0.0)[:, None]
            slope = slope * torch.exp(-self.kw * z)
            drift = drift * torch.exp(-2 * self.kw[:, 0] * z[:, 0])
        f = self.hp.wave_force_per_slope * slope.sum(-1) + drift  # (B,) along dir_to
        out[:, FORCING_DIM:] = f[:, None] * self.dir_to
        return out


def simulate_hifi(
    vehicle, x0: Tensor, actions: Tensor, world: HifiWorld, dt: float = 0.1, truth_dt: float = 0.01
) -> Tensor:
    """Batched hi-fi rollout: ``x0`` ``(B, S)``, ``actions`` ``(B, T, A)`` held ``dt`` s each;
    the forcing is refreshed every ``dt``. Returns ``(B, T + 1, S)``."""
    from models.dynamics.integrate import rk4_step

    x, out = x0, [x0]
    sub = round(dt / truth_dt)
    zi = 2 if vehicle.name == "auv" else None
    for t in range(actions.shape[1]):
        f = world.forcing(x[:, zi] if zi is not None else None)
        for _ in range(sub):
            x = rk4_step(vehicle, x, actions[:, t], f, truth_dt)
        world.step(dt)
        out.append(x)
    return torch.stack(out, 1)
