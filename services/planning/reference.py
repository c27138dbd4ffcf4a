"""Sequential reference optimizer: the paper's Algorithm 1 written literally, one rollout at a
time. It is the test oracle for :mod:`services.planning.optimizer` and the baseline of
``wmplan perf``'s speed-up; never used to serve plans."""

from __future__ import annotations

import torch

from services.planning import optimizer as opt
from services.planning.engine import Batch, PlanEvaluator


def _J(ev: PlanEvaluator, idx: list[int], d: list[float]) -> float:
    b = Batch(torch.tensor([idx]), torch.tensor([d], dtype=ev.dtype))
    with torch.no_grad():
        return float(ev.evaluate(b).J[0])


def _ceilings(ev: PlanEvaluator, nominal: list[float], params: opt.OptimizerParams) -> list[float]:
    """Per-step ceilings (s): the batched optimizer's rule (:func:`optimizer.ceilings`)."""
    nom = torch.tensor(nominal, dtype=torch.float64)
    return opt.ceilings(nom, ev.max_step_s, params).tolist()


def uniform_one(
    ev: PlanEvaluator,
    idx: list[int],
    nominal: list[float],
    params: opt.OptimizerParams = opt.DEFAULT,
) -> tuple[list, float]:
    """Phase 1 for one skeleton: the best uniform scale's durations and J."""
    best_d, best_J = None, float("inf")
    top = _ceilings(ev, nominal, params)
    for s in params.scales:
        d = [min(s * x, c) for x, c in zip(nominal, top, strict=True)]
        J = _J(ev, idx, d)
        if best_J > J:
            best_d, best_J = d, J
    assert best_d is not None
    return best_d, best_J


def cd_round(
    ev: PlanEvaluator,
    idx: list[int],
    best_d: list[float],
    best_J: float,
    top: list[float],
    params: opt.OptimizerParams = opt.DEFAULT,
) -> tuple[list[float], float, bool]:
    """One phase-2 round for one skeleton: the best single +-delta change over every delta,
    each step within ``[0, top]``; returns the new durations, J and whether it improved."""
    round_d, round_J = None, best_J - 1e-4
    for delta in params.deltas:
        for k in range(len(idx)):
            for sign in (1.0, -1.0):
                d = list(best_d)
                d[k] = min(max(0.0, d[k] + sign * delta), top[k])
                J = _J(ev, idx, d)
                if round_J > J:
                    round_d, round_J = d, J
    if round_d is None:
        return best_d, best_J, False
    return round_d, round_J, True


def adam_one(
    ev: PlanEvaluator,
    idx: list[int],
    best_d: list[float],
    best_J: float,
    top: list[float],
    params: opt.OptimizerParams = opt.DEFAULT,
) -> tuple[list[float], float]:
    """Phase 3 for one skeleton: Adam through the surrogate by reverse-mode autograd,
    projected into ``[0, top]``."""
    p = torch.tensor([best_d], dtype=ev.dtype, requires_grad=True)
    ceiling = torch.tensor([top], dtype=ev.dtype)
    adam = torch.optim.Adam([p], lr=params.adam_lr)
    ti = torch.tensor([idx])
    for it in range(params.adam_iters + 1):
        adam.zero_grad(set_to_none=True)
        d = opt.bound(p, ceiling)
        cost = ev.evaluate(Batch(ti, d)).J[0]
        if cost.item() < best_J:
            best_J, best_d = cost.item(), d[0].tolist()
        if it == params.adam_iters:
            break
        cost.backward()
        adam.step()
    return best_d, best_J


def optimize_reference(
    ev: PlanEvaluator,
    skeletons: list[list[int]],
    nominals: list[list[float]],
    phases: int = 3,
    params: opt.OptimizerParams = opt.DEFAULT,
) -> tuple[int, list, float]:
    """Algorithm 1 with the batched optimizer's pruning: phase 1 for every skeleton; phase 2 in
    rounds, each kept skeleton's round in turn; phase 3 (every Adam iteration) for the
    skeletons within ``params.refine_ratio`` of the best. Returns (best index, its durations,
    its J)."""
    res = [uniform_one(ev, s, n, params) for s, n in zip(skeletons, nominals, strict=True)]
    tops = [_ceilings(ev, n, params) for n in nominals]
    D, J = [r[0] for r in res], [r[1] for r in res]
    alive = opt.kept(torch.tensor(J), list(range(len(J))), params)
    if phases >= 2:
        going = dict.fromkeys(alive, True)
        for _ in range(params.max_cd_rounds):
            alive = opt.kept(torch.tensor(J), alive, params)
            active = [i for i in alive if going[i]]
            if not active:
                break
            for i in active:
                D[i], J[i], going[i] = cd_round(ev, skeletons[i], D[i], J[i], tops[i], params)
        alive = opt.kept(torch.tensor(J), alive, params)
        if phases >= 3:
            for i in opt.refined(torch.tensor(J), alive, params):
                D[i], J[i] = adam_one(ev, skeletons[i], D[i], J[i], tops[i], params)
    best = min(range(len(J)), key=lambda i: J[i])
    return best, D[best], J[best]
