"""The twelve automated component checks of the analytical simulators (paper, Section V-B).

``run_checks(platform)`` returns one :class:`CheckResult` per check; ``wmplan validate --checks``
prints them and the test suite asserts on the same functions. All checks run in float64 with
fixed seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import torch

from models.dynamics.blueboat import Blueboat, BlueboatParams
from models.dynamics.bluerov2 import BlueROV2Heavy, BlueROV2Params
from models.dynamics.environment import Environment, calm
from models.dynamics.frames import coriolis, coriolis_times
from models.dynamics.integrate import TRUTH_DT, simulate, simulate_truth
from models.dynamics.macros import macro_set, make_vehicle
from models.dynamics.sensors import sensor_for
from models.dynamics.vehicle import Vehicle

F64 = torch.float64


@dataclass(frozen=True)
class CheckResult:
    name: str
    passed: bool
    detail: str

    def as_dict(self) -> dict:
        return asdict(self)


def _veh(platform: str) -> Vehicle:
    return make_vehicle(platform).double()


def _rest(veh: Vehicle, batch: int = 1) -> torch.Tensor:
    n_pose = 6 if veh.name == "auv" else 3
    return veh.rest_state(torch.zeros(batch, n_pose, dtype=F64))


def _nu_slice(veh: Vehicle) -> slice:
    return slice(6, 12) if veh.name == "auv" else slice(3, 6)


def _macro_cmd(platform: str, name: str) -> torch.Tensor:
    ms = macro_set(platform)
    return ms.commands(F64)[ms.index(name)]


def check_mass_matrix_spd(platform: str) -> CheckResult:
    M = _veh(platform).M
    asym = (M - M.T).abs().max().item()
    eig_min = torch.linalg.eigvalsh(M).min().item()
    ok = asym < 1e-12 and eig_min > 0
    return CheckResult(
        "mass_matrix_spd", ok, f"max|M-M^T|={asym:.1e}, min eigenvalue={eig_min:.4g}"
    )


def check_coriolis_skew(platform: str) -> CheckResult:
    veh = _veh(platform)
    g = torch.Generator().manual_seed(1)
    nu = torch.randn(512, veh.M.shape[0], generator=g, dtype=F64)
    C = coriolis(veh.M, nu)
    skew = (C + C.transpose(-1, -2)).abs().max().item()
    work = torch.einsum("bi,bij,bj->b", nu, C, nu).abs().max().item()
    fast = (coriolis_times(veh.M, nu) - (C @ nu.unsqueeze(-1)).squeeze(-1)).abs().max().item()
    ok = skew < 1e-9 and work < 1e-9 and fast < 1e-9
    return CheckResult(
        "coriolis_skew_no_work",
        ok,
        f"max|C+C^T|={skew:.1e}, max|nu^T C nu|={work:.1e}, |C nu - fast|={fast:.1e}",
    )


def check_damping_dissipative(platform: str) -> CheckResult:
    veh = _veh(platform)
    g = torch.Generator().manual_seed(2)
    if platform == "auv":
        nu = (torch.rand(20000, 6, generator=g, dtype=F64) * 2 - 1) * 1.5
    else:
        scale = torch.tensor([2.0, 0.5, 1.5], dtype=F64)
        nu = (torch.rand(20000, 3, generator=g, dtype=F64) * 2 - 1) * scale
        nu[:10000, 1] *= 0.02  # the indefinite region of the published model is at small sway
    power = (nu * veh.damping_force(nu)).sum(-1)
    mn = power.min().item()
    return CheckResult(
        "damping_dissipative",
        mn >= 0.0,
        f"min nu^T D(nu) nu = {mn:.3e} W over {nu.shape[0]} velocities in the envelope",
    )


def check_actuator_lag(platform: str) -> CheckResult:
    veh = _veh(platform)
    cmd = _macro_cmd(platform, "move_forward")
    traj = simulate_truth(veh, _rest(veh), cmd.expand(1, 300, -1), calm(F64), dt=TRUTH_DT)
    f = traj[0, :, veh.thrust_idx][:, 0]
    target = veh.thrust_command(cmd)[0].item()
    frac = (f / target).numpy()
    k = int((frac < 1 - math.exp(-1)).sum())  # first sample at or past 63.2 %
    lo, hi = frac[k - 1], frac[k]
    t63 = ((k - 1) + (1 - math.exp(-1) - lo) / (hi - lo)) * TRUTH_DT
    err = abs(t63 - veh.tau_a) / veh.tau_a
    return CheckResult(
        "actuator_lag_time_constant",
        bool(err < 0.02),
        f"63.2% rise at {t63:.4f} s, tau_a = {veh.tau_a} s (error {100 * err:.2f}%)",
    )


def check_battery_monotone(platform: str) -> CheckResult:
    veh = _veh(platform)
    g = torch.Generator().manual_seed(3)
    acts = torch.rand(16, 600, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    traj = simulate(veh, _rest(veh, 16), acts, calm(F64), substeps=2)
    soc = traj[..., veh.soc_idx]
    rise = soc.diff(dim=1).max().item()
    used = (soc[:, 0] - soc[:, -1]).min().item()
    return CheckResult(
        "battery_monotone",
        rise <= 0.0 and used > 0.0,
        f"max soc increase per step {rise:.2e}; min charge used over 60 s {100 * used:.3f}%",
    )


def check_drift_under_current(platform: str) -> CheckResult:
    veh = _veh(platform)
    env = Environment(current_ned=(0.3, 0.2, 0.0))
    cmd = _macro_cmd(platform, "stabilize")
    traj = simulate(veh, _rest(veh), cmd.expand(1, 600, -1), env.forcing(F64), substeps=2)
    d = traj[0, -1, :2] - traj[0, 0, :2]
    ang = math.degrees(math.atan2(d[1].item(), d[0].item()) - math.atan2(0.2, 0.3))
    speed = (traj[0, -1, :2] - traj[0, -11, :2]).norm().item()  # over the last 1 s
    cur = math.hypot(0.3, 0.2)
    ok = abs(ang) < 5.0 and abs(speed - cur) / cur < 0.1
    return CheckResult(
        "drift_under_current",
        ok,
        f"drift direction off the current by {ang:.2f} deg; ground speed {speed:.3f} m/s "
        f"vs current {cur:.3f} m/s after 60 s",
    )


def check_passive_stability(platform: str) -> CheckResult:
    veh = _veh(platform)
    if platform == "asv":
        # 3-DOF: the trim point at rest in calm water must be an exact equilibrium.
        cmd = _macro_cmd(platform, "stabilize")
        traj = simulate(veh, _rest(veh), cmd.expand(1, 600, -1), calm(F64), substeps=2)
        dev = (traj[0, :, :8] - traj[0, :1, :8]).abs().max().item()
        return CheckResult(
            "rest_equilibrium",
            dev < 1e-12,
            f"max state change over 60 s at rest, thrusters off: {dev:.1e}",
        )
    # AUV (CB above CG plus the autopilot roll/pitch hold of bluerov2.py): holding station in a
    # 0.36 m/s current, roll and pitch stay below 0.002 rad for 60 s,
    # and a 0.1 rad roll/pitch upset decays below 0.002 rad within 30 s (CB above CG).
    hold = _macro_cmd("auv", "stabilize")
    env = Environment(current_ned=(0.3, 0.2, 0.0)).forcing(F64)
    level = simulate(veh, _rest(veh), hold.expand(1, 600, -1), env, substeps=2)
    level_max = level[0, :, 3:5].abs().max().item()
    x0 = _rest(veh)
    x0[0, 3:5] = 0.1
    upset = simulate(veh, x0, hold.expand(1, 300, -1), calm(F64), substeps=2)
    upset_end = upset[0, -1, 3:5].abs().max().item()
    ok = level_max < 0.002 and upset_end < 0.002
    return CheckResult(
        "passive_roll_pitch_stabilization",
        ok,
        f"max |roll|,|pitch| holding 60 s in a 0.36 m/s current {level_max:.2e} rad; "
        f"0.1 rad upset after 30 s {upset_end:.2e} rad",
    )


def check_sensor_noise(platform: str) -> CheckResult:
    veh = _veh(platform)
    sensor = sensor_for(platform)
    g = torch.Generator().manual_seed(4)
    n = 20000
    x = _rest(veh, n)
    y = sensor.measure(x, generator=g)
    err = y - x
    sig = torch.tensor(sensor.sigma, dtype=F64)
    noisy = sig > 0
    std_rel = (err.std(0)[noisy] / sig[noisy] - 1).abs().max().item()
    mean_z = (err.mean(0)[noisy] / (sig[noisy] / math.sqrt(n))).abs().max().item()
    exact = err[:, ~noisy].abs().max().item() if (~noisy).any() else 0.0
    ok = std_rel < 0.03 and mean_z < 4.5 and exact == 0.0
    return CheckResult(
        "sensor_noise_statistics",
        ok,
        f"{sensor.name}: max |std/sigma - 1| = {std_rel:.4f}, max |mean| = {mean_z:.2f} "
        f"standard errors, unobserved components exact",
    )


def check_actuation_structure(platform: str) -> CheckResult:
    veh = _veh(platform)
    ms = macro_set(platform)
    if platform == "asv":
        g = torch.Generator().manual_seed(5)
        n = (torch.rand(10000, 2, generator=g, dtype=F64) * 2 - 1) * veh.params.t_max
        lateral = veh.wrench(n)[:, 1].abs().max().item()
        sway = [m for m in ms.names if "sway" in m]
        ok = lateral == 0.0 and not sway
        return CheckResult(
            "no_lateral_force",
            ok,
            f"max |Y| over 10000 thrust pairs {lateral:.1e} N; sway macros: {sway or 'none'}",
        )
    assert isinstance(veh, BlueROV2Heavy)
    rank = int(torch.linalg.matrix_rank(veh.Bmat))
    trim = torch.tensor([0, 0, -(veh.params.weight - veh.params.buoyancy), 0, 0, 0], dtype=F64)
    worst = 0.0
    for m in ms.macros:
        tau = veh.thrust_command(torch.tensor(m.command, dtype=F64)) @ veh.Bmat.T
        worst = max(worst, (tau - torch.tensor(m.wrench, dtype=F64) - trim).abs().max().item())
    yaw_arm = veh.Bmat[5, 0].abs().item()
    ok = rank == 6 and worst < 1e-5 and abs(yaw_arm - 0.1888) < 5e-4
    return CheckResult(
        "allocation_full_rank",
        ok,
        f"rank B = {rank}; max macro wrench error {worst:.1e}; yaw arm {yaw_arm:.4f} m",
    )


def check_yaw_sign(platform: str) -> CheckResult:
    veh = _veh(platform)
    ms = macro_set(platform)
    cmds = torch.stack([_macro_cmd(platform, "turn_right"), _macro_cmd(platform, "turn_left")])
    traj = simulate(veh, _rest(veh, 2), cmds[:, None].expand(2, 30, -1), calm(F64), substeps=2)
    right, left = traj[0, -1, veh.yaw_idx].item(), traj[1, -1, veh.yaw_idx].item()
    ok = right > 0.05 and left < -0.05 and "turn_right" in ms
    return CheckResult(
        "yaw_sign_convention",
        ok,
        f"after 3 s: turn_right psi = {right:+.3f} rad (clockwise from above, NED), "
        f"turn_left {left:+.3f} rad",
    )


def check_thrust_saturation(platform: str) -> CheckResult:
    veh = _veh(platform)
    if platform == "auv":
        hi, lo = veh.params.f_fwd, -veh.params.f_rev
    else:
        hi, lo = veh.params.t_max, -veh.params.t_max
    over = torch.full((2, veh.action_dim), 5.0, dtype=F64)
    over[1] = -5.0
    tgt = veh.thrust_command(over)
    traj = simulate_truth(veh, _rest(veh, 2), over[:, None].expand(2, 20, -1), calm(F64))
    f = traj[..., veh.thrust_idx]
    ok = (
        torch.allclose(tgt[0], torch.full_like(tgt[0], hi))
        and torch.allclose(tgt[1], torch.full_like(tgt[1], lo))
        and f.max().item() <= hi + 1e-9
        and f.min().item() >= lo - 1e-9
    )
    return CheckResult(
        "thrust_saturation",
        ok,
        f"command +-5 -> target [{tgt[1].min().item():.2f}, {tgt[0].max().item():.2f}] N; "
        f"thrust state stayed in [{f.min().item():.2f}, {f.max().item():.2f}] N",
    )


def check_energy_conservation(platform: str) -> CheckResult:
    """Without damping, thrust, restoring and the autopilot, kinetic energy is conserved (C does
    no work)."""
    if platform == "auv":
        veh: Vehicle = BlueROV2Heavy(
            BlueROV2Params(rate_gains=(0.0, 0.0, 0.0), attitude_gains=(0.0, 0.0)),
            damping_scale=0.0,
            restoring_scale=0.0,
        ).double()
    else:
        no_air = replace(
            BlueboatParams(), c_x=0.0, c_y=0.0, c_n=0.0, yaw_rate_gain=0.0, heading_hold_gain=0.0
        )
        veh = Blueboat(no_air, damping_scale=0.0).double()
    nus = _nu_slice(veh)
    x0 = _rest(veh)
    if platform == "auv":
        x0[0, nus] = torch.tensor([0.4, -0.2, 0.1, 0.2, -0.1, 0.3], dtype=F64)
    else:
        x0[0, nus] = torch.tensor([0.8, 0.1, 0.3], dtype=F64)
    zero = torch.zeros(1, 200, veh.action_dim, dtype=F64)
    traj = simulate_truth(veh, x0, zero, calm(F64))
    nu = traj[0, :, nus]
    ke = 0.5 * torch.einsum("ti,ij,tj->t", nu, veh.M, nu)
    drift = ((ke - ke[0]).abs().max() / ke[0]).item()
    return CheckResult(
        "energy_conservation_undamped",
        drift < 1e-6,
        f"relative kinetic-energy drift over 20 s with D = 0, tau = 0, g = 0: {drift:.1e}",
    )


CHECKS: tuple[Callable[[str], CheckResult], ...] = (
    check_mass_matrix_spd,
    check_coriolis_skew,
    check_damping_dissipative,
    check_actuator_lag,
    check_battery_monotone,
    check_drift_under_current,
    check_passive_stability,
    check_sensor_noise,
    check_actuation_structure,
    check_yaw_sign,
    check_thrust_saturation,
    check_energy_conservation,
)


def run_checks(platform: str) -> list[CheckResult]:
    """Run all twelve component checks for ``auv`` or ``asv``; a crash counts as a failure."""
    macro_set(platform)  # raises KeyError for an unknown platform
    out = []
    for chk in CHECKS:
        try:
            out.append(chk(platform))
        except Exception as exc:  # a broken check must show up as failed, with the reason
            out.append(CheckResult(chk.__name__.removeprefix("check_"), False, f"error: {exc!r}"))
    return out
