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


def optimize_one(ev: PlanEvaluator, idx: list[int], nominal: list[float],
                 phases: int = 3) -> tuple[list[float], float]:  # fmt: skip
    """Optimize one skeleton: returns its best durations and J."""
    # Phase 1: uniform scales
    best_d, best_J = None, float("inf")
    for s in opt.SCALES:
        d = [s * x for x in nominal]
        J = _J(ev, idx, d)
        if best_J > J:
            best_d, best_J = d, J
    assert best_d is not None
    if phases >= 2:  # Phase 2: best single +-delta change per round, shrinking delta when stuck
        level = 0
        for _ in range(opt.MAX_CD_ROUNDS):
            if level == len(opt.DELTAS):
                break
            round_d, round_J = None, best_J - 1e-4
            for k in range(len(idx)):
                for sign in (1.0, -1.0):
                    d = list(best_d)
                    d[k] = max(0.0, d[k] + sign * opt.DELTAS[level])
                    J = _J(ev, idx, d)
                    if round_J > J:
                        round_d, round_J = d, J
            if round_d is None:
                level += 1
            else:
                best_d, best_J = round_d, round_J
    if phases >= 3:  # Phase 3: Adam through the surrogate
        p = torch.tensor([best_d], dtype=ev.dtype, requires_grad=True)
        adam = torch.optim.Adam([p], lr=opt.ADAM_LR)
        ti = torch.tensor([idx])
        for it in range(opt.ADAM_ITERS + 1):
            adam.zero_grad(set_to_none=True)
            cost = ev.evaluate(Batch(ti, p.clamp(min=0.0))).J[0]
            if cost.item() < best_J:
                best_J, best_d = cost.item(), p.clamp(min=0.0)[0].tolist()
            if it == opt.ADAM_ITERS:
                break
            cost.backward()
            adam.step()
    return best_d, best_J


def optimize_reference(
    ev: PlanEvaluator, skeletons: list[list[int]], nominals: list[list[float]], phases: int = 3
) -> tuple[int, list, float]:
    """Algorithm 1: every skeleton in turn; returns (best index, its durations, its J)."""
    results = [optimize_one(ev, s, n, phases) for s, n in zip(skeletons, nominals, strict=True)]
    best = min(range(len(results)), key=lambda i: results[i][1])
    return best, results[best][0], results[best][1]
