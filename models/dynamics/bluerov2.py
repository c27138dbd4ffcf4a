"""BlueROV2 Heavy, 6-DOF, eight T200 thrusters (von Benzon et al. 2022, Heavy configuration).

State ``x`` (21): ``[x, y, z, phi, theta, psi, u, v, w, p, q, r, f1..f8, soc]`` -- NED position
(m), zyx Euler angles (rad), body velocities (m/s, rad/s), actual thrust of each T200 after the
first-order lag (N), state of charge (0..1). Action ``a`` (8): normalized T200 commands in [-1, 1].

Kinetics (Fossen 2021 eq. 8.5, irrotational constant current, nu_r = nu - nu_c):
``M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = B f``, ``nu_dot = nu_r_dot + nu_c_dot``.
All parameters: ``../shared/reference/vehicles.md`` section 3.1 (von Benzon 2022 Table A1 as
transcribed by public ports). The table lists magnitudes; we use Fossen's signs, i.e.
M_A = +diag(...) and D = +diag(lin + quad |nu_r|), so both are positive (semi)definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

import models.dynamics.componentwise as cw
from models.dynamics.frames import (
    coriolis_times,
    matvec,
    restoring,
    restoring_components,
    rzyx,
    rzyx_entries,
    tzyx,
)
from models.dynamics.thrusters import (
    BATTERY_PACK_J,
    T200_MAX_FORWARD_N,
    T200_MAX_REVERSE_N,
    BatteryParams,
    electrical_power,
    relative_power,
    t200_thrust,
)
from models.dynamics.vehicle import Vehicle


@dataclass(frozen=True)
class BlueROV2Params:
    m: float = 13.5  # kg, von Benzon 2022 Table A1
    volume: float = 0.0134  # m^3 displaced, Table A1
    g: float = 9.82  # m/s^2, as in ports (b), (c) of vehicles.md 3.1
    rho: float = 1000.0  # kg/m^3, as in ports (b), (c)
    inertia: tuple[float, float, float] = (0.26, 0.23, 0.37)  # Ix, Iy, Iz kg m^2, Table A1
    r_g: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, body
    r_b: tuple[float, float, float] = (0.0, 0.0, -0.01)  # m, CB 1 cm above CG
    # Added mass X_udot, Y_vdot, Z_wdot (kg), K_pdot, M_qdot, N_rdot (kg m^2), Table A1 magnitudes.
    added_mass: tuple[float, ...] = (6.36, 7.12, 18.68, 0.189, 0.135, 0.222)
    # Linear damping X_u, Y_v, Z_w (N s/m), K_p, M_q, N_r (N m s), Table A1.
    lin_damping: tuple[float, ...] = (13.7, 0.0, 33.0, 0.0, 0.8, 0.0)
    # Quadratic damping (N s^2/m^2, N m s^2); N_r|r| = 1.5 (three of four ports; vehicles.md 3.1).
    quad_damping: tuple[float, ...] = (141.0, 217.0, 190.0, 1.19, 0.47, 1.5)
    # Thruster positions (m) and unit directions, body NED (vehicles.md 3.1, von Benzon port (c)).
    thruster_pos: tuple[tuple[float, float, float], ...] = (
        (0.156, 0.111, 0.085),
        (0.156, -0.110, 0.085),
        (-0.157, 0.110, 0.085),
        (-0.156, -0.111, 0.085),
        (0.120, 0.218, 0.0),
        (0.120, -0.218, 0.0),
        (-0.121, 0.218, 0.0),
        (-0.120, -0.218, 0.0),
    )
    thruster_dir: tuple[tuple[float, float, float], ...] = (
        (0.7071, -0.7071, 0.0),
        (0.7071, 0.7071, 0.0),
        (-0.7071, -0.7071, 0.0),
        (-0.7071, 0.7071, 0.0),
        (0.0, 0.0, -1.0),
        (0.0, 0.0, -1.0),
        (0.0, 0.0, -1.0),
        (0.0, 0.0, -1.0),
    )
    f_fwd: float = T200_MAX_FORWARD_N  # N, thrusters.py
    f_rev: float = T200_MAX_REVERSE_N  # N
    # First-order thrust lag. Fossen's Otter uses a propeller lag T_n = 0.1 s for the same structure
    # (vehicles.md section 5); the paper gives no number for the AUV.
    tau_a: float = 0.1
    # Angular-rate damping loop of the autopilot (ArduSub STABILIZE mode closes body-rate loops on
    # the thrusters). Without it the von Benzon set (no linear sway/yaw damping) is directionally
    # unstable in surge: a 1e-8 N m yaw residual grows to 0.14 rad/s within 40 s. Gains are ours,
    # N m s/rad on [p, q, r]; the loop is part of the vehicle model, macros stay constant setpoints.
    rate_gains: tuple[float, float, float] = (1.0, 1.0, 2.0)
    # Roll/pitch attitude hold of the same autopilot, N m/rad: the Munk moments of combined sway
    # and heave ((m22 - m33) v w, ~1.4 N m at 0.4 / 0.3 m/s) exceed the 1.3 N m/rad hydrostatic
    # righting moment and would roll the vehicle over. Yaw has no attitude term (macros turn it).
    attitude_gains: tuple[float, float] = (6.0, 6.0)
    # One 266.4 Wh pack; 20 W electronics hotel load (assumption: Navigator + Pi + camera).
    battery: BatteryParams = BatteryParams(capacity_j=BATTERY_PACK_J, hotel_w=20.0)

    @property
    def weight(self) -> float:
        return self.m * self.g

    @property
    def buoyancy(self) -> float:
        return self.rho * self.g * self.volume

    def allocation_matrix(self) -> np.ndarray:
        """Thruster allocation B (6 x 8): tau = B f, columns [d_i; r_i x d_i]."""
        r = np.asarray(self.thruster_pos)
        d = np.asarray(self.thruster_dir)
        return np.concatenate((d.T, np.cross(r, d).T), 0)

    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A about the CG (r_g = 0), 6 x 6."""
        m_rb = np.diag([self.m] * 3 + list(self.inertia))
        return m_rb + np.diag(self.added_mass)


class BlueROV2Heavy(Vehicle):
    """Analytical 6-DOF BlueROV2 Heavy (see module docstring for state and action)."""

    name = "auv"
    state_names = (
        "x",
        "y",
        "z",
        "phi",
        "theta",
        "psi",
        "u",
        "v",
        "w",
        "p",
        "q",
        "r",
        "f1",
        "f2",
        "f3",
        "f4",
        "f5",
        "f6",
        "f7",
        "f8",
        "soc",
    )
    action_dim = 8
    angle_idx = (3, 4, 5)
    pos_idx = (0, 1, 2)
    yaw_idx = 5
    thrust_idx = slice(12, 20)
    soc_idx = 20

    def __init__(
        self,
        params: BlueROV2Params | None = None,
        damping_scale: float = 1.0,
        restoring_scale: float = 1.0,
    ) -> None:
        super().__init__()
        p = params or BlueROV2Params()
        self.params = p
        self.tau_a = p.tau_a
        f64 = torch.float64
        M = torch.tensor(p.mass_matrix(), dtype=f64)
        self.register_buffer("M", M)
        self.register_buffer("Minv", torch.linalg.inv(M))
        self.register_buffer("Bmat", torch.tensor(p.allocation_matrix(), dtype=f64))
        self.register_buffer("d_lin", damping_scale * torch.tensor(p.lin_damping, dtype=f64))
        self.register_buffer("d_quad", damping_scale * torch.tensor(p.quad_damping, dtype=f64))
        # Rate loop as a thrust correction: f += B^+ [0, 0, 0, -K omega].
        B_pinv = np.linalg.pinv(p.allocation_matrix())
        self.register_buffer("Bpinv", torch.tensor(B_pinv, dtype=f64))  # wrench -> thrusts (8 x 6)
        G = B_pinv[:, 3:] @ -np.diag(p.rate_gains)
        self.register_buffer("rate_fb", torch.tensor(G, dtype=f64))
        self.register_buffer(
            "att_fb", torch.tensor(B_pinv[:, 3:5] @ -np.diag(p.attitude_gains), dtype=f64)
        )
        self.register_buffer("r_g", torch.tensor(p.r_g, dtype=f64))
        self.register_buffer("r_b", torch.tensor(p.r_b, dtype=f64))
        self.W = p.weight * restoring_scale
        self.B = p.buoyancy * restoring_scale
        self.float()
        # Python-float copies for deriv_components (the float32 buffer values, so both forms
        # use the same numbers).
        names = ("Bmat", "Minv", "d_lin", "d_quad", "rate_fb", "att_fb", "r_g", "r_b")
        self._c = {k: getattr(self, k).tolist() for k in names}
        self._c["Msym"] = (0.5 * (self.M + self.M.T)).tolist()

    def thrust_command(
        self, a: Tensor, omega: Tensor | None = None, roll_pitch: Tensor | None = None
    ) -> Tensor:
        """Saturated thrust target, N ``(..., 8)``: the T200 curve of the command plus the
        autopilot's rate loop and roll/pitch hold (when body rates ``omega`` ``(..., 3)`` and
        ``roll_pitch`` ``(..., 2)`` are given)."""
        f = self.thruster_curve(a)
        if omega is None:
            return f
        f = f + matvec(self.rate_fb, omega)
        if roll_pitch is not None:
            f = f + matvec(self.att_fb, roll_pitch)
        return f.clamp(-self.params.f_rev, self.params.f_fwd)

    def thruster_curve(self, a: Tensor) -> Tensor:
        """Open-loop thrust of commands ``a`` ``(..., 8)``, N: the T200 curve."""
        return t200_thrust(a, self.params.f_fwd, self.params.f_rev)

    def thrust_target(self, x: Tensor, a: Tensor) -> Tensor:
        return self.thrust_command(a, x[..., 9:12], x[..., 3:5])

    def thrust_limits(self) -> tuple[float, float]:
        return (-self.params.f_rev, self.params.f_fwd)

    components_match_deriv = True

    def thrust_target_components(self, x: cw.Comps, a: cw.Comps) -> cw.Comps:
        """:meth:`thrust_target` in components: eight thrusts, N."""
        p, k = self.params, self._c
        omega, roll_pitch = x[9:12], x[3:5]
        out = []
        for i, ai in enumerate(a):
            f = t200_thrust(ai, p.f_fwd, p.f_rev) + cw.lincomb(k["rate_fb"][i], omega)
            f = f + cw.lincomb(k["att_fb"][i], roll_pitch)
            out.append(f.clamp(-p.f_rev, p.f_fwd))
        return tuple(out)

    def deriv_components(self, x: cw.Comps, a: cw.Comps, f: cw.Comps) -> cw.Comps:
        """:meth:`deriv` written component-wise (``componentwise``): same model, term by term."""
        k, bat = self._c, self.params.battery
        phi, theta, psi = x[3], x[4], x[5]
        nu, thrust = x[6:12], x[12:20]
        cphi, sphi = torch.cos(phi), torch.sin(phi)
        cth = torch.cos(theta)
        R = rzyx_entries(phi, theta, psi)
        vc = [R[0][i] * f[0] + R[1][i] * f[1] + R[2][i] * f[2] for i in range(3)]  # R^T v_c
        omega = nu[3:]
        nu_r = (nu[0] - vc[0], nu[1] - vc[1], nu[2] - vc[2], *omega)
        tau = cw.matvec(k["Bmat"], thrust)
        g = restoring_components(self.W, self.B, phi, theta, k["r_g"], k["r_b"])
        # C(nu_r) nu_r (frames.coriolis_times, 6-DOF)
        m = cw.matvec(k["Msym"], nu_r)
        cf = cw.cross(nu_r[3:], m[:3])
        cm1, cm2 = cw.cross(nu_r[:3], m[:3]), cw.cross(nu_r[3:], m[3:])
        C = (*cf, cm1[0] + cm2[0], cm1[1] + cm2[1], cm1[2] + cm2[2])
        D = [
            (dl + dq * n.abs()) * n for dl, dq, n in zip(k["d_lin"], k["d_quad"], nu_r, strict=True)
        ]
        rhs = [t - c - d - gi for t, c, d, gi in zip(tau, C, D, g, strict=True)]
        acc = cw.matvec(k["Minv"], rhs)
        vc_dot = cw.cross(omega, vc)  # d/dt (R^T v_c) = -omega x nu_c
        p, q, r = omega
        tth = torch.tan(theta)
        tgt = self.thrust_target_components(x, a)
        rel = sum(relative_power(t, bat) for t in thrust)
        power = bat.hotel_w + bat.thruster_max_power_w * rel
        return (
            *(R[i][0] * nu[0] + R[i][1] * nu[1] + R[i][2] * nu[2] for i in range(3)),
            p + sphi * tth * q + cphi * tth * r,
            cphi * q - sphi * r,  # frames.tzyx
            sphi / cth * q + cphi / cth * r,
            acc[0] - vc_dot[0],
            acc[1] - vc_dot[1],
            acc[2] - vc_dot[2],
            *acc[3:],
            *((ti - fi) / self.tau_a for ti, fi in zip(tgt, thrust, strict=True)),
            -power / bat.capacity_j,
        )

    def damping_force(self, nu_r: Tensor) -> Tensor:
        """D(nu_r) nu_r, ``(..., 6)``: diagonal linear + quadratic damping, always dissipative."""
        return (self.d_lin + self.d_quad * nu_r.abs()) * nu_r

    def deriv(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        phi, theta, psi = x[..., 3], x[..., 4], x[..., 5]
        nu = x[..., 6:12]
        f = x[..., 12:20]
        R = rzyx(phi, theta, psi)
        # Current in the body frame: nu_c = [R^T v_c, 0].
        vc_body = (R.transpose(-1, -2) @ forcing[..., :3].unsqueeze(-1)).squeeze(-1)
        omega = nu[..., 3:]
        nu_r = torch.cat((nu[..., :3] - vc_body, omega), -1)
        tau = matvec(self.Bmat, f)
        g = restoring(self.W, self.B, phi, theta, self.r_g, self.r_b)
        rhs = tau - coriolis_times(self.M, nu_r) - self.damping_force(nu_r) - g
        nu_r_dot = matvec(self.Minv, rhs)
        # d/dt (R^T v_c) = -omega x nu_c for a current constant in NED.
        vc_dot = -torch.linalg.cross(omega, vc_body, dim=-1)
        nu_dot = nu_r_dot + torch.cat((vc_dot, torch.zeros_like(vc_dot)), -1)
        pos_dot = (R @ nu[..., :3].unsqueeze(-1)).squeeze(-1)
        ang_dot = (tzyx(phi, theta) @ omega.unsqueeze(-1)).squeeze(-1)
        f_dot = (self.thrust_target(x, a) - f) / self.tau_a
        soc_dot = -electrical_power(f, self.params.battery) / self.params.battery.capacity_j
        return torch.cat((pos_dot, ang_dot, nu_dot, f_dot, soc_dot.unsqueeze(-1)), -1)
