"""Training data from the truth simulator (0.01 s RK4), sampled at the planning step.

Four command families in equal parts of the non-equilibrium share (the paper, Section
"Training"): low-pass random ("smooth"), piecewise-constant random ("step"), a stabilizing
velocity controller with exploration noise ("controller"), and macro-action sequences
("macro"). A quarter of all trajectories start near equilibrium (at rest, small commands).
Every trajectory has its own random current (and wind for the ASV).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from models.dynamics.environment import FORCING_DIM
from models.dynamics.integrate import TRUTH_DT, rk4_step
from models.dynamics.macros import macro_set
from models.dynamics.thrusters import t200_command
from models.dynamics.vehicle import Vehicle
from models.sim.macro_runs import simulate_macro_trajectories

F64 = torch.float64


@dataclass
class TransitionData:
    """Trajectories at the planning step.

    Attributes:
        states: ``(N, T + 1, S)`` truth states. actions: ``(N, T, A)``.
        forcing: ``(N, FORCING_DIM)``. kind: ``(N,)`` 0 smooth, 1 step, 2 controller, 3 macro,
            4 near-equilibrium. dt: planning step, s.
    """

    states: Tensor
    actions: Tensor
    forcing: Tensor
    kind: Tensor
    dt: float

    @property
    def n_transitions(self) -> int:
        return self.actions.shape[0] * self.actions.shape[1]

    def split(self, frac_val: float, generator: torch.Generator) -> tuple[TransitionData, ...]:
        """Random split by trajectory into (train, validation)."""
        n = self.states.shape[0]
        perm = torch.randperm(n, generator=generator)
        n_val = max(1, int(n * frac_val))
        parts = []
        for idx in (perm[n_val:], perm[:n_val]):
            parts.append(
                TransitionData(
                    self.states[idx], self.actions[idx], self.forcing[idx], self.kind[idx], self.dt
                )
            )
        return tuple(parts)

    @staticmethod
    def concat(parts: list[TransitionData]) -> TransitionData:
        """Trajectories of several data sets with the same horizon and step, in order."""
        if len({(d.actions.shape[1], d.dt) for d in parts}) != 1:
            raise ValueError("data sets differ in horizon or step")
        return TransitionData(
            torch.cat([d.states for d in parts]),
            torch.cat([d.actions for d in parts]),
            torch.cat([d.forcing for d in parts]),
            torch.cat([d.kind for d in parts]),
            parts[0].dt,
        )


def _random_initial(veh: Vehicle, n: int, near_eq: Tensor, g: torch.Generator) -> Tensor:
    S = veh.state_dim
    x = torch.zeros(n, S, dtype=F64)
    _, hi = veh.thrust_limits()
    if veh.name == "auv":
        x[:, 0:3] = (torch.rand(n, 3, generator=g, dtype=F64) * 2 - 1) * torch.tensor([20, 20, 5])
        x[:, 3:5] = torch.randn(n, 2, generator=g, dtype=F64) * 0.02
        x[:, 5] = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
        vel_scale = torch.tensor([0.5, 0.4, 0.3, 0.1, 0.1, 0.4], dtype=F64)
        x[:, 6:12] = (torch.rand(n, 6, generator=g, dtype=F64) * 2 - 1) * vel_scale
    else:
        x[:, 0:2] = (torch.rand(n, 2, generator=g, dtype=F64) * 2 - 1) * 30
        x[:, 2] = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
        vel_scale = torch.tensor([1.0, 0.25, 0.5], dtype=F64)
        x[:, 3:6] = (torch.rand(n, 3, generator=g, dtype=F64) * 2 - 1) * vel_scale
    if veh.name == "auv":  # thrusts of a 4-DOF demand (no roll/pitch torque, see below)
        w4 = torch.rand(n, 4, generator=g, dtype=F64) * 0.6 - 0.3
        x[:, veh.thrust_idx] = veh.thrust_command(_auv_wrench_to_command(veh, w4))
    else:
        x[:, veh.thrust_idx] = (torch.rand(n, 2, generator=g, dtype=F64) * 0.6 - 0.3) * hi
    x[:, veh.soc_idx] = 0.3 + 0.7 * torch.rand(n, generator=g, dtype=F64)
    if veh.name == "asv":  # heading-hold error: what a turn's end or a gust leaves, +-0.3 rad
        x[:, 9] = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * 0.3
    # near equilibrium: at rest, level, thrusters idle
    vel = slice(6, 12) if veh.name == "auv" else slice(3, 6)
    x[near_eq, vel] *= 0.02
    x[near_eq, veh.thrust_idx] *= 0.02
    if veh.name == "asv":
        x[near_eq, 9] *= 0.02
    if veh.name == "auv":
        x[near_eq, 3:5] *= 0.1
    return x


def _random_forcing(veh: Vehicle, n: int, near_eq: Tensor, g: torch.Generator) -> Tensor:
    f = torch.zeros(n, FORCING_DIM, dtype=F64)
    cur = 0.5 * torch.rand(n, generator=g, dtype=F64)
    ang = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
    f[:, 0], f[:, 1] = cur * torch.cos(ang), cur * torch.sin(ang)
    if veh.name == "auv":
        f[:, 2] = torch.randn(n, generator=g, dtype=F64) * 0.02
    else:
        wind = 12.0 * torch.rand(n, generator=g, dtype=F64)
        wang = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
        f[:, 3], f[:, 4] = wind * torch.cos(wang), wind * torch.sin(wang)
    calm = near_eq & (torch.rand(n, generator=g, dtype=F64) < 0.5)
    f[calm] = 0.0
    return f


def _auv_wrench_to_command(veh: Vehicle, w4: Tensor) -> Tensor:
    """AUV: normalized [X, Y, Z, N] demands in [-1, 1] -> T200 commands (no roll/pitch demand,
    as the autopilot holds attitude; random raw thruster commands would flip the vehicle)."""
    scale = torch.tensor([60.0, 60.0, 50.0, 0.0, 0.0, 2.5], dtype=F64)
    w6 = torch.zeros(*w4.shape[:-1], 6, dtype=F64)
    w6[..., [0, 1, 2, 5]] = w4
    return _auv_allocate(veh, w6 * scale)


def _auv_allocate(veh: Vehicle, wrench: Tensor) -> Tensor:
    """AUV body wrench ``(..., 6)`` plus the trim heave -> T200 commands ``(..., 8)``."""
    w = wrench.clone()
    w[..., 2] -= veh.params.weight - veh.params.buoyancy
    return t200_command(w @ veh.Bpinv.to(F64).T, veh.params.f_fwd, veh.params.f_rev)


def _open_loop_commands(veh: Vehicle, kind: Tensor, T: int, g: torch.Generator) -> Tensor:
    n, A_out = kind.shape[0], veh.action_dim
    A = 4 if veh.name == "auv" else A_out
    acts = torch.zeros(n, T, A_out, dtype=F64)
    # smooth: exponentially filtered uniform noise
    noise = torch.rand(n, T, A, generator=g, dtype=F64) * 2 - 1
    alpha = 0.02 + 0.2 * torch.rand(n, 1, generator=g, dtype=F64)
    smooth = torch.zeros(n, A, dtype=F64)
    smooth_seq = []
    for t in range(T):
        smooth = (1 - alpha) * smooth + alpha * noise[:, t] * 3.0
        smooth_seq.append(smooth.clamp(-1, 1))
    smooth_acts = torch.stack(smooth_seq, 1)
    # step: piecewise constant, segments of 1-5 s
    seg = torch.rand(n, T, generator=g) < 1.0 / 30.0  # mean segment 3 s at dt = 0.1 s
    seg[:, 0] = True
    seg_id = seg.cumsum(1) - 1
    levels = torch.rand(n, T, A, generator=g, dtype=F64) * 2 - 1
    step_acts = torch.gather(levels, 1, seg_id.unsqueeze(-1).expand(n, T, A))
    if veh.name == "auv":
        smooth_acts = _auv_wrench_to_command(veh, smooth_acts)
        step_acts = _auv_wrench_to_command(veh, step_acts)
    # macro: macro-action sequences with 1-8 s durations, mildly scaled
    ms = macro_set(veh.name)
    cmds = ms.commands(F64)
    mseg = torch.rand(n, T, generator=g) < 1.0 / 45.0
    mseg[:, 0] = True
    mid = torch.randint(0, len(ms.macros), (n, T), generator=g)
    mid = torch.gather(mid, 1, mseg.cumsum(1) - 1)
    macro_acts = cmds[mid]
    # near equilibrium: small commands around stabilize
    eq_acts = cmds[ms.index("stabilize")] + 0.03 * (torch.rand(n, T, A_out, generator=g) * 2 - 1)
    for k, src in ((0, smooth_acts), (1, step_acts), (3, macro_acts), (4, eq_acts.to(F64))):
        acts[kind == k] = src[kind == k]
    return acts


def _controller(veh: Vehicle, x: Tensor, g: torch.Generator) -> Tensor:
    """Stabilizing velocity controller: commands that damp the body velocity, plus noise."""
    n = x.shape[0]
    if veh.name == "auv":
        nu = x[:, 6:12]
        wrench = -torch.tensor([60.0, 60.0, 60.0, 2.0, 2.0, 3.0], dtype=F64) * nu
        wrench[:, [0, 1, 2, 5]] += torch.randn(n, 4, generator=g, dtype=F64) * torch.tensor(
            [9.0, 9.0, 7.5, 0.4], dtype=F64
        )
        return _auv_allocate(veh, wrench).clamp(-1, 1)
    else:
        u, r = x[:, 3], x[:, 5]
        X, N = -40.0 * u, -8.0 * r
        tp = 0.5 * (X + N / (0.5 * veh.params.beam))
        ts = 0.5 * (X - N / (0.5 * veh.params.beam)) / veh.params.c
        cmd = torch.stack((tp, ts), -1) / veh.params.t_max
    return (cmd + 0.15 * torch.randn(n, veh.action_dim, generator=g, dtype=F64)).clamp(-1, 1)


def generate(
    vehicle: Vehicle,
    n_transitions: int,
    seed: int,
    dt: float = 0.1,
    horizon_s: float = 10.0,
    progress: bool = False,
    hifi: bool = False,
) -> TransitionData:
    """Generate about ``n_transitions`` truth transitions in trajectories of ``horizon_s``.

    Args:
        vehicle: the analytical simulator (run in float64 here).
        n_transitions: total transitions (rounded up to whole trajectories).
        seed: generator seed; the same seed gives the same data.
        dt: planning step, s (multiple of TRUTH_DT).
        hifi: simulate with the hi-fi stand-in instead (its vehicle, and a world per trajectory
            with the Gauss-Markov current and waves of a random sea state around the sampled
            mean forcing); ``forcing`` stays the mean, with the sea state: what the planner
            knows.
    """
    veh = vehicle.double()
    world = None
    if hifi:
        from models.sim.hifi import HifiWorld, make_hifi_vehicle

        veh = make_hifi_vehicle(vehicle.name).double()
    T = round(horizon_s / dt)
    n = math.ceil(n_transitions / T)
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, generator=g)
    near_eq = u < 0.25
    kind = torch.where(near_eq, 4, (torch.rand(n, generator=g) * 4).long().clamp(max=3))
    x = _random_initial(veh, n, near_eq, g)
    forcing = _random_forcing(veh, n, near_eq, g)
    acts = _open_loop_commands(veh, kind, T, g)
    if hifi:
        envs = _environments(forcing, g)
        forcing = torch.stack([e.forcing(F64) for e in envs])  # with each one's sea state
        world = HifiWorld(envs, veh.hp, generator=g)
    ctrl = kind == 2
    sub = round(dt / TRUTH_DT)
    states = [x]
    it = range(T)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"truth rollouts ({n} x {T} steps)", unit="step", leave=False)
    with torch.no_grad():
        for t in it:
            if ctrl.any():
                acts[ctrl, t] = _controller(veh, x[ctrl], g)
            a = acts[:, t]
            f = forcing
            if world is not None:
                f = world.forcing(x[:, 2] if veh.name == "auv" else None)
                world.step(dt)
            for _ in range(sub):
                x = rk4_step(veh, x, a, f, TRUTH_DT)
            states.append(x)
    return TransitionData(torch.stack(states, 1), acts, forcing, kind, dt)


def _environments(forcing: Tensor, g: torch.Generator) -> list:
    """Mean conditions of each trajectory (from its forcing) plus a random sea state."""
    from models.dynamics.environment import Environment

    hs = torch.rand(forcing.shape[0], generator=g, dtype=F64) * 1.2
    tp = 4.0 + 3.0 * torch.rand(forcing.shape[0], generator=g, dtype=F64)
    out = []
    for f, h, p in zip(forcing.tolist(), hs.tolist(), tp.tolist(), strict=True):
        speed = math.hypot(f[3], f[4])
        frm = math.degrees(math.atan2(-f[4], -f[3])) % 360.0  # wind comes from opposite "toward"
        out.append(Environment((f[0], f[1], f[2]), speed, frm, h, p))
    return out


def simulate_macro_runs(
    platform: str,
    n_transitions: int,
    seed: int,
    dt: float = 0.1,
    run_s: float = 60.0,
) -> TransitionData:
    """Whole hi-fi macro runs as the planner executes them, about ``n_transitions`` in all.

    Each run starts at rest and holds random macros for 2-10 s each over ``run_s`` in its own
    mean conditions and sea state (:func:`models.sim.macro_runs.simulate_macro_trajectories`, a
    different seed from the validation's). The short trajectories of :func:`generate` start
    from random states and never reach the steady states of long runs (a Blueboat weathervaning
    in the wind after 30 s of ``move_forward``); these do. ``forcing`` is the mean, as in
    :func:`generate`.
    """
    n = max(1, math.ceil(n_transitions / round(run_s / dt)))
    acts, forcing, states = simulate_macro_trajectories(platform, n, seed, horizon_s=run_s, dt=dt)
    return TransitionData(states, acts, forcing, torch.full((n,), 3, dtype=torch.long), dt)


def cut_runs(runs: TransitionData, horizon_s: float = 10.0) -> TransitionData:
    """``runs`` cut into consecutive ``horizon_s`` trajectories (a tail shorter than one is
    dropped), so they sit beside :func:`generate`'s in one :class:`TransitionData`."""
    n, steps, S = runs.states.shape[0], runs.actions.shape[1], runs.states.shape[-1]
    chunk = round(horizon_s / runs.dt)
    per_run = steps // chunk
    windows = torch.stack(
        [runs.states[:, i * chunk : (i + 1) * chunk + 1] for i in range(per_run)], 1
    )
    return TransitionData(
        windows.reshape(n * per_run, chunk + 1, S),
        runs.actions[:, : per_run * chunk].reshape(n * per_run, chunk, -1),
        runs.forcing.repeat_interleave(per_run, 0),
        runs.kind.repeat_interleave(per_run, 0),
        runs.dt,
    )


def generate_macro_runs(
    platform: str,
    n_transitions: int,
    seed: int,
    dt: float = 0.1,
    run_s: float = 60.0,
    horizon_s: float = 10.0,
) -> TransitionData:
    """:func:`simulate_macro_runs` cut into ``horizon_s`` trajectories (:func:`cut_runs`)."""
    runs = simulate_macro_runs(platform, n_transitions, seed, dt=dt, run_s=run_s)
    return cut_runs(runs, horizon_s)
