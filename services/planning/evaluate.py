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
from typing import TYPE_CHECKING

import torch

from models.dynamics.environment import Environment as DynEnv
from models.dynamics.integrate import CONTROL_DT, TRUTH_DT, rk4_step
from models.dynamics.macros import macro_set, make_vehicle
from models.dynamics.sensors import sensor_for
from models.surrogate import HybridSurrogate
from services.domain import VEHICLE_RADIUS_M, Mission, Skeleton
from services.planning.adaptation import CurrentFit, adapted, update
from services.planning.engine import SETTLE_S, Batch, tick_commands
from services.planning.replan import replan
from services.planning.state_estimate import from_sensor

if TYPE_CHECKING:
    from models.sim.hifi import HifiParams

GOAL_RADIUS_M = 1.0
MIN_STEP_LEFT_S = 0.5  # no replan inside a step with less than this left of it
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
    end: list[float] = field(default_factory=list)  # final position (m), the one d_goal_m is of

    def as_dict(self) -> dict:
        return asdict(self)


# What a trial perturbs (``trial_conditions``); the bench's ``--disturbances`` picks a subset,
# to measure what each costs a plan (lab notebook 2026-12-24, "Benchmark").
DISTURBANCES = ("start", "current")
# Start pose error: 0.1 m per position axis, 0.02 rad (1.1 deg) of heading, the order of a
# vessel's position and compass error when it sets off (assumed, like the sensor values).
START_POS_SIGMA_M, START_YAW_SIGMA_RAD = 0.1, 0.02
# Current forecast error: speed within +-20 %, direction within +-10 deg (uniform; assumed).
CURRENT_SCALE, CURRENT_ROT_DEG = 0.2, 10.0


def check_disturbances(names: tuple[str, ...]) -> tuple[str, ...]:
    """``names`` if each is one of :data:`DISTURBANCES`; otherwise ``ValueError`` naming them."""
    unknown = sorted(set(names) - set(DISTURBANCES))
    if unknown:
        raise ValueError(f"unknown disturbance(s) {unknown}; known: {', '.join(DISTURBANCES)}")
    return names


def trial_conditions(
    mission: Mission, seed: int, disturbances: tuple[str, ...] = DISTURBANCES
) -> tuple[torch.Tensor, DynEnv, torch.Generator]:
    """Perturbed start pose, perturbed environment and the sensor generator of trial ``seed``.

    ``disturbances`` (a subset of :data:`DISTURBANCES`) says which perturbations apply; the
    others stay nominal. Every draw is made either way, so the sensor noise that follows from
    the generator is the same whatever the subset."""
    check_disturbances(disturbances)
    g = torch.Generator().manual_seed(seed)
    pose = torch.tensor(mission.start, dtype=F64)  # the leading entries of the state
    veh = make_vehicle(mission.platform)
    pos_n = len(veh.pos_idx)
    d_pos = torch.randn(pos_n, generator=g, dtype=F64) * START_POS_SIGMA_M
    d_yaw = torch.randn((), generator=g, dtype=F64).item() * START_YAW_SIGMA_RAD
    if "start" in disturbances:
        pose[:pos_n] += d_pos
        pose[veh.yaw_idx] += d_yaw
    scale = 1.0 + CURRENT_SCALE * (torch.rand((), generator=g).item() * 2 - 1)
    rot = math.radians(CURRENT_ROT_DEG) * (torch.rand((), generator=g).item() * 2 - 1)
    if "current" not in disturbances:
        scale, rot = 1.0, 0.0
    return pose, mission.environment.dynamics().with_current_error(scale, rot), g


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


@dataclass
class _Run:
    """One trial's bookkeeping while :func:`execute_trials` runs the batch in lockstep."""

    sensor_g: torch.Generator
    world: object | None  # its HifiWorld (own seeded generator), or None
    macros: list[str]
    durs: list[float]
    seq: torch.Tensor  # (T, A) tick commands of the current plan
    ends: list[float]  # step end times (s) from the current plan's start
    tick: int = 0  # ticks run of the current plan
    base: int = 0  # original index of macros[0]
    settle: int | None = None  # truth steps of the final hold still to run; None while planned
    replans: list[dict] = field(default_factory=list)
    samples: list[list[float]] = field(default_factory=list)
    since_sample: int = 0  # truth steps since the last 1 Hz sample
    sent: list[torch.Tensor] = field(default_factory=list)  # every tick command so far
    fit: CurrentFit = field(default_factory=CurrentFit.prior)  # the current met (adaptation)
    reported: int = 0  # len(sent) at the last report
    x_report: torch.Tensor | None = None  # the state replanned from then (None: the start's)

    def settle_if_over(self) -> None:
        """Once the plan is over, start the settle hold: exactly SETTLE_S after its end."""
        if self.settle is None and self.tick * CONTROL_DT >= self.ends[-1] - 1e-9:
            self.settle = round((self.ends[-1] + SETTLE_S - self.tick * CONTROL_DT) / TRUTH_DT)


def execute(
    mission: Mission,
    skeleton: Skeleton,
    seed: int,
    model: HybridSurrogate | None = None,
    mpc: bool = False,
    use_guard: bool = True,
    compiled: bool = False,
    sim: str = "analytical",
    disturbances: tuple[str, ...] = DISTURBANCES,
    replan_search: str = "local",
    telemetry: str = "state",
    **kw,
) -> TrialResult:
    """One trial of :func:`execute_trials` (``kw``: its keyword-only options)."""
    return execute_trials(
        mission,
        skeleton,
        [seed],
        model,
        mpc,
        use_guard,
        compiled,
        sim,
        disturbances,
        replan_search,
        telemetry,
        **kw,
    )[0]


def execute_trials(
    mission: Mission,
    skeleton: Skeleton,
    seeds: list[int],
    model: HybridSurrogate | None = None,
    mpc: bool = False,
    use_guard: bool = True,
    compiled: bool = False,
    sim: str = "analytical",
    disturbances: tuple[str, ...] = DISTURBANCES,
    replan_search: str = "local",
    telemetry: str = "state",
    *,
    report_s: float = 0.0,
    hull: HifiParams | None = None,
) -> list[TrialResult]:
    """Run ``skeleton`` once per seed in the truth simulator (``sim="analytical"``) or the hi-fi
    stand-in (``"hifi"``: its thrusters, drag, Gauss-Markov current and waves; forcing refreshed
    every 0.1 s); one command per control tick; with ``mpc`` replan after every tick in which a
    step ended (a zero-length step due then goes to the replan, :func:`pending_from`).
    ``disturbances``: which of the trial's perturbations apply (:func:`trial_conditions`);
    ``replan_search``: the replan's search (``replan.REPLAN_SEARCHES``); ``telemetry``:
    ``state`` replans from the sensor's full state, ``measured`` from what a vessel measures
    only, the rest estimated from the ticks sent (``state_estimate.from_sensor``); ``report_s`` > 0
    also replans that often inside a step (its rest re-timed, as a vessel reporting during a
    step gets); ``hull``: the hi-fi vehicle's parameters (``models.sim.hulls``), default its own.

    The trials advance in lockstep: each truth step is one batched RK4 step ``(N, S)`` across
    every trial still running (a finished trial's state is held), so N trials cost about what
    one does. Each trial keeps its own conditions, sensor and hi-fi generators, so a trial's
    result does not depend on which others run beside it (a test checks it). Replans are per
    trial, each one batched optimization."""
    if sim not in ("analytical", "hifi"):
        raise ValueError(f"unknown simulator {sim!r}; known: analytical, hifi")
    if telemetry not in ("state", "measured"):
        raise ValueError(f"unknown telemetry {telemetry!r}; known: state, measured")
    if not seeds:
        return []
    ms = macro_set(mission.platform)
    cmds = ms.commands(F64)
    hold = cmds[ms.index("stabilize")]
    dt, per_tick = CONTROL_DT, round(CONTROL_DT / TRUTH_DT)
    report_ticks = round(report_s / dt) if report_s > 0 else 0
    if sim == "hifi":
        from models.sim.hifi import HifiWorld, make_hifi_vehicle

        veh = make_hifi_vehicle(mission.platform, hull).double()
    else:
        veh = make_vehicle(mission.platform).double()
    sensor = sensor_for(mission.platform)
    x_start = None  # the plan's start state, where the first interval of the current fit starts
    if model is not None:  # planner.start_state's, not imported: planner -> robust -> evaluate
        pose = torch.tensor([mission.start], dtype=model.feat_mean.dtype)
        x_start = model.vehicle.rest_state(pose)[0]

    def ticks(ms_: list[str], ds: list[float]) -> torch.Tensor:
        b = Batch(torch.tensor([[ms.index(m) for m in ms_]]), torch.tensor([ds], dtype=F64))
        return tick_commands(cmds, hold, b, math.ceil(sum(ds) / dt) + 1, dt)[0]

    runs, poses, forcings = [], [], []
    seq0, ends0 = (
        ticks(skeleton.macros, list(skeleton.durations)),
        list(itertools.accumulate(skeleton.durations)),
    )
    for seed in seeds:
        pose, env, g = trial_conditions(mission, seed, disturbances)
        world = None
        if sim == "hifi":
            world = HifiWorld([env], veh.hp, generator=torch.Generator().manual_seed(10_000 + seed))
        runs.append(
            _Run(g, world, list(skeleton.macros), list(skeleton.durations), seq0, list(ends0))
        )
        poses.append(pose)
        forcings.append(env.forcing(F64))
    x = veh.rest_state(torch.stack(poses))  # (N, S)
    # (N, FORCING_DIM); hi-fi: (N, HIFI_FORCING_DIM), refreshed at the start of every tick
    forcing = (
        torch.stack(forcings) if sim != "hifi" else torch.cat([r.world.forcing(None) for r in runs])
    )
    soc0 = x[:, veh.soc_idx].clone()
    pos = veh.position(x)
    path = torch.zeros(len(runs), dtype=F64)
    for j, r in enumerate(runs):
        r.samples.append(pos[j].tolist())

    def after_tick(j: int, r: _Run) -> None:
        """Replan (``mpc``) if a step ended in the tick just run; then settle if it is over."""
        r.tick += 1
        t = r.tick * dt
        done = pending_from(r.durs, r.ends, t, dt)
        step_end = 0 < done < len(r.macros)
        mid = (
            report_ticks > 0
            and done < len(r.macros)
            and r.tick >= report_ticks
            and r.ends[done] - t > MIN_STEP_LEFT_S
        )
        if mpc and model is not None and (step_end or mid):
            rest = remaining(r.ends, done, t)
            measured = sensor.measure(x[j], generator=r.sensor_g)
            if telemetry == "measured":
                measured = from_sensor(mission, measured, torch.stack(r.sent))
            measured = measured.to(torch.float32)
            t0 = time.perf_counter()
            # the current met since the last report, as the service fits it
            x_prev = x_start if r.x_report is None else r.x_report
            sent = torch.stack(r.sent[r.reported :])
            r.fit = update(r.fit, model, mission, x_prev, sent, measured, compiled=compiled)
            r.x_report, r.reported = measured, len(r.sent)
            dec = replan(
                model,
                adapted(mission, r.fit),
                r.macros[done:],
                rest,
                measured,
                use_guard=use_guard,
                compiled=compiled,
                search=replan_search,
            )
            rec = dec.as_dict()
            rec["step"], rec["latency_s"] = r.base + done - 1, time.perf_counter() - t0
            rec["mid_step"] = not step_end
            r.replans.append(rec)
            r.base += done
            r.macros, r.durs = r.macros[done:], list(dec.durations)
            r.seq, r.tick, r.ends = ticks(r.macros, r.durs), 0, list(itertools.accumulate(r.durs))
        r.settle_if_over()

    for r in runs:  # a plan with no ticks at all (every duration zero) settles at once
        r.settle_if_over()
    sample_every = round(1.0 / TRUTH_DT)
    while True:
        # this tick: each trial's command and truth steps (a settle hold may end mid-tick)
        n = [per_tick if r.settle is None else min(per_tick, r.settle) for r in runs]
        if not any(n):
            break
        cmd = torch.stack([r.seq[r.tick] if r.settle is None else hold for r in runs])
        for j, r in enumerate(runs):
            if r.settle is None:
                r.sent.append(cmd[j])
        if sim == "hifi":
            for j, r in enumerate(runs):
                if n[j]:
                    depth = x[j : j + 1, 2] if mission.platform == "auv" else None
                    forcing[j] = r.world.forcing(depth)[0]
                    r.world.step(per_tick * TRUTH_DT)
        all_live = min(n)  # steps every trial runs this tick
        for i in range(max(n)):
            x_next = rk4_step(veh, x, cmd, forcing, TRUTH_DT)
            if i < all_live:
                x = x_next
            else:  # hold the trials whose settle hold has ended
                x = torch.where(torch.tensor([k > i for k in n])[:, None], x_next, x)
            p = veh.position(x)
            path += (p - pos).norm(dim=-1)  # zero for a held trial
            pos = p
            for j, r in enumerate(runs):
                if n[j] > i:
                    r.since_sample += 1
                    if r.since_sample == sample_every:
                        r.since_sample = 0
                        r.samples.append(pos[j].tolist())
        for j, r in enumerate(runs):
            if r.settle is not None:
                r.settle -= n[j]
            else:
                after_tick(j, r)
    out = []
    energy = (soc0 - x[:, veh.soc_idx]) * veh.params.battery.capacity_j
    for j, r in enumerate(runs):
        final = pos[j].tolist()
        d_goal = math.dist(final, mission.goal)
        coll = sum(collided(mission, s) for s in r.samples)
        out.append(
            TrialResult(
                d_goal,
                d_goal < GOAL_RADIUS_M,
                coll,
                float(path[j]),
                float(energy[j]),
                r.replans,
                r.samples,
                final,
            )
        )
    return out
