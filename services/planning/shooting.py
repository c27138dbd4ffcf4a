"""Route skeletons timed by shooting through the world model.

The geometric candidates time each leg from the analytical truth's response in calm water
(:func:`models.dynamics.macros.nominal_duration`). In a mission's current and wind the
planning model's hull goes elsewhere, and phase 1's uniform scales cannot mend an error that
differs leg by leg: phases 2-3 then set off metres from the goal and keep a stretched plan,
and what the trial disturbances do to an open-loop plan grows with its length
(docs/decisions/0003).

Shooting times the same routes through the model, one leg at a time: from the state the model
predicts at the leg's start it tries turn angles around the bearing to the leg's end (crabbing
into a cross current is a turn past the bearing), then finer ones around the best
(:data:`SHOOT_PASSES`), each followed by ``move_forward``, and keeps the angle and forward time
whose predicted track passes closest to the waypoint; the next leg starts from that predicted
state. One batched rollout per pass and leg serves every route and angle. The skeletons keep
the geometric layout (segments, correction pairs, the last approach;
:func:`geometric.leg_steps`), and the optimizer starts from these durations.

The AUV's routes start with the depth change (:func:`shoot_depth`), and its candidates keep the
nominal-duration skeletons beside the shot ones: on some missions phases 2-3 find a better plan
of the same routes from the nominal durations than from the shot ones.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from models.dynamics.macros import macro_set, nominal_duration
from services.domain import Mission, Skeleton, Step
from services.planning.engine import Batch, PlanEvaluator
from services.planning.geometric import (
    depth_step,
    final_fix,
    geometric_candidates,
    leg_steps,
    routes,
    wrap,
)

# Turn angles tried per leg, coarse to fine: SHOOT_PASSES of (half-span rad, count) around the
# bearing to the waypoint, then around the best angle of the pass before. 0.1 rad apart, then
# 0.01 (0.2 m across a 20 m leg; the optimizer refines from there). A 0.1 m/s cross current on
# a 0.56 m/s hull needs a 0.18 rad crab; the first span leaves room for wind too. Two passes of
# 13 and 11 cost a quarter of one pass of 49 at 0.025 rad, the second one on a shorter hold.
SHOOT_PASSES = ((0.6, 13), (0.05, 11))
# The first pass holds move_forward for the leg's length at this speed plus SHOOT_PAD_S: long
# enough for a Blueboat slowed to less than half its calm 0.56 m/s (asv-hifi) by a head current
# and wind, and for a BlueROV2 (calm 0.49 m/s, macros.steady_rates) in a 0.1 m/s head current
# (the benchmark's currents are 0.05-0.11 m/s). A later pass holds SHOOT_PAD_S past the time the
# pass before found.
SHOOT_SLOW_MPS = {"asv": 0.25, "auv": 0.35}
SHOOT_PAD_S = 5.0
# The AUV's depth step is tried at these multiples of its nominal duration (from rest, calm
# water), 0.05 apart: 0.1 m on a 6 m change.
DEPTH_SCALES = tuple(0.5 + 0.05 * i for i in range(21))


def shot_candidates(ev: PlanEvaluator, mission: Mission) -> list[Skeleton]:
    """The mission's geometric turn-forward routes as skeletons timed by shooting through
    ``ev``'s model from ``ev.x0`` in ``ev.forcing`` (module docstring); always at least one.
    AUV: the depth step first (:func:`shoot_depth`), the legs from the state it ends in, then
    every geometric skeleton (turn-forward and holonomic) at its nominal durations."""
    platform = mission.platform
    rts = routes(mission) or [[tuple(mission.start[:2]), tuple(mission.goal[:2])]]
    head, x0 = shoot_depth(ev) if platform == "auv" else ([], ev.x0)
    out = []
    for rt, legs in zip(rts, shoot_routes(ev, rts, x0), strict=True):
        steps = list(head)
        for k, (turn, turn_s, forward_s) in enumerate(legs):
            dist = math.dist(rt[k], rt[k + 1])
            steps += leg_steps(
                platform, Step(macro=turn, duration=turn_s), forward_s, dist, k == len(legs) - 1
            )
        out.append(Skeleton(steps=steps + final_fix(platform), source="shot"))
    if platform == "auv":
        out += geometric_candidates(mission)
    return out


def shoot_depth(ev: PlanEvaluator) -> tuple[list[Step], Tensor]:
    """The AUV's depth change to the goal's depth, timed through ``ev``'s model: the geometric
    candidates' depth step (:func:`geometric.depth_step`; none for a change under 0.2 m) at
    :data:`DEPTH_SCALES` x its nominal duration from ``ev.x0``, each followed by the
    evaluator's hold (``stabilize``, ``settle_s``), and the one that settles closest to the
    goal depth. Returns the step and the state ``(S,)`` where it ends, the legs' start."""
    nominal = depth_step(ev.mission)
    if not nominal:
        return [], ev.x0
    macro = nominal[0].macro
    z_idx = ev.model.vehicle.pos_idx[2]
    durs = nominal[0].duration * torch.tensor(DEPTH_SCALES, dtype=ev.dtype)
    idx = torch.full((len(DEPTH_SCALES), 1), macro_set("auv").index(macro))
    with torch.no_grad():
        traj, _ = ev.rollout(Batch(idx, durs[:, None]), x0=ev.x0.expand(len(durs), -1))
    j = int((traj[:, -1, z_idx] - ev.goal[2]).abs().argmin())
    end = min(round(float(durs[j]) / ev.dt), traj.shape[1] - 1)
    return [Step(macro=macro, duration=float(durs[j]))], traj[j, end].clone()


def shoot_routes(
    ev: PlanEvaluator, rts: list[list[tuple[float, float]]], x0: Tensor | None = None
) -> list[list[tuple[str, float, float]]]:
    """Per route (waypoints, m, start first), per leg: ``(turn macro, turn s, forward s)``
    from shooting through ``ev``'s model from ``x0`` ``(S,)`` (default ``ev.x0``; module
    docstring). Each pass of :data:`SHOOT_PASSES` over leg ``k`` of every route that has one
    is one batched rollout, each route's candidates from the state its leg ``k - 1`` ended in."""
    veh = ev.model.vehicle
    states = [ev.x0 if x0 is None else x0] * len(rts)
    legs: list[list[tuple[str, float, float]]] = [[] for _ in rts]
    for k in range(max(len(rt) for rt in rts) - 1):
        active = [r for r, rt in enumerate(rts) if len(rt) > k + 1]
        targets = [rts[r][k + 1] for r in active]
        centre, hold = [], []
        for r, q in zip(active, targets, strict=True):
            p = veh.position(states[r])[:2].tolist()
            bearing = math.atan2(q[1] - p[1], q[0] - p[0])
            centre.append(wrap(bearing - float(states[r][veh.yaw_idx])))
            hold.append(math.dist(p, q) / SHOOT_SLOW_MPS[ev.mission.platform] + SHOOT_PAD_S)
        for span, n in SHOOT_PASSES:
            best = _shoot_pass(ev, [states[r] for r in active], targets, centre, hold, span, n)
            centre = [b[0] for b in best]
            hold = [b[2] + SHOOT_PAD_S for b in best]
        for r, (angle, turn_s, forward_s, x) in zip(active, best, strict=True):
            legs[r].append(("turn_right" if angle > 0 else "turn_left", turn_s, forward_s))
            states[r] = x
    return legs


def _shoot_pass(
    ev: PlanEvaluator,
    starts: list[Tensor],
    targets: list[tuple[float, float]],
    centre: list[float],
    hold: list[float],
    span: float,
    n: int,
) -> list[tuple[float, float, float, Tensor]]:
    """One pass over one leg of several routes: ``n`` turn angles ``centre +- span`` (rad, +
    to starboard) per route, each then ``hold`` s of move_forward, from ``starts`` ``(S,)``
    toward ``targets``. Per route, the candidate passing closest: ``(angle rad, turn s,
    forward s to the closest approach, the state there (S,))``."""
    platform = ev.mission.platform
    names = macro_set(platform).names
    left, right, forward = (names.index(m) for m in ("turn_left", "turn_right", "move_forward"))
    offsets = torch.linspace(-span, span, n, dtype=torch.float64)
    ang = torch.cat([c + offsets for c in centre])  # (B,), B = routes x n
    turn_s = torch.tensor(
        [nominal_duration(platform, "turn_right", abs(a)) for a in ang.tolist()], dtype=ev.dtype
    )
    turn = torch.where(ang > 0, right, left)
    idx = torch.stack((turn, torch.full_like(turn, forward)), 1)
    durs = torch.stack((turn_s, torch.tensor(hold, dtype=ev.dtype).repeat_interleave(n)), 1)
    x0 = torch.stack(starts).repeat_interleave(n, 0)
    with torch.no_grad():
        traj, _ = ev.rollout(Batch(idx, durs), x0=x0)  # (B, T + 1, S)
    goal = torch.tensor(targets, dtype=traj.dtype).repeat_interleave(n, 0)
    tick, miss = closest_approach(ev.model.vehicle.position(traj)[..., :2], goal, turn_s / ev.dt)
    out = []
    for i in range(len(starts)):
        j = i * n + int(miss[i * n : (i + 1) * n].argmin())
        t_end = int(tick[j])
        state = traj[j, t_end].clone()  # a copy, not a view that keeps the batch alive
        out.append(
            (float(ang[j]), float(turn_s[j]), max(0.0, t_end * ev.dt - float(turn_s[j])), state)
        )
    return out


def closest_approach(pos: Tensor, target: Tensor, after: Tensor) -> tuple[Tensor, Tensor]:
    """Where predicted tracks pass closest to their targets: ``pos`` ``(B, T + 1, 2)`` m,
    ``target`` ``(B, 2)`` m, only ticks ``>= after`` ``(B,)`` (fractional ticks: the turn's
    end). Returns the tick ``(B,)`` (long) and the distance there ``(B,)`` m."""
    d = (pos - target[:, None, :]).norm(dim=-1)  # (B, T + 1)
    ticks = torch.arange(d.shape[1], dtype=after.dtype)
    d = torch.where(ticks[None] >= after[:, None], d, torch.full_like(d, torch.inf))
    miss, tick = d.min(1)
    return tick, miss
