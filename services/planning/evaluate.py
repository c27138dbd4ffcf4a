"""Execute a plan in the fine truth simulator and score it like the paper.

A trial perturbs the start pose, the current and the sensor noise (all from one seed). The
vehicle takes one command per 0.1 s control tick, the planner's tick commands (a tick where a
step ends mixes the two macros by time share, ``engine.tick_commands``), integrated at 0.01 s;
with ``mpc`` the measured state (GPS for the ASV, DVL navigation for the AUV) after each tick
in which a step ended goes to :func:`services.planning.replan.replan`. Metrics: final goal distance
(``SETTLE_S`` after the last step), goal reached (< 1.0 m), collisions (1 Hz samples of the
executed path within the vehicle radius of a true obstacle), path length, energy, planning time.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass, field

import torch

from models.dynamics.environment import Environment as DynEnv
from models.dynamics.integrate import CONTROL_DT, TRUTH_DT, rk4_step
from models.dynamics.macros import macro_set, make_vehicle
from models.dynamics.sensors import sensor_for
from models.surrogate import HybridSurrogate
from services.domain import VEHICLE_RADIUS_M, Mission, Skeleton
from services.planning.engine import SETTLE_S, Batch, tick_commands
from services.planning.replan import replan

GOAL_RADIUS_M = 1.0
HIFI_REFRESH = 10  # truth steps between hi-fi forcing updates (0.1 s)
F64 = torch.float64


@dataclass
class TrialResult:
    d_goal_m: float
    reached: bool
    collisions: int
    path_m: float
    energy_j: float
    replans: list[dict] = field(default_factory=list)
    executed: list[list[float]] = field(default_factory=list)  # 1 Hz positions

    def as_dict(self) -> dict:
        return asdict(self)


def trial_conditions(mission: Mission, seed: int) -> tuple[torch.Tensor, DynEnv, torch.Generator]:
    """Perturbed start pose, perturbed environment and the sensor generator of trial ``seed``."""
    g = torch.Generator().manual_seed(seed)
    pose = torch.tensor(mission.start, dtype=F64)
    pos_n = 3 if mission.platform == "auv" else 2
    pose[:pos_n] += torch.randn(pos_n, generator=g, dtype=F64) * 0.1
    yaw = 5 if mission.platform == "auv" else 2
    pose[yaw] += torch.randn((), generator=g, dtype=F64).item() * 0.02
    env = mission.environment
    cn, ce, cd = env.current_ned
    scale = 1.0 + 0.2 * (torch.rand((), generator=g).item() * 2 - 1)
    rot = math.radians(10.0) * (torch.rand((), generator=g).item() * 2 - 1)
    c, s = math.cos(rot), math.sin(rot)
    cur = (scale * (c * cn - s * ce), scale * (s * cn + c * ce), cd)
    return pose, DynEnv(cur, env.wind_speed, env.wind_from_deg, env.wave_hs, env.wave_tp), g


def collided(mission: Mission, p: list[float]) -> bool:
    r = VEHICLE_RADIUS_M[mission.platform]
    if any(c.distance(p) < r for c in mission.cylinders_true):
        return True
    return any(b.contains(p, margin=r) for b in mission.boxes_true)


def pending_from(durs: list[float], ends: list[float], t: float, dt: float) -> int:
    """Index of the first step not yet finished at ``t`` (s), of steps with durations ``durs``
    ending at ``ends``. A zero-length step due within the last tick counts as pending: nothing of
    it has run, and it is a correction step (a heading / sway / depth pair) that the replan from
    the measured state may lengthen now. Otherwise the replan would skip it and could correct
    only at the next one (ASV: 10 m later; AUV: never, for the final depth error)."""
    done = sum(e <= t + 1e-9 for e in ends)
    while done and durs[done - 1] <= 1e-9 and ends[done - 1] > t - dt + 1e-9:
        done -= 1
    return done


def remaining(ends: list[float], done: int, t: float) -> list[float]:
    """What is left at ``t`` (s) of each step from index ``done`` on, for steps ending at
    ``ends``: step ``done`` may have begun in the last tick; a zero-length step offered late
    (:func:`pending_from`) has 0 left, and the rest of that tick went to the step after it."""
    starts = [0.0, *ends[:-1]]
    return [max(0.0, e - max(s0, t)) for s0, e in zip(starts[done:], ends[done:], strict=True)]


def execute(
    mission: Mission,
    skeleton: Skeleton,
    seed: int,
    model: HybridSurrogate | None = None,
    mpc: bool = False,
    use_guard: bool = True,
    compiled: bool = False,
    sim: str = "analytical",
) -> TrialResult:
    """Run ``skeleton`` in the truth simulator (``sim="analytical"``) or the hi-fi stand-in
    (``"hifi"``: its thrusters, drag, Gauss-Markov current and waves; forcing refreshed every
    0.1 s); one command per control tick; with ``mpc`` replan after every tick in which a step
    ended (a zero-length step due then goes to the replan, :func:`pending_from`)."""
    if sim not in ("analytical", "hifi"):
        raise ValueError(f"unknown simulator {sim!r}; known: analytical, hifi")
    ms = macro_set(mission.platform)
    cmds = ms.commands(F64)
    pose, env, g = trial_conditions(mission, seed)
    forcing = env.forcing(F64)
    world = None
    if sim == "hifi":
        from models.dynamics.hifi import HifiWorld, make_hifi_vehicle

        veh = make_hifi_vehicle(mission.platform).double()
        world = HifiWorld([env], veh.hp, generator=torch.Generator().manual_seed(10_000 + seed))
    else:
        veh = make_vehicle(mission.platform).double()
    x = veh.rest_state(pose[None])[0]
    soc0 = float(x[veh.soc_idx])
    sensor = sensor_for(mission.platform)
    macros, durs = skeleton.macros, list(skeleton.durations)
    positions = [veh.position(x).tolist()]
    t_since_sample, replans = 0.0, []
    samples = [veh.position(x).tolist()]

    def run(cmd: torch.Tensor, seconds: float) -> None:
        nonlocal x, t_since_sample, forcing
        for i in range(round(seconds / TRUTH_DT)):
            if world is not None and i % HIFI_REFRESH == 0:
                depth = x[None, 2] if mission.platform == "auv" else None
                forcing = world.forcing(depth)[0]
                world.step(HIFI_REFRESH * TRUTH_DT)
            x = rk4_step(veh, x, cmd, forcing, TRUTH_DT)
            t_since_sample += TRUTH_DT
            positions.append(veh.position(x).tolist())
            if t_since_sample >= 1.0 - 1e-9:
                t_since_sample = 0.0
                samples.append(positions[-1])

    # One command per control tick, as planned (engine.tick_commands); after every tick in which
    # a step ended, with ``mpc``, the remaining steps are replanned from the measured state.
    base, dt = 0, CONTROL_DT  # base: original index of macros[0]
    hold = cmds[ms.index("stabilize")]

    def ticks(ms_: list[str], ds: list[float]) -> torch.Tensor:
        b = Batch(torch.tensor([[ms.index(m) for m in ms_]]), torch.tensor([ds], dtype=F64))
        return tick_commands(cmds, hold, b, math.ceil(sum(ds) / dt) + 1, dt)[0]

    seq, tick, ends = ticks(macros, durs), 0, list(itertools.accumulate(durs))
    while tick * dt < ends[-1] - 1e-9:
        run(seq[tick], dt)
        tick += 1
        t = tick * dt
        done = pending_from(durs, ends, t, dt)
        if not (mpc and model is not None and 0 < done < len(macros)):
            continue
        rest = remaining(ends, done, t)
        measured = sensor.measure(x, generator=g).to(torch.float32)
        t0 = time.perf_counter()
        dec = replan(model, mission, macros[done:], rest, measured, use_guard=use_guard,
                     compiled=compiled)  # fmt: skip
        rec = dec.as_dict()
        rec["step"], rec["latency_s"] = base + done - 1, time.perf_counter() - t0
        replans.append(rec)
        base += done
        macros, durs = macros[done:], list(dec.durations)
        seq, tick, ends = ticks(macros, durs), 0, list(itertools.accumulate(durs))
    # the rest of the last tick and the settle hold, to exactly SETTLE_S after the plan's end
    run(hold, ends[-1] + SETTLE_S - tick * dt)
    final = veh.position(x).tolist()
    d_goal = math.dist(final, mission.goal)
    path = sum(math.dist(a, b) for a, b in zip(positions[:-1], positions[1:], strict=True))
    energy = (soc0 - float(x[veh.soc_idx])) * veh.params.battery.capacity_j
    coll = sum(collided(mission, p) for p in samples)
    return TrialResult(d_goal, d_goal < GOAL_RADIUS_M, coll, path, energy, replans, samples)
