"""Random macro-action runs in the hi-fi simulator: the hi-fi validation's trajectories, the
fine-tune's 60 s macro runs and the drift fit's runs.

Macro sequences (the planner's commands: random macros, :data:`STEP_S` 2-10 s per step), each
with its own random mean current, wind and sea state; the hi-fi world adds its Gauss-Markov
current and waves, which a surrogate does not see (it gets the mean forcing, as the planner
does).
"""

from __future__ import annotations

import math

import torch

from models.dynamics.environment import Environment
from models.dynamics.macros import macro_set
from models.sim.hifi import HifiWorld, make_hifi_vehicle, simulate_hifi

F64 = torch.float64
# Duration range (s) of each macro step of the validation trajectories. The card records it
# (``validation.step_s``) and the planner keeps a ``*-hifi`` model's steps within it.
STEP_S = (2.0, 10.0)


def _uniform_steps(lo_hi: tuple[float, float], dt: float, g: torch.Generator) -> int:
    lo, hi = round(lo_hi[0] / dt), round(lo_hi[1] / dt)
    return int(torch.randint(lo, hi + 1, (1,), generator=g))


def macro_trajectories(
    platform: str,
    n: int,
    seed: int,
    horizon_s: float = 60.0,
    dt: float = 0.1,
) -> tuple[torch.Tensor, list[Environment], torch.Tensor]:
    """``n`` random macro sequences ``(n, T, A)`` (any macro, :data:`STEP_S` each), their
    environments (mean current up to 0.15 m/s, ASV wind up to 8 m/s, Hs up to 1.2 m, Tp 4-7 s)
    and start states ``(n, S)`` at rest (the AUV at 5 m depth)."""
    g = torch.Generator().manual_seed(seed)
    ms = macro_set(platform)
    cmds = ms.commands(F64)
    T = round(horizon_s / dt)
    acts = torch.empty(n, T, cmds.shape[1], dtype=F64)
    envs = []
    for i in range(n):
        t = 0
        while t < T:
            k = int(torch.randint(len(ms.names), (1,), generator=g))
            steps = _uniform_steps(STEP_S, dt, g)
            acts[i, t : t + steps] = cmds[k]
            t += steps
        r = torch.rand(6, generator=g, dtype=F64)
        ang = 2 * math.pi * r[0].item()
        cur = 0.15 * r[1].item()
        envs.append(
            Environment(
                current_ned=(cur * math.cos(ang), cur * math.sin(ang), 0.0),
                wind_speed=8.0 * r[2].item() if platform == "asv" else 0.0,
                wind_from_deg=360.0 * r[3].item(),
                wave_hs=1.2 * r[4].item(),
                wave_tp=4.0 + 3.0 * r[5].item(),
            )
        )
    veh = make_hifi_vehicle(platform).double()
    n_pose = 6 if platform == "auv" else 3
    pose = torch.zeros(n, n_pose, dtype=F64)
    if platform == "auv":
        pose[:, 2] = 5.0  # working depth
    return acts, envs, veh.rest_state(pose)


def simulate_macro_trajectories(
    platform: str,
    n: int,
    seed: int,
    horizon_s: float = 60.0,
    dt: float = 0.1,
    worlds: int = 1,
    world_seed: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`macro_trajectories` run in the hi-fi simulator, its world seeded
    ``world_seed`` (default ``seed + 1``).

    With ``worlds`` > 1 the same ``n`` command sequences run in that many worlds in one batch
    (world-major: row ``w * n + i`` is sequence ``i`` in world ``w``); the step is op-bound, so
    K worlds cost about one. Returns actions ``(worlds * n, T, A)``, the mean forcing
    ``(worlds * n, FORCING_DIM)`` (what the surrogate and the planner see) and the hi-fi states
    ``(worlds * n, T + 1, S)``."""
    acts, envs, x0 = macro_trajectories(platform, n, seed, horizon_s=horizon_s, dt=dt)
    envs = envs * worlds
    acts, x0 = acts.repeat(worlds, 1, 1), x0.repeat(worlds, 1)
    veh = make_hifi_vehicle(platform).double()
    seed_w = seed + 1 if world_seed is None else world_seed
    world = HifiWorld(envs, veh.hp, torch.Generator().manual_seed(seed_w))
    with torch.no_grad():
        truth = simulate_hifi(veh, x0, acts, world, dt=dt)
    return acts, torch.stack([e.forcing(F64) for e in envs]), truth
