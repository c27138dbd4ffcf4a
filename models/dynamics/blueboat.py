"""Blueboat, 3-DOF (surge, sway, yaw), two differential T200 thrusters, no lateral force.

State ``x`` (10): ``[x, y, psi, u, v, r, n_p, n_s, soc, e_psi]`` -- NED position (m), yaw (rad),
body velocities (m/s, rad/s), actual port / starboard thrust after the first-order lag (N), state
of charge, and the autopilot's heading-hold error ``e_psi = psi_ref - psi`` (rad, wrapped; below).
Action ``a`` (2): normalized port / starboard commands in [-1, 1].

Autopilot (ours, after ArduRover's steering-rate controller: feed-forward, P and I on the yaw
rate): the pilot's yaw input sets a turn rate ``r_set = N_demand / K_r`` (``N_demand`` the
command's own open-loop yaw moment; 0 for a macro without a yaw demand), and the thrust
difference adds ``N = -K_r r + K_psi e_psi`` to that demand, ``e_psi`` the heading error
against a reference that turns at ``r_set`` (``e_psi_dot = r_set - r``). So the boat turns at
``r_set`` and then holds the heading the turn reached: the rate loop is P on the rate error and
the hold its integral. A turn of ``T`` s ends ``r_set T`` from where it began whatever the
thrusters deliver (the hi-fi stand-in's slower, asymmetric thrusters turned the old open-loop
pivot turn ~10 % short: 0.13 rad over 4 s, 2026-12-22), and a ``move_forward`` holds its heading
against wind and current (2026-12-20, 25 s plan-shaped runs in the five missions' environments:
the heading changed 1.09 rad on average over the forward leg with the rate loop alone, 0.08 rad
with the hold). The error is a state, not the reference heading itself, so the surrogate's
inputs stay invariant to the world frame.

Kinetics: ``M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + tau_wind`` (Fossen 2021 eq. 6.88),
``tau = [T_p + c T_s, 0, 0.5 B (T_p - c T_s)]`` (paper eq. asv_wrench; port thrust yaws to
starboard, i.e. +r in NED). Coefficients from ``markusbuchholz/blueboat_dynamics``
(``cpp/blue_dyn.cpp``, vehicles.md section 2.1) with these transcription bugs fixed:

1. The published M is not symmetric (Y_rdot = -1.31, N_vdot = -16.41). An ideal-fluid added-mass
   matrix is symmetric (Fossen Property 6.1), so we use their mean for both off-diagonal entries.
2. C_A carries an extra factor 2 in row/column 3 and an extra factor m on X_udot u. We use
   Fossen's C(nu) from :func:`coriolis` on the symmetric M (it does no work).
3. The integration loop rotates the body acceleration by J(psi) and wraps it as an angle; we
   integrate nu in the body frame and rotate only velocities into NED.
4. The controller allocation divides both thrusters by c although the forward model scales only
   the starboard one; our macros allocate with the forward model (``macros.py``).
5. Surge damping jumps at |u| = 1.2 m/s (25 -> 20.55 N s/m); we take the larger of the two
   branches, which is continuous (they meet at |u| = 1.263 m/s).
6. The U-proportional sway-yaw terms (Y_r = -154.21 U, N_v = -1.542 U) make nu^T D nu
   indefinite at small sway speed (v = -5 mm/s, r = 0.2 rad/s, u = 1 m/s gives -0.107 W), i.e.
   damping that pumps energy in. We keep N_v as published and shrink Y_r just enough that the
   symmetric part of the sway-yaw block stays below 0.95 sqrt(D_vv D_rr), so D is dissipative
   for every state. (Splitting the excess into an antisymmetric part instead would invent a
   76 U N m s/m yaw moment from sway: a 0.1 m/s cross-current would then turn the boat.)
7. The cross-flow sway drag uses "40 * 1000" where its own formula needs rho * L * T
   (-19890 |v| instead of -90 |v|): 200x too stiff, which makes sway unstable for RK4 at the
   planner's 0.1 s step. See ``Y_v_per_absv``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

import models.dynamics.componentwise as cw
from models.dynamics.frames import coriolis_times, matvec
from models.dynamics.thrusters import (
    BATTERY_PACK_J,
    T200_MAX_FORWARD_N,
    BatteryParams,
    electrical_power,
    relative_power,
)
from models.dynamics.vehicle import Vehicle


@dataclass(frozen=True)
class BlueboatParams:
    m: float = 16.0  # kg, blue_dyn.cpp "14.5 boat + 2 * 0.75 batteries"
    Iz: float = 4.1  # kg m^2, blue_dyn.cpp
    beam: float = 0.41  # m, thruster centreline separation B, blue_dyn.cpp
    c: float = 0.78  # starboard efficiency, blue_dyn.cpp and the paper
    # Added-mass derivatives, blue_dyn.cpp.
    X_udot: float = -2.25
    Y_vdot: float = -23.13
    Y_rdot: float = -1.31
    N_vdot: float = -16.41
    N_rdot: float = -2.79
    # Nonlinear damping derivatives, blue_dyn.cpp.
    Y_vv: float = -99.99
    Y_vr: float = -5.49
    Y_rv: float = -5.49
    Y_rr: float = -8.8
    N_vv: float = -5.49
    N_vr: float = -8.8
    N_rv: float = -8.8
    N_rr: float = -3.49
    # Surge: X_u = -25 below 1.2 m/s; X_u = 64.55, X_uu = -70.92 above (blue_dyn.cpp function_1).
    X_u_low: float = -25.0
    X_u_high: float = 64.55
    X_uu_high: float = -70.92
    # Speed-dependent linear coefficients, blue_dyn.cpp (values of the closed-form expressions).
    # Y_v = 0.5 rho (L T) C_D |v| with Hoerner-type C_D(L/T = 1.01/0.09, B/T = 0.27/0.09) = 0.9945
    # (blue_dyn.cpp's formula); bug fix 7: the published "40 * 1000" replaces rho L T (= 90.9 for
    # L = 1.01 m, T = 0.09 m). We use rho * 2 L T for the two hulls: -0.5*1000*0.1818*0.9945.
    Y_v_per_absv: float = -0.5 * 1000.0 * 2 * 1.01 * 0.09 * 0.9945
    Y_r_per_U: float = -154.21
    N_v_per_U: float = -1.542
    N_r_per_U: float = -0.5192
    # The paper: tau_a = 0.15 s first-order thruster lag (not in the repo; vehicles.md 2.1).
    tau_a: float = 0.15
    # Thrust limit per T200 (thrusters.py); the analytical model is symmetric and linear in the
    # command (asymmetry and deadband belong to the hi-fi stand-in).
    t_max: float = T200_MAX_FORWARD_N
    # Wind: 0.5 rho_a V^2 C A (Fossen 2021 section 10.1). rho_a from blue_dyn.cpp; projected areas
    # from a 1.2 m x 0.6 m hull with ~0.25 m freeboard and coefficients of the order Fossen lists
    # for small craft -- assumptions, not measured (the repo's 0.001 coefficients on 5 m^2 are not
    # physical for a 1.2 m boat).
    rho_air: float = 1.225
    area_front: float = 0.15  # m^2
    area_lat: float = 0.30  # m^2
    length: float = 1.2  # m, Blueboat length (vehicles.md section 4)
    c_x: float = 0.5
    c_y: float = 0.7
    c_n: float = 0.05
    # Yaw-rate loop of the autopilot (ArduRover's steering-rate controller acts on the thrust
    # difference), N m s/rad; gain ours. Without it the published yaw damping (0.52 U + 3.49 |r|)
    # lets a 7 m/s beam wind (~0.5 N m) weathervane a "move_forward" by ~1 rad in 20 s; with it
    # the drift is ~0.015 rad/s.
    yaw_rate_gain: float = 40.0
    # Heading hold of the same autopilot (module docstring), N m/rad; gain ours. With the rate
    # loop it is overdamped (error time constant K_r / K_psi = 2 s) and stays stable with the
    # hi-fi stand-in's 0.55 s thruster lag (Routh bound ~300 N m/rad); a 0.5 N m wind moment
    # leaves a 0.025 rad heading offset instead of a drift.
    heading_hold_gain: float = 20.0
    # Turn rate the pilot's yaw input asks for, rad/s per N m of open-loop yaw moment: 1 / K_r,
    # so the demand is the rate loop's feed-forward (the 14 N m turn macros: 0.35 rad/s, what
    # the open-loop pivot turn reached, ~0.34 rad/s).
    turn_rate_per_nm: float = 1.0 / 40.0
    # Two 266.4 Wh packs; 10 W electronics hotel load (assumption).
    battery: BatteryParams = BatteryParams(capacity_j=2 * BATTERY_PACK_J, hotel_w=10.0)

    def mass_matrix(self) -> np.ndarray:
        """Symmetric M = M_RB + M_A (bug fix 1), 3 x 3."""
        yr = 0.5 * (self.Y_rdot + self.N_vdot)
        m_rb = np.diag([self.m, self.m, self.Iz])
        m_a = -np.array([[self.X_udot, 0, 0], [0, self.Y_vdot, yr], [0, yr, self.N_rdot]])
        return m_rb + m_a


class Blueboat(Vehicle):
    """Analytical 3-DOF Blueboat (see module docstring for state and action)."""

    name = "asv"
    state_names = ("x", "y", "psi", "u", "v", "r", "n_p", "n_s", "soc", "e_psi")
    action_dim = 2
    angle_idx = (2, 9)
    pos_idx = (0, 1)
    yaw_idx = 2
    thrust_idx = slice(6, 8)
    soc_idx = 8

    def __init__(self, params: BlueboatParams | None = None, damping_scale: float = 1.0) -> None:
        super().__init__()
        p = params or BlueboatParams()
        self.params = p
        self.tau_a = p.tau_a
        self.damping_scale = damping_scale
        M = torch.tensor(p.mass_matrix(), dtype=torch.float64)
        self.register_buffer("M", M)
        self.register_buffer("Minv", torch.linalg.inv(M))
        self.float()
        # Python-float copies for deriv_components (the float32 buffer values, so both forms
        # use the same numbers).
        Ms = (0.5 * (self.M + self.M.T)).tolist()
        self._m00, self._m11, self._m12 = Ms[0][0], Ms[1][1], Ms[1][2]
        self._minv = self.Minv.tolist()

    def thrust_command(self, a: Tensor) -> Tensor:
        """Open-loop thrust [port, stbd] of the commands ``a`` ``(..., 2)``, N (inside the
        limits: the command is clamped to [-1, 1]); :meth:`thrust_target` adds the autopilot."""
        return self.thruster_curve(a)

    def autopilot(
        self, r: Tensor, e_psi: Tensor, a_p: Tensor, a_s: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The autopilot (module docstring) at yaw rate ``r``, heading error ``e_psi`` and
        commands ``a_p``, ``a_s``, all ``(...)``: its differential thrust ``dn`` (N, added to port
        and taken from starboard over ``c``) and the heading error's rate ``e_psi_dot`` (rad/s).
        Tensors or componentwise inputs alike."""
        p = self.params
        n = -p.yaw_rate_gain * r + p.heading_hold_gain * e_psi
        return n / p.beam, self.turn_rate_set(a_p, a_s) - r  # N = 0.5 B (T_p - c T_s) = B dn

    def turn_rate_set(self, a_p: Tensor, a_s: Tensor) -> Tensor:
        """The turn rate ``(...)`` rad/s the commands ``a_p``, ``a_s`` ``(...)`` ask for: their
        open-loop yaw moment (the analytical thrust curve: the autopilot reads the pilot's input,
        not the thrusters) times ``turn_rate_per_nm``. Linear in the commands, so a tick that
        mixes a turn and a forward step (a step ending mid-tick) asks for its share of it."""
        p = self.params
        n = 0.5 * p.beam * p.t_max * (a_p.clamp(-1.0, 1.0) - p.c * a_s.clamp(-1.0, 1.0))
        return n * p.turn_rate_per_nm

    def thruster_curve(self, a: Tensor) -> Tensor:
        """Open-loop thrust of commands ``a`` ``(..., 2)``, N: linear and symmetric."""
        return self.params.t_max * a.clamp(-1.0, 1.0)

    def thrust_target(self, x: Tensor, a: Tensor) -> Tensor:
        return self._target(a, self.autopilot(x[..., 5], x[..., 9], a[..., 0], a[..., 1])[0])

    def _target(self, a: Tensor, dn: Tensor) -> Tensor:
        """Saturated thrust target ``(..., 2)``, N: the open-loop thrust plus the differential
        ``dn`` ``(...)``."""
        f = self.thruster_curve(a) + torch.stack((dn, -dn / self.params.c), -1)
        lo, hi = self.thrust_limits()
        return f.clamp(lo, hi)

    components_match_deriv = True

    def thrust_target_components(self, x: cw.Comps, a: cw.Comps) -> cw.Comps:
        """:meth:`thrust_target` in components: ``(port, stbd)``, N."""
        return self._target_components(a, self.autopilot(x[5], x[9], a[0], a[1])[0])

    def _target_components(self, a: cw.Comps, dn: Tensor) -> cw.Comps:
        """:meth:`_target` in components."""
        p = self.params
        lo, hi = self.thrust_limits()
        tp = (p.t_max * a[0].clamp(-1.0, 1.0) + dn).clamp(lo, hi)
        ts = (p.t_max * a[1].clamp(-1.0, 1.0) - dn / p.c).clamp(lo, hi)
        return (tp, ts)

    def deriv_components(self, x: cw.Comps, a: cw.Comps, f: cw.Comps) -> cw.Comps:
        """:meth:`deriv` written component-wise (``componentwise``): same model, term by term."""
        p = self.params
        _, _, psi, u, v, r, n_p, n_s, _, _ = x
        cn, ce, wn, we = f[0], f[1], f[3], f[4]
        c, s = torch.cos(psi), torch.sin(psi)
        uc, vc = c * cn + s * ce, -s * cn + c * ce
        uw, vw = c * wn + s * we, -s * wn + c * we
        ur, vr = u - uc, v - vc
        # thruster wrench [X, 0, N] (wrench)
        tp, ts = n_p, n_s * p.c
        wx, wy, wn_ = self.wind_components(u - uw, v - vw)  # on the body velocity
        # C(nu_r) nu_r (frames.coriolis_times, 3-DOF)
        c13 = -self._m11 * vr - self._m12 * r
        c23 = self._m00 * ur
        C = (c13 * r, c23 * r, -c13 * ur - c23 * vr)
        D = self.damping_components(ur, vr, r)
        rhs = (
            tp + ts + wx - C[0] - D[0],
            wy - C[1] - D[1],
            0.5 * p.beam * (tp - ts) + wn_ - C[2] - D[2],
        )
        acc = cw.matvec(self._minv, rhs)
        dn, e_dot = self.autopilot(r, x[9], a[0], a[1])
        tgt = self._target_components(a, dn)
        rel = relative_power(n_p, p.battery) + relative_power(n_s, p.battery)
        power = p.battery.hotel_w + p.battery.thruster_max_power_w * rel
        return (
            c * u - s * v,
            s * u + c * v,
            r,
            acc[0] + r * vc,
            acc[1] - r * uc,
            acc[2],
            (tgt[0] - n_p) / self.tau_a,
            (tgt[1] - n_s) / self.tau_a,
            -power / p.battery.capacity_j,
            e_dot,
        )

    def thrust_limits(self) -> tuple[float, float]:
        return (-self.params.t_max, self.params.t_max)

    def wrench(self, n: Tensor) -> Tensor:
        """Thruster wrench [X, 0, N] ``(..., 3)`` for thrusts ``n`` ``(..., 2)`` [port, stbd] N."""
        p = self.params
        tp, ts = n[..., 0], n[..., 1] * p.c
        return torch.stack((tp + ts, torch.zeros_like(tp), 0.5 * p.beam * (tp - ts)), -1)

    def damping_force(self, nu_r: Tensor) -> Tensor:
        """D(nu_r) nu_r, ``(..., 3)``, with bug fixes 5 and 6 (module docstring)."""
        return torch.stack(self.damping_components(*nu_r.unbind(-1)), -1)

    def damping_components(self, u: Tensor, v: Tensor, r: Tensor) -> cw.Comps:
        """:meth:`damping_force` of the relative velocity components ``(...)``."""
        p = self.params
        au, av, ar = u.abs(), v.abs(), r.abs()
        U = torch.sqrt(u * u + v * v + 1e-12)
        d11 = torch.maximum(-p.X_u_low + 0.0 * au, -p.X_u_high - p.X_uu_high * au)
        d22 = -p.Y_v_per_absv * av - p.Y_vv * av - p.Y_vr * ar
        d33 = -p.N_r_per_U * U - p.N_rv * av - p.N_rr * ar
        d23 = -p.Y_r_per_U * U - p.Y_rv * av - p.Y_rr * ar
        d32 = -p.N_v_per_U * U - p.N_vv * av - p.N_vr * ar
        # Passivity projection (bug fix 6): shrink the large Y_r entry just enough that the
        # symmetric part |d23 + d32| / 2 <= b; the small published N_v entry d32 stays as is.
        b = 0.95 * torch.sqrt(d22 * d33 + 1e-18)
        d23 = torch.maximum(torch.minimum(d23, 2 * b - d32), -2 * b - d32)
        s = self.damping_scale
        return (s * (d11 * u), s * (d22 * v + d23 * r), s * (d32 * v + d33 * r))

    def wind_force(self, nu: Tensor, wind_body: Tensor) -> Tensor:
        """Wind wrench [X, Y, N], ``(..., 3)``, from body velocity and body-frame wind (m/s).

        Fossen's C_X = -c_x cos(g), C_Y = c_y sin(g), C_N = c_n sin(2g) with the angle of attack g
        written without atan2, so the force is smooth at zero relative wind.
        """
        return torch.stack(
            self.wind_components(nu[..., 0] - wind_body[..., 0], nu[..., 1] - wind_body[..., 1]), -1
        )

    def wind_components(self, urw: Tensor, vrw: Tensor) -> cw.Comps:
        """:meth:`wind_force` of the body-frame velocity relative to the air ``(...)``."""
        p = self.params
        V = torch.sqrt(urw * urw + vrw * vrw + 1e-12)
        k = 0.5 * p.rho_air
        X = -k * p.c_x * p.area_front * V * urw
        Y = -k * p.c_y * p.area_lat * V * vrw
        N = -2.0 * k * p.c_n * p.area_lat * p.length * urw * vrw
        return (X, Y, N)

    def deriv(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        psi = x[..., 2]
        nu = x[..., 3:6]
        n = x[..., 6:8]
        c, s = torch.cos(psi), torch.sin(psi)
        # NED -> body for current and wind: R(psi)^T [n, e].
        cn, ce, wn, we = forcing[..., 0], forcing[..., 1], forcing[..., 3], forcing[..., 4]
        uc, vc = c * cn + s * ce, -s * cn + c * ce
        uw, vw = c * wn + s * we, -s * wn + c * we
        r = nu[..., 2]
        nu_r = torch.stack((nu[..., 0] - uc, nu[..., 1] - vc, r), -1)
        tau = self.wrench(n) + self.wind_force(nu, torch.stack((uw, vw), -1))
        rhs = tau - coriolis_times(self.M, nu_r) - self.damping_force(nu_r)
        nu_r_dot = matvec(self.Minv, rhs)
        # d/dt R^T v_c = [r v_c, -r u_c] for a current constant in NED.
        nu_dot = nu_r_dot + torch.stack((r * vc, -r * uc, torch.zeros_like(r)), -1)
        u, v = nu[..., 0], nu[..., 1]
        pos_dot = torch.stack((c * u - s * v, s * u + c * v, r), -1)
        dn, e_dot = self.autopilot(r, x[..., 9], a[..., 0], a[..., 1])
        n_dot = (self._target(a, dn) - n) / self.tau_a
        soc_dot = -electrical_power(n, self.params.battery) / self.params.battery.capacity_j
        return torch.cat((pos_dot, nu_dot, n_dot, soc_dot.unsqueeze(-1), e_dot.unsqueeze(-1)), -1)
