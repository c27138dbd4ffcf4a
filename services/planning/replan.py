"""MPC-style replanning with the trust-region guard: state in, decision out.

After each executed step the vessel's measured state comes back; the remaining steps of the same
skeleton are re-optimized from it, warm-started from the previous remaining durations, with no
LLM call. The guard rejects a replan whose remaining total duration collapses below
``0.5 x`` the warm start (``0.7 x`` when the significant wave height exceeds 1.0 m), keeping the
previous remaining plan: the surrogate queried from a drifted, off-distribution state tends to
mis-predict an early goal reach.

The search is built for a synchronous HTTP answer: ``ReplanParams.rounds`` (2) rounds, each ONE
rollout of every candidate -- the warm durations, every step changed by each phase-2 delta
(+-2, 1, 0.5, 0.2, 0.05 s), the remaining plan rescaled by 0.8, 0.9 and 1.1x, and the last
forward step moved together with each heading step before it (:func:`approach_moves`) -- moving
to the best; when the warm start stays best, the second round (the same candidates) is skipped.
The candidates share their ticks up to the changed step's end with the warm start, simulated once.
That is a warm-started coordinate search with all step sizes tried at once: two sequential
passes instead of the ~15 of phase 2 + phase 3 (on this CPU ~0.2 s per pass for a 10 s horizon,
eager).

``search="full"`` instead re-optimizes the remaining steps the way the paper's replanner does:
phases 1-3 of :func:`services.planning.optimizer.optimize` from the measured state, with the warm
start as the nominal plan (scales 0.5-5.0x, then coordinate descent and Adam). That is the
search the guard was designed against: it can take the remaining total anywhere below the step
ceilings, where the two bounded rounds cannot take it below 0.5x unless under 8 s are left. It
takes seconds, not tens of milliseconds, so only ``wmplan bench --replan full`` uses it (the
guard ablation), not the synchronous endpoint.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import Tensor

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.engine import Batch, PlanEvaluator, evaluate_many
from services.planning.geometric import HEADING_PAIR
from services.planning.optimizer import bound, ceilings, optimize, single_step_moves


@dataclass(frozen=True)
class ReplanParams:
    """The replan's tunables; the defaults are what the service runs."""

    guard_ratio: float = 0.5  # a remaining total below this x the warm start is a collapse
    guard_ratio_rough: float = 0.7  # ... above ``rough_hs_m`` of significant wave height
    rough_hs_m: float = 1.0
    rounds: int = 2  # batched rounds of the local search
    # Whole-plan rescales. 0.7, 1.2 and 1.3 never won over 93 replans of three missions, and
    # the 1.3x candidate alone set the horizon of every pass.
    scales: tuple[float, ...] = (0.8, 0.9, 1.1)
    # Joint moves of the last forward step and the heading steps just before it (the ASV's
    # final turn pair): a boat that ends a leg beside the goal needs a turn AND a forward run,
    # and either alone scores worse than the warm start, so the one-step moves never find it.
    # Every combination of these +- deltas (s) is one more candidate; they differ from the warm
    # start only near the end of the plan, so the shared-prefix rollout simulates just the tails.
    approach_turn_deltas: tuple[float, ...] = (4.0, 2.0, 1.0, 0.5)
    approach_forward_deltas: tuple[float, ...] = (4.0, 2.0, 1.0, 0.5)


DEFAULT = ReplanParams()
REPLAN_SEARCHES = ("local", "full")
Terms = dict[str, float]  # a plan's predicted "J" and "d_goal" (m)


def guard_threshold(wave_hs: float, params: ReplanParams | None = None) -> float:
    """Collapse threshold as a fraction of the warm-start remaining total."""
    p = DEFAULT if params is None else params
    return p.guard_ratio_rough if wave_hs > p.rough_hs_m else p.guard_ratio


@dataclass
class ReplanDecision:
    accepted: bool
    reason: str
    threshold: float
    collapsed: bool  # the proposal fell below threshold x the warm start (guard on or off)
    warm_total_s: float
    new_total_s: float
    durations: list[float]  # the remaining durations to execute (new if accepted, else warm)
    proposed: list[float]
    predicted_d_goal_m: float
    J: float

    def as_dict(self) -> dict:
        return asdict(self)


def guard(
    warm_total: float, new_total: float, wave_hs: float, params: ReplanParams | None = None
) -> tuple[bool, str, float]:
    """The trust-region test alone: (accepted, reason, threshold ratio)."""
    thr = guard_threshold(wave_hs, params)
    if new_total < thr * warm_total:
        return (
            False,
            (
                f"remaining duration collapsed to {new_total:.2f} s, below "
                f"{thr:.1f} x the warm start {warm_total:.2f} s"
            ),
            thr,
        )
    return True, f"remaining duration {new_total:.2f} s within the trust region", thr


@dataclass(frozen=True)
class ReplanProblem:
    """One vessel's replan: the remaining ``macros`` and their current durations ``warm`` (s),
    from the ``measured`` state ``(S,)``; ``wave_hs`` (m) default the mission's."""

    mission: Mission
    macros: list[str]
    warm: list[float]
    measured: Tensor
    wave_hs: float | None = None


def replan(
    model: HybridSurrogate,
    mission: Mission,
    macros: list[str],
    warm: list[float],
    measured: Tensor,
    wave_hs: float | None = None,
    use_guard: bool = True,
    compiled: bool = False,
    search: str = "local",
    params: ReplanParams | None = None,
) -> ReplanDecision:
    """Re-optimize the remaining ``macros`` from the ``measured`` state ``(S,)``.

    Args:
        macros, warm: remaining skeleton and its current durations (s).
        wave_hs: significant wave height (m); default the mission's.
        use_guard: False disables the trust region (ablation only): a collapsed proposal is
            then executed, and ``collapsed`` still says so.
        search: ``"local"``, the bounded warm-started search (the service's), or ``"full"``,
            phases 1-3 from the warm start (module docstring).
        params: the tunables (None: :data:`DEFAULT`, read at call time).
    """
    if search not in REPLAN_SEARCHES:
        raise ValueError(f"unknown replan search {search!r}; known: {', '.join(REPLAN_SEARCHES)}")
    problem = ReplanProblem(mission, macros, warm, measured, wave_hs)
    if search == "local":
        return replan_many(model, [problem], use_guard, compiled, params)[0]
    ev = PlanEvaluator(model, mission, measured, compiled=compiled)
    idx = [macro_set(mission.platform).index(m) for m in macros]
    found = _full_search(ev, idx, torch.tensor(warm, dtype=ev.dtype))
    return _decide(problem, *found, use_guard, DEFAULT if params is None else params)


def replan_many(
    model: HybridSurrogate,
    problems: list[ReplanProblem],
    use_guard: bool = True,
    compiled: bool = False,
    params: ReplanParams | None = None,
) -> list[ReplanDecision]:
    """:func:`replan` (the local search) of several vessels' problems at once, one model: each
    round's candidates of every problem still searching are ONE batched rollout
    (:func:`services.planning.engine.evaluate_many`). Each decision equals what the problem
    gets alone, up to float rounding."""
    params = DEFAULT if params is None else params
    if len({p.mission.platform for p in problems}) > 1:
        raise ValueError("replan_many: every problem must be of the same platform (one model)")
    evs = [PlanEvaluator(model, p.mission, p.measured, compiled=compiled) for p in problems]
    found = _local_search(evs, problems, params)
    return [_decide(p, *f, use_guard, params) for p, f in zip(problems, found, strict=True)]


def _decide(
    p: ReplanProblem,
    d: Tensor,
    terms: Terms,
    warm_terms: Terms,
    use_guard: bool,
    params: ReplanParams,
) -> ReplanDecision:
    """The guard's decision on the search's best durations ``d`` for problem ``p``."""
    hs = p.mission.environment.wave_hs if p.wave_hs is None else p.wave_hs
    proposed = d.tolist()
    warm_total, new_total = float(sum(p.warm)), float(sum(proposed))
    ok, reason, thr = guard(warm_total, new_total, hs, params)
    collapsed = not ok
    if not use_guard:
        ok, reason = True, "guard disabled"
    if not all(map(math.isfinite, [*proposed, terms["J"]])):  # never hand out NaN durations
        ok, reason, proposed, new_total = False, "the replan diverged; warm start kept", [], 0.0
    chosen = proposed if ok else list(p.warm)
    if not ok:  # report the prediction of the plan actually kept
        terms = warm_terms
    return ReplanDecision(
        ok,
        reason,
        thr,
        collapsed,
        warm_total,
        new_total,
        chosen,
        proposed,
        terms["d_goal"],
        terms["J"],
    )


def _local_search(
    evs: list[PlanEvaluator], problems: list[ReplanProblem], params: ReplanParams
) -> list[tuple[Tensor, Terms, Terms]]:
    """The bounded search of each problem from its warm durations (``evs[i]`` its evaluator):
    per problem (best durations, their J and goal distance, the warm start's). A problem whose
    warm start stays best in a round is done; the others go on together."""
    ms = macro_set(problems[0].mission.platform)
    idx = [torch.tensor([[ms.index(m) for m in p.macros]]) for p in problems]
    d = [torch.tensor(p.warm, dtype=ev.dtype) for p, ev in zip(problems, evs, strict=True)]
    # ceilings from the warm start: max(validated, 2 x warm)
    ceiling = [ceilings(di, ev.max_step_s) for di, ev in zip(d, evs, strict=True)]
    terms: list[Terms | None] = [None] * len(problems)
    warm_terms: list[Terms | None] = [None] * len(problems)
    active = list(range(len(problems)))
    for _ in range(params.rounds):
        if not active:
            break
        cand = {i: _candidates(d[i], ceiling[i], problems[i].macros, params) for i in active}
        with torch.no_grad():  # every candidate shares its ticks with cand[0], the warm start
            scored = evaluate_many(
                [
                    (
                        evs[i],
                        Batch(idx[i].expand(len(cand[i]), -1), cand[i]),
                        torch.zeros(len(cand[i]), dtype=torch.long),
                    )
                    for i in active
                ]
            )
        still = []
        for i, t in zip(active, scored, strict=True):
            best = int(t.J.argmin())
            if warm_terms[i] is None:
                warm_terms[i] = {"J": float(t.J[0]), "d_goal": float(t.d_goal[0])}
            d[i], terms[i] = cand[i][best], {"J": float(t.J[best]), "d_goal": float(t.d_goal[best])}
            if best != 0:  # the warm start stayed best: another round would score the same set
                still.append(i)
        active = still
    return list(zip(d, terms, warm_terms, strict=True))


def _full_search(ev: PlanEvaluator, idx: list[int], d: Tensor) -> tuple[Tensor, Terms, Terms]:
    """Phases 1-3 with the warm durations ``d`` ``(K,)`` as the nominal plan; same returns as
    :func:`_local_search`. The optimizer returns J only, and the decision also reports the goal
    distance of the plan it keeps, so the winner and the warm start are scored together in one
    pass; the warm start stays unless the winner beats it there."""
    res = optimize(ev, Batch(torch.tensor([idx]), d[None]), [len(idx)])
    both = torch.stack((d, res.durations[0].to(d.dtype)))  # (2, K): warm start, winner
    with torch.no_grad():
        t = ev.evaluate(Batch(torch.tensor([idx, idx]), both))
    warm, best = ({"J": float(t.J[k]), "d_goal": float(t.d_goal[k])} for k in (0, 1))
    if best["J"] >= warm["J"]:
        return d, warm, warm
    return both[1], best, warm


def _candidates(d: Tensor, ceiling: Tensor, macros: list[str], params: ReplanParams) -> Tensor:
    """``(1 + 2 K len(deltas) + len(params.scales) + M, K)``: ``d`` itself first, then every
    step moved by every +-delta (phase 2's moves), then the whole plan rescaled, then the ``M``
    joint moves of :func:`approach_moves` (all clipped into [0, ``ceiling``])."""
    scales = torch.tensor(params.scales, dtype=d.dtype)[:, None] * d[None]
    return torch.cat(
        (
            d[None],
            single_step_moves(d, d.shape[0], ceiling),
            bound(scales, ceiling),
            approach_moves(d, macros, ceiling, params),
        )
    )


def approach_moves(
    d: Tensor, macros: list[str], ceiling: Tensor, params: ReplanParams | None = None
) -> Tensor:
    """``(M, K)``: durations ``d`` ``(K,)`` of ``macros`` with the last ``move_forward`` and
    one of the heading steps right before it moved together, by every pair of the approach
    turn and forward deltas of ``params`` (each +-), clipped into
    [0, ``ceiling``]. ``M`` is 0 when no heading step comes right before the last forward step
    (the AUV's skeletons end on a depth and sway pair)."""
    params = DEFAULT if params is None else params
    K = d.shape[-1]
    fwd = max((i for i, m in enumerate(macros) if m == "move_forward"), default=None)
    turns: list[int] = []
    if fwd is not None:
        i = fwd - 1
        while i >= 0 and macros[i] in HEADING_PAIR:
            turns.append(i)
            i -= 1
    if not turns:
        return d.new_zeros((0, K))
    eye = torch.eye(K, dtype=d.dtype)
    # a heading step of zero length only lengthens (shortened, it would repeat a one-step move)
    turn = torch.stack(
        [
            sign * dt * eye[i]
            for i in turns
            for dt in params.approach_turn_deltas
            for sign in (1.0, -1.0)
            if sign > 0 or d[i] > 0
        ]
    )
    f_del = torch.tensor(params.approach_forward_deltas, dtype=d.dtype)
    move = torch.cat((f_del, -f_del))[:, None] * eye[fwd][None]  # (2 nF, K)
    moved = bound(d + (turn[:, None] + move[None]).reshape(-1, K), ceiling)
    return torch.unique(moved, dim=0)  # shortening past zero clips several alike
