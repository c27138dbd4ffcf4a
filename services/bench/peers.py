"""``wmplan perf --peers``: our three-phase optimizer against the optimizers a user would pick
instead, on the same problem: the same skeletons (the ``gradient`` planner's shot routes), the
same start state, the same cost ``J`` through the same batched world-model rollout
(:class:`~services.planning.engine.PlanEvaluator`), each method given the same wall-clock
budget.

Every method scores candidates only through the evaluator, and :class:`Trace` wraps it: it
records the best ``J`` of any candidate scored so far against the wall time since the method
started. So "J at budget b" is what that method would have answered had it been stopped at
``b`` s, and "time to within 1 %" is when it first held a candidate within 1 % of the best ``J``
any method found on the mission. Our optimizer is not anytime: it stops when its phases end,
and its best ``J`` holds from then on.

Methods on durations (each skeleton's step durations in ``[0, ceiling]``, padded steps at 0):
``ours`` (:func:`services.planning.optimizer.optimize`), ``cma`` (CMA-ES, one strategy a
skeleton, every ask of all skeletons one batched rollout), ``cem`` (cross-entropy method, the
sampling planner of the pytorch_mppi kind on durations), ``de`` (scipy's
``differential_evolution(vectorized=True)``, one skeleton after another, the budget split
evenly) and ``lbfgsb`` (scipy's L-BFGS-B on the sum of the skeletons' ``J``, separable, with the
autograd gradient through the rollout). ``mppi`` (:mod:`services.bench.peers_mppi`) plans
per-tick commands instead of durations.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import cma
import numpy as np
import torch
from scipy.optimize import differential_evolution, minimize
from torch import Tensor

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.engine import Batch, PlanEvaluator, pad
from services.planning.optimizer import bound, ceilings, optimize
from services.planning.planner import start_state
from services.planning.shooting import shot_candidates

BUDGETS_S = (0.25, 0.5, 1.0, 2.0, 4.0)
WITHIN = 0.01  # "within 1 % of the best J any method found"


Points = list[tuple[float, float]]  # (s since the start, best J so far), J decreasing


def best_at(points: Points, t: float) -> float:
    """Best ``J`` by ``t`` s (inf before the first score)."""
    return min((j for s, j in points if s <= t), default=math.inf)


def time_to(points: Points, target: float) -> float:
    """First time a ``J <= target`` was scored (inf: never)."""
    return next((s for s, j in points if j <= target), math.inf)


class Trace:
    """Best ``J`` scored so far against wall time (s since :meth:`start`), recorded from every
    ``ev.evaluate`` call (the wrapper replaces the instance's method)."""

    def __init__(self, ev: PlanEvaluator) -> None:
        self.points: Points = []
        self.t0 = time.perf_counter()
        self.best = math.inf
        inner = ev.evaluate

        def evaluate(batch: Batch, base: Tensor | None = None):
            terms = inner(batch, base)
            self.note(float(terms.J.detach().min()))
            return terms

        ev.evaluate = evaluate  # type: ignore[method-assign]

    def start(self) -> None:
        self.t0, self.best, self.points = time.perf_counter(), math.inf, []

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def note(self, cost: float) -> None:
        """Record a scored candidate's ``J`` (kept only when it improves the best)."""
        if cost < self.best:
            self.best = cost
            self.points.append((self.elapsed(), cost))


@dataclass
class Problem:
    """One mission's optimization problem, as the ``gradient`` planner poses it."""

    ev: PlanEvaluator
    trace: Trace
    nominal: Batch  # (N, K): the skeletons at their shot durations
    lengths: list[int]
    ceiling: Tensor  # (N, K) s
    mask: Tensor  # (N, K): 1 on a skeleton's own steps, 0 on padding


def problem(model: HybridSurrogate, mission: Mission) -> Problem:
    """The mission's skeletons and evaluator, traced."""
    ev = PlanEvaluator(model, mission, start_state(model, mission))
    with torch.no_grad():
        skeletons = shot_candidates(ev, mission)
    ms = macro_set(mission.platform)
    idx = [[ms.index(s.macro) for s in sk.steps] for sk in skeletons]
    nominal = pad(idx, [sk.durations for sk in skeletons], ev.dtype)
    lengths = [len(i) for i in idx]
    mask = torch.arange(nominal.durations.shape[1]) < torch.tensor(lengths)[:, None]
    ceiling = ceilings(nominal.durations, ev.max_step_s)
    return Problem(ev, Trace(ev), nominal, lengths, ceiling, mask.to(ev.dtype))


def _upper(ceiling: Tensor) -> list[float | None]:
    """Per-step upper bounds as scipy and cma take them: None where there is no ceiling."""
    return [None if math.isinf(c) else c for c in ceiling.tolist()]


def score(prob: Problem, d: Tensor, idx: Tensor | None = None) -> Tensor:
    """``J`` ``(M,)`` of durations ``d`` ``(M, K)`` on skeletons ``idx`` ``(M,)`` (no grad)."""
    macro = prob.nominal.macro_idx if idx is None else prob.nominal.macro_idx[idx]
    with torch.no_grad():
        return prob.ev.evaluate(Batch(macro, d)).J


def run_ours(prob: Problem, budget_s: float, seed: int) -> None:
    with torch.no_grad():
        optimize(prob.ev, prob.nominal, prob.lengths)


def run_cma(prob: Problem, budget_s: float, seed: int) -> None:
    N = len(prob.lengths)
    strategies = []
    for i, k in enumerate(prob.lengths):
        x0 = prob.nominal.durations[i, :k].tolist()
        hi = _upper(prob.ceiling[i, :k])
        sigma0 = max(0.3 * float(np.mean(x0)), 0.3)
        opts = {"bounds": [0.0, hi], "seed": seed + 1 + i, "verbose": -9}
        strategies.append(cma.CMAEvolutionStrategy(x0, sigma0, opts))
    K = prob.nominal.durations.shape[1]
    while prob.trace.elapsed() < budget_s:
        live = [i for i in range(N) if not strategies[i].stop()]
        if not live:
            break
        asks = {i: strategies[i].ask() for i in live}
        rows, owner = [], []
        for i in live:
            for x in asks[i]:
                r = torch.zeros(K, dtype=prob.ev.dtype)
                r[: prob.lengths[i]] = torch.as_tensor(np.asarray(x), dtype=prob.ev.dtype)
                rows.append(r)
                owner.append(i)
        owner_t = torch.tensor(owner)
        d = bound(torch.stack(rows), prob.ceiling[owner_t]) * prob.mask[owner_t]
        J = score(prob, d, owner_t)
        pos = 0
        for i in live:
            n = len(asks[i])
            strategies[i].tell(asks[i], J[pos : pos + n].tolist())
            pos += n


def run_cem(prob: Problem, budget_s: float, seed: int, samples: int = 64, elite: int = 8) -> None:
    g = torch.Generator().manual_seed(seed)
    mu = prob.nominal.durations.clone()  # (N, K)
    sd = (0.3 * mu + 0.5) * prob.mask
    N, K = mu.shape
    owner = torch.arange(N).repeat_interleave(samples)
    while prob.trace.elapsed() < budget_s:
        noise = torch.randn(N, samples, K, generator=g, dtype=mu.dtype)
        d = bound(mu[:, None] + sd[:, None] * noise, prob.ceiling[:, None]) * prob.mask[:, None]
        J = score(prob, d.reshape(N * samples, K), owner).reshape(N, samples)
        top = J.topk(elite, largest=False).indices  # (N, elite)
        e = d.gather(1, top[..., None].expand(-1, -1, K))  # (N, elite, K)
        mu = 0.3 * mu + 0.7 * e.mean(1)
        sd = (0.3 * sd + 0.7 * e.std(1) + 1e-3) * prob.mask


class _BudgetSpentError(Exception):
    """Ends a scipy method from inside its objective once its budget is spent."""


def run_de(prob: Problem, budget_s: float, seed: int) -> None:
    N = len(prob.lengths)
    K = prob.nominal.durations.shape[1]
    for i, k in enumerate(prob.lengths):
        until = budget_s * (i + 1) / N
        if prob.trace.elapsed() >= until:
            continue
        idx = torch.full((1,), i)

        def f(x: np.ndarray, k: int = k, idx: Tensor = idx) -> np.ndarray:
            xt = torch.as_tensor(np.asarray(x).T, dtype=prob.ev.dtype)  # (S, k)
            d = torch.zeros(xt.shape[0], K, dtype=prob.ev.dtype)
            d[:, :k] = xt
            return score(prob, d, idx.expand(xt.shape[0])).numpy().astype(float)

        # DE needs a finite box: without a ceiling, phase 1's largest scale plus slack
        nominal = prob.nominal.durations[i, :k]
        hi = torch.minimum(prob.ceiling[i, :k], 5.0 * nominal + 2.0).tolist()
        differential_evolution(
            f,
            list(zip([0.0] * k, hi, strict=True)),
            vectorized=True,
            updating="deferred",
            polish=False,
            maxiter=10_000,
            tol=0.0,
            seed=seed + i,
            x0=nominal.tolist(),
            callback=lambda _r, until=until: prob.trace.elapsed() >= until,
        )


def run_lbfgsb(prob: Problem, budget_s: float, seed: int) -> None:
    sel = prob.mask.bool()  # the skeletons' own steps, flattened row by row
    base = prob.nominal.durations

    def f(x: np.ndarray) -> tuple[float, np.ndarray]:
        if prob.trace.elapsed() >= budget_s:
            raise _BudgetSpentError
        v = torch.tensor(x, dtype=prob.ev.dtype, requires_grad=True)
        d = torch.zeros_like(base).masked_scatter(sel, v)
        J = prob.ev.evaluate(Batch(prob.nominal.macro_idx, d)).J
        J.sum().backward()
        return float(J.detach().sum()), v.grad.numpy().astype(float)

    hi = _upper(prob.ceiling[sel])
    x0 = base[sel].numpy().astype(float)
    with contextlib.suppress(_BudgetSpentError):
        minimize(f, x0, jac=True, method="L-BFGS-B", bounds=[(0.0, h) for h in hi])


Method = Callable[[Problem, float, int], None]
METHODS: dict[str, Method] = {
    "ours": run_ours,
    "cma": run_cma,
    "cem": run_cem,
    "de": run_de,
    "lbfgsb": run_lbfgsb,
}
