"""Geometric candidate skeletons (the paper's ``geometric_candidates(M)``).

Collision-free horizontal routes around the boxes come from ``services.routes``. Each becomes
macros with nominal durations from each macro's response from rest (distance over nominal
speed, with the start-up transient of thruster lag and inertia included;
``macros.nominal_duration``):

- ASV: turn-forward per leg (no sway: the Blueboat cannot strafe), with a mid-leg heading
  correction pair of zero nominal length, and a zero-length last approach (turn pair, forward).
- AUV: (a) change depth first, then turn-forward legs; (b) hold heading and translate with
  forward/backward plus sway per leg, depth change first.
"""

from __future__ import annotations

import math
from itertools import pairwise

from models.dynamics.macros import nominal_duration
from services.domain import Mission, Skeleton, Step
from services.routes import routes

# A leg longer than 4 m is split into segments of at most this length, with a correction pair
# between segments. grad_mpc replans when a step ends, so a segment is also the longest stretch
# flown without feedback: with one mid-leg pair, ASV straight_line flew its last 23 s open loop
# and ended 0.9-1.85 m out (bench, seeds 0-2). The AUV keeps one pair per leg (it reaches every
# goal with it, and each of its pairs is four more steps to optimize).
SEGMENT_M = {"asv": 10.0, "auv": math.inf}
# The route's last leg ends with a segment of at most this length after its own correction
# pair: the last replan before the goal then has only a short stretch left to predict. With
# plain 10 m segments the hi-fi Blueboat flew its last 12 m (16 s) of avoid_tower open loop,
# weathervaned 2-3 m off it, and the final zero-length turn pair could not take that out at
# the goal (grad_mpc, seeds 0-2: 3.09 / 2.85 / 2.21 m).
APPROACH_M = {"asv": 4.0, "auv": math.inf}
MIN_TURN_RAD = math.radians(2.0)
# The zero-length heading correction pair the skeletons carry (the replan lengthens it; its
# approach moves look for it before the last forward step).
HEADING_PAIR = ("turn_left", "turn_right")


def wrap(a: float) -> float:
    """The angle ``a`` (rad) wrapped into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def _step(platform: str, macro: str, amount: float) -> Step:
    return Step(macro=macro, duration=nominal_duration(platform, macro, amount))


def _turn_forward(platform: str, route, psi0: float, corrections: bool = False) -> list[Step]:
    """Turn-forward per leg, with nominal durations (:func:`leg_steps` lays each leg out)."""
    steps: list[Step] = []
    psi = psi0
    legs = list(pairwise(route))
    for k, (p, q) in enumerate(legs):
        heading = math.atan2(q[1] - p[1], q[0] - p[0])
        dpsi = wrap(heading - psi)
        turn = None
        if abs(dpsi) > MIN_TURN_RAD:
            turn = _step(platform, "turn_right" if dpsi > 0 else "turn_left", abs(dpsi))
        dist = math.dist(p, q)
        forward_s = nominal_duration(platform, "move_forward", dist)  # s, from rest once
        steps += leg_steps(platform, turn, forward_s, dist, k == len(legs) - 1, corrections)
        psi = heading
    return steps


def leg_steps(
    platform: str,
    turn: Step | None,
    forward_s: float,
    dist: float,
    last: bool,
    corrections: bool = True,
) -> list[Step]:
    """One route leg of ``dist`` m as steps: the ``turn`` (if any), then ``forward_s`` s of
    ``move_forward``. With ``corrections`` a leg over 4 m is split into equal segments (two, or
    more of at most :data:`SEGMENT_M`; the route's ``last`` leg ends with one of
    :data:`APPROACH_M`, its time split by length) around zero-length turn_left / turn_right
    pairs the optimizer may lengthen: the Blueboat's Munk moment turns it in a beam wind
    (blueboat.py), and only a heading correction can take that out. The AUV also gets a
    zero-length sway_left / sway_right pair there: a cross current pushes it off the leg (2.5 m
    over 20 m in the 0.07 m/s ``straight_line`` current without one)."""
    steps = [turn] if turn is not None else []
    if not (corrections and dist > 4.0):
        return [*steps, Step(macro="move_forward", duration=forward_s)]
    fix = list(HEADING_PAIR)
    if platform == "auv":
        fix += ["sway_left", "sway_right"]
    n = max(2, math.ceil(dist / SEGMENT_M[platform]))
    segs = [forward_s / n] * n  # s
    approach_m = APPROACH_M[platform]
    if last and dist / n > approach_m:  # the approach: a short last segment
        n = max(1, math.ceil((dist - approach_m) / SEGMENT_M[platform]))
        approach = forward_s * approach_m / dist
        segs = [(forward_s - approach) / n] * n + [approach]
    for i, seg in enumerate(segs):
        if i:
            steps += [Step(macro=f, duration=0.0) for f in fix]
        steps.append(Step(macro="move_forward", duration=seg))
    return steps


def depth_step(m: Mission) -> list[Step]:
    """The AUV's depth change from start to goal at its nominal duration; none under 0.2 m."""
    dz = m.goal[2] - m.start[2]
    if abs(dz) < 0.2:
        return []
    return [_step("auv", "descend" if dz > 0 else "ascend", abs(dz))]


def _translate(route, psi: float) -> list[Step]:
    """AUV at fixed heading: each leg as surge then sway in the body frame."""
    steps: list[Step] = []
    c, s = math.cos(psi), math.sin(psi)
    for p, q in pairwise(route):
        dx, dy = q[0] - p[0], q[1] - p[1]
        fwd, side = c * dx + s * dy, -s * dx + c * dy
        if abs(fwd) > 0.05:
            steps.append(_step("auv", "move_forward" if fwd > 0 else "move_backward", abs(fwd)))
        if abs(side) > 0.05:
            steps.append(_step("auv", "sway_right" if side > 0 else "sway_left", abs(side)))
    return steps


def final_fix(platform: str) -> list[Step]:
    """Zero-length steps after the last leg, which the replan after it (from the measured
    state) can lengthen. AUV: a depth and sway pair. Nothing else in a skeleton changes depth
    after the first step: in the hi-fi simulator the AUV ended 0.55-1.36 m too shallow on every
    grad_mpc trial, that being most of its goal error (bench, 3 trials x 5 missions). ASV: a
    turn pair and a forward step, a last approach leg. Without it nothing follows the last
    forward leg: in the hi-fi diagonal_survey the boat weathervaned on a 25.6 s last leg and
    every grad_mpc trial ended 3.6-5.1 m short of the goal (bench, N = 10)."""
    fix = ("descend", "ascend", "sway_left", "sway_right")
    if platform == "asv":
        fix = (*HEADING_PAIR, "move_forward")
    return [Step(macro=f, duration=0.0) for f in fix]


def _merge(steps: list[Step]) -> list[Step]:
    """Join consecutive steps of the same macro."""
    out: list[Step] = []
    for st in steps:
        if out and out[-1].macro == st.macro:
            out[-1] = Step(macro=st.macro, duration=out[-1].duration + st.duration)
        else:
            out.append(st)
    return out


def geometric_candidates(m: Mission) -> list[Skeleton]:
    """Skeletons with nominal durations for mission ``m`` (always at least one)."""
    rts = routes(m) or [[(m.start[0], m.start[1]), (m.goal[0], m.goal[1])]]
    out: list[Skeleton] = []
    if m.platform == "asv":
        for rt in rts:
            steps = _turn_forward("asv", rt, m.start[2], corrections=True)
            out.append(Skeleton(steps=steps + final_fix("asv"), source="geometric"))
        return out
    psi0 = m.start[5]
    depth = depth_step(m)
    for rt in rts:
        steps = depth + _turn_forward("auv", rt, psi0, corrections=True)
        out.append(Skeleton(steps=steps + final_fix("auv"), source="geometric"))
        trans = _merge(_translate(rt, psi0))
        if trans:
            out.append(
                Skeleton(steps=depth + trans + final_fix("auv"), source="geometric_holonomic")
            )
    return out
