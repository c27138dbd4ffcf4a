"""Three-phase duration optimization (the paper's Algorithm 1), batched across skeletons.

Phase 1: ten uniform scales of each skeleton's nominal durations (0.5x-5.0x), keep the best.
Phase 2: adaptive coordinate descent over the deltas {2.0, 1.0, 0.5, 0.2, 0.05} s: every round
evaluates, for every skeleton, every step changed by every +-delta, and takes each skeleton's
best single change (the step size adapts round by round); a round without improvement ends the
skeleton.
Phase 3: up to 15 Adam iterations on all durations, on the gradient of J through the surrogate,
stopped after ``OptimizerParams.adam_patience`` iterates in a row that improve nothing. The
gradient is taken by central differences of the duration vector in one batched no-grad rollout
(``grad="central"``, the default) or by reverse-mode autograd (``grad="autograd"``): durations
enter the rollout through zero-order-hold coverage weights that are linear in each step's
boundaries, so a 2 ms central difference matches autograd (a test checks it), and it costs one
batched forward pass instead of a forward with a tape plus a backward. Best of the phases per
skeleton, best skeleton overall. Every evaluation of a phase -- all skeletons, all
perturbations -- is one batched rollout. A phase-2 or phase-3 candidate commands exactly what
its incumbent commands until the changed step ends, so those ticks are simulated once, for the
incumbent (``base`` of ``PlanEvaluator.evaluate``; ``HybridSurrogate.rollout_shared``): same J,
fewer candidate-steps.
Skeletons far behind the best are dropped between phases and rounds (:func:`prune`): a batch
rolls out to its longest candidate's horizon, and the stragglers hold the longest durations.
Phase 3 refines only the phase-2 winner and skeletons within 2 % of it
(``OptimizerParams.refine_ratio``). The tunables are one frozen :class:`OptimizerParams`,
passed in; None stands for :data:`DEFAULT` (the values the service runs), read at call time.
Every duration stays in ``[0, ceiling]``: no ceiling for a model valid at any step length; for a
model whose card validates macro steps only up to ``max_step_s`` (the ``*-hifi`` surrogates),
a step may not grow past ``max(max_step_s, 2 x its nominal duration)`` (:func:`ceilings`): beyond
the validated range the optimizer finds the model's errors, not better plans.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from services.planning.engine import Batch, PlanEvaluator


@dataclass(frozen=True)
class OptimizerParams:
    """The optimizer's tunables; the defaults are what the service and the benchmarks run."""

    scales: tuple[float, ...] = tuple(0.5 + 0.5 * i for i in range(10))  # phase 1: 0.5 .. 5.0
    deltas: tuple[float, ...] = (2.0, 1.0, 0.5, 0.2, 0.05)  # s, phase 2's moves
    max_cd_rounds: int = 40
    adam_iters: int = 15
    adam_lr: float = 0.2  # s per step: durations are O(1-30) s
    # Phase 3 stops once this many iterations in a row improved no skeleton's best J by more
    # than 1e-4 (the phase-2 tolerance): phase 2 ends in a sharp minimum at 0.05 s resolution,
    # and Adam's first steps (~lr per duration) overshoot it (docs/decisions/0004).
    adam_patience: int = 3
    fd_eps: float = 0.002  # s, central-difference half-width of the phase-3 gradient
    # After phase 1, before every phase-2 round and before phase 3, only skeletons with
    # J <= prune_ratio * J_best + prune_slack go on; the others keep their result so far. A
    # skeleton far behind is typically one a uniform scale had to stretch out of an obstacle:
    # it holds the longest durations, and a batched rollout runs to its longest horizon.
    prune_ratio: float = 3.0
    prune_slack: float = 5.0  # J units (m), so short missions keep their alternatives
    # Phase 3 refines only the skeletons within this ratio of the phase-2 best: it is a local
    # refinement, and the runners-up would set its horizon.
    refine_ratio: float = 1.02
    # With a model validated only on macro steps up to ``max_step_s``, a step may not grow past
    # max(max_step_s, trust_growth x its nominal duration) (:func:`ceilings`). Plain
    # ``max(max_step_s, nominal)`` left the slower hi-fi Blueboat short of its goals.
    trust_growth: float = 2.0

    def __post_init__(self) -> None:
        if self.max_cd_rounds < 0 or self.adam_iters < 0 or self.adam_patience < 1:
            raise ValueError("rounds and iterations must be >= 0, patience >= 1")
        if not self.scales or not self.deltas or min(self.deltas) <= 0:
            raise ValueError("scales and deltas must be non-empty, deltas positive")


DEFAULT = OptimizerParams()

Progress = Callable[[str, float], None]  # (phase, best J so far)


@dataclass
class PhaseInfo:
    phase: str
    best_J: float
    skeletons: int  # skeletons optimized in this phase
    evaluations: int
    rollouts: int
    wall_s: float


@dataclass
class OptimizeResult:
    """Best durations per skeleton ``(N, K)``, their cost ``(N,)``, the winner, phase info."""

    durations: Tensor
    J: Tensor
    best: int
    phases: list[PhaseInfo] = field(default_factory=list)

    @property
    def best_J(self) -> float:
        return float(self.J[self.best])


def ceilings(
    nominal: Tensor, max_step_s: float | None, params: OptimizerParams | None = None
) -> Tensor:
    """Per-step duration ceilings ``(..., K)`` s for ``nominal`` durations ``(..., K)``:
    ``inf`` without a validated step range, else ``max(max_step_s, trust_growth * nominal)``."""
    params = DEFAULT if params is None else params
    if max_step_s is None:
        return torch.full_like(nominal, torch.inf)
    return (params.trust_growth * nominal).clamp(min=max_step_s)


def bound(d: Tensor, ceiling: Tensor) -> Tensor:
    """Durations ``d`` clipped into ``[0, ceiling]`` (broadcast), s."""
    return torch.minimum(d.clamp(min=0.0), ceiling)


def single_step_moves(
    d: Tensor, n: int, ceiling: Tensor, deltas: tuple[float, ...] | None = None
) -> Tensor:
    """``(2 n len(deltas), K)``: durations ``d`` ``(K,)`` with one of their first ``n`` steps
    moved by +-delta, for every delta (s; delta-major, then step, then sign), clipped into
    ``[0, ceiling]``. Phase 2's and the replan's candidate moves."""
    K = d.shape[-1]
    sign = torch.tensor([1.0, -1.0], dtype=d.dtype)
    pert = (torch.eye(K, dtype=d.dtype)[:n, None, :] * sign[None, :, None]).reshape(2 * n, K)
    step = torch.tensor(DEFAULT.deltas if deltas is None else deltas, dtype=d.dtype)
    return bound(d + (step[:, None, None] * pert[None]).reshape(-1, K), ceiling)


def _mask(batch: Batch, lengths: list[int]) -> Tensor:
    K = batch.durations.shape[1]
    return torch.arange(K)[None, :] < torch.tensor(lengths)[:, None]  # (N, K)


def phase1(
    ev: PlanEvaluator, nominal: Batch, ceiling: Tensor, params: OptimizerParams | None = None
) -> tuple[Tensor, Tensor]:
    """Uniform scales (``params.scales``, within ``ceiling`` ``(N, K)``): returns best durations
    ``(N, K)`` and their J ``(N,)``."""
    params = DEFAULT if params is None else params
    N = nominal.durations.shape[0]
    scales = torch.tensor(params.scales, dtype=nominal.durations.dtype)
    dur = bound(nominal.durations[:, None, :] * scales[None, :, None], ceiling[:, None, :])
    dur = dur.reshape(N * len(params.scales), -1)
    idx = nominal.macro_idx.repeat_interleave(len(params.scales), 0)
    with torch.no_grad():
        J = ev.evaluate(Batch(idx, dur)).J.reshape(N, len(params.scales))
    best = J.argmin(1)
    return dur.reshape(N, len(params.scales), -1)[torch.arange(N), best], J[torch.arange(N), best]


def phase2(
    ev: PlanEvaluator,
    macro_idx: Tensor,
    dur: Tensor,
    J: Tensor,
    lengths: list[int],
    ceiling: Tensor,
    params: OptimizerParams | None = None,
) -> tuple[Tensor, Tensor, int, list[int]]:
    """Adaptive coordinate descent within ``ceiling`` ``(N, K)``; returns durations, J, the
    number of batched rounds and the skeletons still kept (:func:`prune` is applied before
    every round and at the end).

    Every round tries, for every skeleton still going, every real step changed by +-delta for
    every delta of ``params.deltas`` in one batched pass (at most ``params.max_cd_rounds``
    rounds), and takes the best single change, so the step size adapts round by round; a round
    without improvement ends the skeleton. (Moving to the winning delta for good froze out the
    large ones after one small early win.) The per-step cost is overhead, nearly flat in batch,
    so trying all deltas at once costs little."""
    params = DEFAULT if params is None else params
    N = dur.shape[0]
    going = [True] * N  # False: a round brought no improvement
    alive = list(range(N))
    rounds = 0

    while rounds < params.max_cd_rounds:
        alive = kept(J, alive, params)
        act = [i for i in alive if going[i]]
        if not act:
            break
        rounds += 1
        # Per skeleton: its current durations (the root every perturbation shares its ticks
        # with up to the changed step's end), then every step changed by every +-delta.
        cands, owners, roots, counts = [], [], [], []
        for i in act:
            n = lengths[i]  # padded steps stay 0: they are never moved
            cands += [dur[i][None], single_step_moves(dur[i], n, ceiling[i], params.deltas)]
            count = 1 + 2 * n * len(params.deltas)
            roots += [len(owners)] * count
            owners += [i] * count
            counts.append(count)
        cand = torch.cat(cands)  # (M, K)
        ev.n_rescored += len(act)
        with torch.no_grad():
            Jc = ev.evaluate(
                Batch(macro_idx[torch.tensor(owners)], cand), base=torch.tensor(roots)
            ).J  # (M,)
        start = 0
        for i, count in zip(act, counts, strict=True):
            best = int(Jc[start + 1 : start + count].argmin()) + start + 1
            if Jc[best] < J[i] - 1e-4:
                dur[i], J[i] = cand[best], Jc[best]
            else:
                going[i] = False
            start += count
    return dur, J, rounds, kept(J, alive, params)


def central_gradient(
    ev: PlanEvaluator,
    macro_idx: Tensor,
    dur: Tensor,
    mask: Tensor,
    ceiling: Tensor | None = None,
    eps: float | None = None,
) -> tuple[Tensor, Tensor]:
    """J ``(N,)`` at ``dur`` ``(N, K)`` and its gradient ``(N, K)`` (s^-1 units of J), by central
    differences of every real step (one-sided at 0 and at ``ceiling`` ``(N, K)``), all in one
    batched no-grad rollout of ``N (2K + 1)``; half-width ``eps`` s (None: the default's)."""
    eps = DEFAULT.fd_eps if eps is None else eps
    N, K = dur.shape
    ceiling = torch.full_like(dur, torch.inf) if ceiling is None else ceiling
    eye = torch.eye(K, dtype=dur.dtype)
    lo = bound(dur[:, None, :] - eps * eye, ceiling[:, None, :])  # (N, K, K)
    hi = bound(dur[:, None, :] + eps * eye, ceiling[:, None, :])
    cand = torch.cat((dur[:, None, :], hi, lo), 1) * mask[:, None, :]  # (N, 2K + 1, K)
    idx = macro_idx.repeat_interleave(2 * K + 1, 0)
    roots = torch.arange(N).repeat_interleave(2 * K + 1) * (2 * K + 1)  # each skeleton's dur
    with torch.no_grad():
        Jc = ev.evaluate(Batch(idx, cand.reshape(-1, K)), base=roots).J.reshape(N, 2 * K + 1)
    width = (hi - lo).diagonal(dim1=1, dim2=2)  # (N, K): 2 eps, less where clipped
    grad = (Jc[:, 1 : K + 1] - Jc[:, K + 1 :]) / width
    return Jc[:, 0], grad * mask


def phase3(
    ev: PlanEvaluator,
    macro_idx: Tensor,
    dur: Tensor,
    J: Tensor,
    lengths: list[int],
    ceiling: Tensor | None = None,
    params: OptimizerParams | None = None,
    grad: str = "central",
) -> tuple[Tensor, Tensor, int]:
    """Adam on all durations (projected into ``[0, ceiling]``, ``(N, K)``, default unbounded)
    through the surrogate; keeps each skeleton's best iterate. Returns durations ``(N, K)``, J
    ``(N,)`` and the number of batched passes run.

    ``grad``: ``"central"`` (batched central differences, one no-grad rollout per iteration) or
    ``"autograd"`` (reverse mode through the rollout). At most ``params.adam_iters`` iterations
    of rate ``params.adam_lr``; stops after ``params.adam_patience`` iterates in a row that
    improve no skeleton."""
    params = DEFAULT if params is None else params
    if grad not in ("central", "autograd"):
        raise ValueError(f"unknown gradient mode {grad!r}")
    iters, patience = params.adam_iters, params.adam_patience
    mask = _mask(Batch(macro_idx, dur), lengths).to(dur.dtype)
    ceiling = torch.full_like(dur, torch.inf) if ceiling is None else ceiling
    p = dur.clone().requires_grad_(True)
    opt = torch.optim.Adam([p], lr=params.adam_lr)
    best_d, best_J = dur.clone(), J.clone()

    def keep(cost: Tensor, d: Tensor) -> bool:
        """Keep the better iterates; True when one improved by more than 1e-4."""
        nonlocal best_J
        gained = bool((cost < best_J - 1e-4).any())
        better = cost < best_J
        best_J = torch.where(better, cost, best_J)
        best_d[better] = d[better]
        return gained

    stale = 0  # iterates in a row (after the start point) that improved nothing
    for it in range(iters):
        opt.zero_grad(set_to_none=True)
        d = bound(p, ceiling) * mask
        if grad == "central":
            cost, g = central_gradient(ev, macro_idx, d.detach(), mask, ceiling, params.fd_eps)
            p.grad = g
        else:
            cost = ev.evaluate(Batch(macro_idx, d)).J
            cost.sum().backward()
            cost = cost.detach()
        with torch.no_grad():
            gained = keep(cost, d.detach())
        if it > 0:  # iterate 0 is the phase-2 point itself: it cannot improve
            stale = 0 if gained else stale + 1
            if stale >= patience:
                return best_d, best_J, it + 1
        p.grad.mul_(mask)
        opt.step()
    with torch.no_grad():  # score the last step too
        d = bound(p, ceiling) * mask
        keep(ev.evaluate(Batch(macro_idx, d)).J, d)
    return best_d, best_J, iters + 1


def optimize(
    ev: PlanEvaluator,
    nominal: Batch,
    lengths: list[int],
    phases: int = 3,
    progress: Progress | None = None,
    params: OptimizerParams | None = None,
) -> OptimizeResult:
    """Run phases 1..``phases`` on every skeleton of ``nominal`` at once, with ``params``
    (None: :data:`DEFAULT`, read at call time)."""
    params = DEFAULT if params is None else params
    info: list[PhaseInfo] = []

    def record(name: str, J: Tensor, n: int, n_eval: int, t0: float, r0: int) -> None:
        info.append(
            PhaseInfo(name, float(J.min()), n, n_eval, ev.n_rollouts - r0, time.perf_counter() - t0)
        )
        if progress:
            progress(name, float(J.min()))

    t0, r0 = time.perf_counter(), ev.n_rollouts
    ceiling = ceilings(nominal.durations, ev.max_step_s, params)  # (N, K)
    dur, J = phase1(ev, nominal, ceiling, params)
    N = len(lengths)
    record("uniform_scale", J, N, 1, t0, r0)
    keep = prune(J, params)  # skeleton indices still optimized
    if phases >= 2:
        t0, r0 = time.perf_counter(), ev.n_rollouts
        lens = [lengths[i] for i in keep.tolist()]
        d, j, rounds, alive = phase2(
            ev,
            nominal.macro_idx[keep],
            dur[keep],
            J[keep],
            lens,
            ceiling[keep],
            params,
        )
        dur[keep], J[keep] = d, j
        record("coordinate_descent", J, len(keep), rounds, t0, r0)
        keep = keep[alive]
    if phases >= 3:
        t0, r0 = time.perf_counter(), ev.n_rollouts
        keep = torch.tensor(refined(J, keep.tolist(), params), dtype=torch.long)
        lens = [lengths[i] for i in keep.tolist()]
        d, j, passes = phase3(
            ev,
            nominal.macro_idx[keep],
            dur[keep],
            J[keep],
            lens,
            ceiling[keep],
            params,
        )
        dur[keep], J[keep] = d, j
        record("adam", J, len(keep), passes, t0, r0)
    return OptimizeResult(dur.detach(), J.detach(), int(J.argmin()), info)


def kept(J: Tensor, idx: list[int], params: OptimizerParams | None = None) -> list[int]:
    """The skeletons of ``idx`` that :func:`prune` keeps at costs ``J`` ``(N,)``."""
    params = DEFAULT if params is None else params
    keep = set(prune(J, params).tolist())
    return [i for i in idx if i in keep]


def refined(J: Tensor, idx: list[int], params: OptimizerParams | None = None) -> list[int]:
    """The skeletons of ``idx`` that phase 3 refines: J within ``params.refine_ratio`` of the
    best of all ``J`` ``(N,)``."""
    params = DEFAULT if params is None else params
    limit = params.refine_ratio * float(J.min())
    return [i for i in idx if float(J[i]) <= limit]


def prune(J: Tensor, params: OptimizerParams | None = None) -> Tensor:
    """Indices ``(n,)`` of the skeletons whose J ``(N,)`` lets them go on to phases 2-3."""
    params = DEFAULT if params is None else params
    return (params.prune_ratio * J.min() + params.prune_slack >= J).nonzero().squeeze(-1)
