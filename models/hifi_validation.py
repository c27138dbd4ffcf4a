"""Open-loop validation of a surrogate against the hi-fi simulator (``--sim hifi``).

Macro-action trajectories (the planner's commands: random macro sequences, :data:`STEP_S`
2-10 s per step, 60 s), each with its own random mean current, wind and sea state; the hi-fi
world adds its Gauss-Markov current and waves, which the surrogate does not see (it gets the
mean forcing, as the planner does). Position and yaw RMSE at 10 / 30 / 60 s
(:func:`models.validation.rmse_table`).

No model that sees only the mean forcing can follow one world's Gauss-Markov current and wave
phases, so the validation has a floor: :func:`worlds_mean_report` runs the same commands in
more worlds and measures the validation's world, and a model, against their mean.
"""

from __future__ import annotations

import copy
import functools
import math

import torch

from models.dynamics.environment import Environment
from models.dynamics.hifi import HifiWorld, make_hifi_vehicle, simulate_hifi
from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from models.validation import rmse_table

F64 = torch.float64
# Duration range (s) of each macro step of the validation trajectories. The card records it
# (``validation.step_s``) and the planner keeps a ``*-hifi`` model's steps within it.
STEP_S = (2.0, 10.0)


# Plan-shaped sequences (``shape="plan"``): what the planner's skeletons look like -- legs of
# ``move_forward`` (PLAN_LEG_S, s) each after one other macro held briefly (PLAN_MANOEUVRE_S, s:
# the plans' turns run 0.3-8 s, shorter than STEP_S allows). The fine-tune can train on them
# (`train --hifi --plan-runs`); so far that made its errors worse (README, "Transfer").
PLAN_LEG_S = (3.0, 20.0)
PLAN_MANOEUVRE_S = (0.3, 6.0)
SHAPES = ("random", "plan")


def _uniform_steps(lo_hi: tuple[float, float], dt: float, g: torch.Generator) -> int:
    lo, hi = round(lo_hi[0] / dt), round(lo_hi[1] / dt)
    return int(torch.randint(lo, hi + 1, (1,), generator=g))


def macro_trajectories(
    platform: str,
    n: int,
    seed: int,
    horizon_s: float = 60.0,
    dt: float = 0.1,
    shape: str = "random",
) -> tuple[torch.Tensor, list[Environment], torch.Tensor]:
    """``n`` macro sequences ``(n, T, A)``, their environments, start states ``(n, S)``.

    ``shape``: ``"random"`` (the validation's: any macro, :data:`STEP_S` each) or ``"plan"``
    (alternating a brief manoeuvre and a forward leg, :data:`PLAN_MANOEUVRE_S` /
    :data:`PLAN_LEG_S`)."""
    if shape not in SHAPES:
        raise ValueError(f"unknown sequence shape {shape!r}; known: {', '.join(SHAPES)}")
    g = torch.Generator().manual_seed(seed)
    ms = macro_set(platform)
    cmds = ms.commands(F64)
    forward = ms.index("move_forward")
    others = [k for k in range(len(ms.names)) if k != forward]
    T = round(horizon_s / dt)
    acts = torch.empty(n, T, cmds.shape[1], dtype=F64)
    envs = []
    for i in range(n):
        t, leg = 0, False
        while t < T:
            if shape == "random":
                k = int(torch.randint(len(ms.names), (1,), generator=g))
                steps = _uniform_steps(STEP_S, dt, g)
            elif leg:
                k, steps = forward, _uniform_steps(PLAN_LEG_S, dt, g)
            else:
                k = others[int(torch.randint(len(others), (1,), generator=g))]
                steps = _uniform_steps(PLAN_MANOEUVRE_S, dt, g)
            leg = not leg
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
    shape: str = "random",
    worlds: int = 1,
    world_seed: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`macro_trajectories` (of ``shape``) run in the hi-fi simulator, its world seeded
    ``world_seed`` (default ``seed + 1``).

    With ``worlds`` > 1 the same ``n`` command sequences run in that many worlds in one batch
    (world-major: row ``w * n + i`` is sequence ``i`` in world ``w``); the step is op-bound, so
    K worlds cost about one. Returns actions ``(worlds * n, T, A)``, the mean forcing
    ``(worlds * n, FORCING_DIM)`` (what the surrogate and the planner see) and the hi-fi states
    ``(worlds * n, T + 1, S)``."""
    acts, envs, x0 = macro_trajectories(platform, n, seed, horizon_s=horizon_s, dt=dt, shape=shape)
    envs = envs * worlds
    acts, x0 = acts.repeat(worlds, 1, 1), x0.repeat(worlds, 1)
    veh = make_hifi_vehicle(platform).double()
    seed_w = seed + 1 if world_seed is None else world_seed
    world = HifiWorld(envs, veh.hp, torch.Generator().manual_seed(seed_w))
    with torch.no_grad():
        truth = simulate_hifi(veh, x0, acts, world, dt=dt)
    return acts, torch.stack([e.forcing(F64) for e in envs]), truth


@functools.lru_cache(maxsize=4)
def _reference_trajectories(
    platform: str, n: int, seed: int, dt: float, horizon_s: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`simulate_macro_trajectories`, kept per process: a fine-tune validates before and
    after on the same trajectories, and ``validate --sim hifi`` the shipped and the hi-fi model.
    The 0.01 s hi-fi step is op-bound (60 s of 50 ASV trajectories: ~26 s on 2 cores), and the
    result is deterministic. Callers only read the tensors, and pass every argument
    positionally so that they share one cache key."""
    return simulate_macro_trajectories(platform, n, seed, horizon_s=horizon_s, dt=dt)


# Seed offset of the extra worlds of the floor (the validation's world is seeded seed + 1).
FLOOR_WORLD_SEED_OFFSET = 7000


@functools.lru_cache(maxsize=4)
def _world_ends(
    platform: str, worlds: int, n: int, seed: int, dt: float, horizon_s: float
) -> torch.Tensor:
    """The validation's commands (:func:`macro_trajectories` of ``n``, ``seed``) run in
    ``worlds`` more hi-fi worlds, in one batch (the step is op-bound, so ``worlds`` cost about
    one): final positions ``(worlds, n, P)`` (m). Kept per process like
    :func:`_reference_trajectories`."""
    truth = simulate_macro_trajectories(
        platform,
        n,
        seed,
        horizon_s=horizon_s,
        dt=dt,
        worlds=worlds,
        world_seed=seed + FLOOR_WORLD_SEED_OFFSET,
    )[2]
    pos = list(make_hifi_vehicle(platform).pos_idx)
    return truth[:, -1, pos].reshape(worlds, n, -1)


def worlds_mean_report(
    model: HybridSurrogate, worlds: int, n: int = 50, seed: int = 2000, horizon_s: float = 60.0
) -> dict:
    """The validation's floor at ``horizon_s``: its commands in ``worlds`` (>= 2) more hi-fi
    worlds, and distances (m, RMS over the ``n`` trajectories) from their mean end point.

    ``spread_m``: the worlds around their mean. ``validation_world_m``: the validation's own
    world (seed + 1) from that mean, i.e. what a model exactly at the worlds' mean would score
    (the floor). ``model_m``: ``model`` (as the planner uses it) from the mean: its bias. The
    last two are corrected for the mean's own sampling error (the mean of K worlds is off the
    true mean by spread^2 / (K - 1) in the mean square)."""
    if worlds < 2:
        raise ValueError(f"the floor needs at least 2 worlds, got {worlds}")
    m = copy.deepcopy(model).double().eval()
    platform, pi = m.vehicle.name, list(m.vehicle.pos_idx)
    ends = _world_ends(platform, worlds, n, seed, m.dt, horizon_s)
    acts, forcing, truth = _reference_trajectories(platform, n, seed, m.dt, horizon_s)
    with torch.no_grad():
        pred = m.rollout(truth[:, 0], acts, forcing, use_residual=m.residual_enabled)
    mean = ends.mean(0)  # (n, P)
    spread2 = (ends - mean).pow(2).sum(-1).mean().item()

    def from_mean(end: torch.Tensor) -> float:
        ms = (end - mean).pow(2).sum(-1).mean().item() - spread2 / (worlds - 1)
        return max(ms, 0.0) ** 0.5

    return {
        "worlds": worlds,
        "horizon_s": horizon_s,
        "spread_m": spread2**0.5,
        "validation_world_m": from_mean(truth[:, -1, pi]),
        "model_m": from_mean(pred[:, -1, pi]),
    }


def validate_hifi(model: HybridSurrogate, n: int = 50, seed: int = 2000) -> dict:
    """Position (m) and yaw (rad) RMSE of ``model`` vs the hi-fi simulator at 10/30/60 s, and
    of its physics-only step."""
    m = copy.deepcopy(model).double().eval()
    enabled = m.residual_enabled  # as the planner would use it (the loader may have disabled it)
    acts, forcing, truth = _reference_trajectories(m.vehicle.name, n, seed, m.dt, 60.0)
    x0 = truth[:, 0]
    with torch.no_grad():
        pred = m.rollout(x0, acts, forcing, use_residual=enabled)
        phys = m.rollout(x0, acts, forcing, use_residual=False)
    veh = m.vehicle  # the hi-fi vehicles share its state layout
    return {
        "trajectories": n,
        "seed": seed,
        "family": "macro",
        "step_s": list(STEP_S),
        "rmse": rmse_table(veh, pred, truth, m.dt),
        "physics_only_rmse": rmse_table(veh, phys, truth, m.dt),
    }
