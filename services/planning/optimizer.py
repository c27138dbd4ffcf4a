"""Three-phase duration optimization (the paper's Algorithm 1), batched across skeletons.

Phase 1: ten uniform scales of each skeleton's nominal durations (0.5x-5.0x), keep the best.
Phase 2: adaptive coordinate descent over the deltas {2.0, 1.0, 0.5, 0.2, 0.05} s: every round
evaluates, for every skeleton, every step changed by every +-delta, and takes each skeleton's
best single change (the step size adapts round by round); a round without improvement ends the
skeleton.
Phase 3: up to 15 Adam iterations on all durations, on the gradient of J through the surrogate,
stopped after :data:`ADAM_PATIENCE` iterates in a row that improve nothing. The
gradient is taken by central differences of the duration vector in one batched no-grad rollout
(``grad="central"``, the default) or by reverse-mode autograd (``grad="autograd"``): durations
enter the rollout through zero-order-hold coverage weights that are linear in each step's
boundaries, so a 2 ms central difference matches autograd (a test checks it), and on this CPU
it costs one forward pass instead of a forward with a tape plus a backward (~1.1 s vs ~6-8 s for a
700-step Blueboat rollout, eager torch 2.13). Best of the phases per skeleton, best skeleton
overall. Every evaluation of a phase -- all skeletons, all perturbations -- is one batched rollout.
A phase-2 or phase-3 candidate commands exactly what its incumbent commands until the changed
step ends, so those ticks are simulated once, for the incumbent (``base`` of
``PlanEvaluator.evaluate``; ``HybridSurrogate.rollout_shared``): same J, fewer candidate-steps.
Skeletons far behind the best are dropped between phases and rounds (:func:`prune`): a batch
rolls out to its longest candidate's horizon, and the stragglers hold the longest durations.
Phase 3 refines only the phase-2 winner and skeletons within 2 % of it (:data:`REFINE_RATIO`).
Every duration stays in ``[0, ceiling]``: no ceiling for a model valid at any step length; for a
model whose card validates macro steps only up to ``max_step_s`` (the ``*-hifi`` surrogates),
a step may not grow past ``max(max_step_s, 2 x its nominal duration)`` (:func:`ceilings`): beyond
the validated range the optimizer finds the model's errors, not better plans (ASV avoid_tower
on ``asv-hifi``: forward steps stretched to 25-32 s, predicted 0.03 m from the goal, executed
44.6 m).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from services.planning.engine import Batch, PlanEvaluator

SCALES = tuple(0.5 + 0.5 * i for i in range(10))  # 0.5 .. 5.0
DELTAS = (2.0, 1.0, 0.5, 0.2, 0.05)
ADAM_ITERS = 15
ADAM_LR = 0.2  # s per step: durations are O(1-30) s
# Phase 3 stops once ADAM_PATIENCE iterations in a row improved no skeleton's best J by more
# than 1e-4 (the phase-2 tolerance). Phase 2 ends in a sharp minimum at 0.05 s resolution, and
# Adam's first steps (~lr per duration) overshoot it: over the ten benchmark missions the full
# 15 iterations never lowered a J (to 5 decimals) and cost 13-43 % of each plan's time; with the
# stop phase 3 takes 4 passes, not 16 (measured 2026-12-14, compiled, this 2-core CPU: 1.8-6.6 s
# -> 0.4-1.6 s per plan, plan p50 9.5 -> 7.1 s).
ADAM_PATIENCE = 3
MAX_CD_ROUNDS = 40
FD_EPS = 0.002  # s, central-difference half-width of the phase-3 gradient (see the test)
# After phase 1, before every phase-2 round and before phase 3, only skeletons with
# J <= PRUNE_RATIO * J_best + PRUNE_SLACK go on; the others keep their result so far. J >= 0,
# and a skeleton far behind is typically one whose uniform scale had to stretch it out of an
# obstacle: it holds the longest durations, and a batched rollout runs to the batch's longest
# horizon (two AUV holonomic skeletons at J 84-88 vs the best 10.9 made every obstacle_field
# rollout ~2800 steps, not ~700).
PRUNE_RATIO = 3.0
PRUNE_SLACK = 5.0  # J units (m), so short missions with a small J_best keep their alternatives
# Phase 3 refines only the skeletons within 2 % of the phase-2 best: it is a local refinement
# (15 Adam steps), and over the ten benchmark missions it never changed a J by more than 0.001
# while the phase-2 runner-up was always >= 0.12 behind the winner (measured 2026-12-13); the
# runners-up cost 30-50 % of phase 3 and set its horizon (AUV obstacle_field: 1600 vs 900 steps).
REFINE_RATIO = 1.02
# With a model validated only on macro steps up to ``max_step_s``, a step may not grow past
# max(max_step_s, TRUST_GROWTH x its nominal duration) (:func:`ceilings`). Plain
# ``max(max_step_s, nominal)`` was tried: the hi-fi Blueboat runs ~0.6 m/s where the nominal
# durations assume 0.78, so ASV straight_line (12.8 s nominal legs) could no longer reach the
# goal (grad_mpc 4.3-5.2 m vs 1.9 m unbounded).
TRUST_GROWTH = 2.0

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


def ceilings(nominal: Tensor, max_step_s: float | None) -> Tensor:
    """Per-step duration ceilings ``(..., K)`` s for ``nominal`` durations ``(..., K)``:
    ``inf`` without a validated step range, else ``max(max_step_s, TRUST_GROWTH * nominal)``."""
    if max_step_s is None:
        return torch.full_like(nominal, torch.inf)
    return (TRUST_GROWTH * nominal).clamp(min=max_step_s)


def bound(d: Tensor, ceiling: Tensor) -> Tensor:
    """Durations ``d`` clipped into ``[0, ceiling]`` (broadcast), s."""
    return torch.minimum(d.clamp(min=0.0), ceiling)


def single_step_moves(d: Tensor, n: int, ceiling: Tensor) -> Tensor:
    """``(2 n len(DELTAS), K)``: durations ``d`` ``(K,)`` with one of their first ``n`` steps
    moved by +-delta, for every delta of :data:`DELTAS` (delta-major, then step, then sign),
    clipped into ``[0, ceiling]``. Phase 2's and the replan's candidate moves."""
    K = d.shape[-1]
    sign = torch.tensor([1.0, -1.0], dtype=d.dtype)
    pert = (torch.eye(K, dtype=d.dtype)[:n, None, :] * sign[None, :, None]).reshape(2 * n, K)
    deltas = torch.tensor(DELTAS, dtype=d.dtype)
    return bound(d + (deltas[:, None, None] * pert[None]).reshape(-1, K), ceiling)


def _mask(batch: Batch, lengths: list[int]) -> Tensor:
    K = batch.durations.shape[1]
    return torch.arange(K)[None, :] < torch.tensor(lengths)[:, None]  # (N, K)


def phase1(ev: PlanEvaluator, nominal: Batch, ceiling: Tensor) -> tuple[Tensor, Tensor]:
    """Uniform scales (within ``ceiling`` ``(N, K)``): returns best durations ``(N, K)`` and
    their J ``(N,)``."""
    N = nominal.durations.shape[0]
    scales = torch.tensor(SCALES, dtype=nominal.durations.dtype)
    dur = bound(nominal.durations[:, None, :] * scales[None, :, None], ceiling[:, None, :])
    dur = dur.reshape(N * len(SCALES), -1)
    idx = nominal.macro_idx.repeat_interleave(len(SCALES), 0)
    with torch.no_grad():
        J = ev.evaluate(Batch(idx, dur)).J.reshape(N, len(SCALES))
    best = J.argmin(1)
    return dur.reshape(N, len(SCALES), -1)[torch.arange(N), best], J[torch.arange(N), best]


def phase2(
    ev: PlanEvaluator,
    macro_idx: Tensor,
    dur: Tensor,
    J: Tensor,
    lengths: list[int],
    ceiling: Tensor,
    max_rounds: int | None = None,
) -> tuple[Tensor, Tensor, int, list[int]]:
    """Adaptive coordinate descent within ``ceiling`` ``(N, K)``; returns durations, J, the
    number of batched rounds and the skeletons still kept (:func:`prune` is applied before
    every round and at the end).

    Every round tries, for every skeleton still going, every real step changed by +-delta for
    every delta of :data:`DELTAS` in one batched pass, and takes the best single change, so the
    step size adapts round by round; a round without improvement ends the skeleton. (Moving to
    the winning delta for good was tried: one small winning change early froze out the large
    ones, and ASV ``obstacle_field`` ran into the round cap at J 23.5.) The per-step cost on this
    CPU is overhead, nearly flat in batch, so trying all deltas at once costs little."""
    max_rounds = MAX_CD_ROUNDS if max_rounds is None else max_rounds
    N = dur.shape[0]
    going = [True] * N  # False: a round brought no improvement
    alive = list(range(N))
    rounds = 0

    while rounds < max_rounds:
        alive = kept(J, alive)
        act = [i for i in alive if going[i]]
        if not act:
            break
        rounds += 1
        # Per skeleton: its current durations (the root every perturbation shares its ticks
        # with up to the changed step's end), then every step changed by every +-delta.
        cands, owners, roots, counts = [], [], [], []
        for i in act:
            n = lengths[i]  # padded steps stay 0: they are never moved
            cands += [dur[i][None], single_step_moves(dur[i], n, ceiling[i])]
            count = 1 + 2 * n * len(DELTAS)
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
    return dur, J, rounds, kept(J, alive)


def central_gradient(
    ev: PlanEvaluator,
    macro_idx: Tensor,
    dur: Tensor,
    mask: Tensor,
    ceiling: Tensor | None = None,
    eps: float = FD_EPS,
) -> tuple[Tensor, Tensor]:
    """J ``(N,)`` at ``dur`` ``(N, K)`` and its gradient ``(N, K)`` (s^-1 units of J), by central
    differences of every real step (one-sided at 0 and at ``ceiling`` ``(N, K)``), all in one
    batched no-grad rollout of ``N (2K + 1)``."""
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
    iters: int | None = None,
    lr: float = ADAM_LR,
    grad: str = "central",
    patience: int | None = None,
) -> tuple[Tensor, Tensor, int]:
    """Adam on all durations (projected into ``[0, ceiling]``, ``(N, K)``, default unbounded)
    through the surrogate; keeps each skeleton's best iterate. Returns durations ``(N, K)``, J
    ``(N,)`` and the number of batched passes run.

    ``grad``: ``"central"`` (batched central differences, one no-grad rollout per iteration) or
    ``"autograd"`` (reverse mode through the rollout). ``patience``: stop after that many
    iterates in a row that improve no skeleton (default :data:`ADAM_PATIENCE`; ``iters`` or more
    runs every iteration)."""
    if grad not in ("central", "autograd"):
        raise ValueError(f"unknown gradient mode {grad!r}")
    iters = ADAM_ITERS if iters is None else iters
    patience = ADAM_PATIENCE if patience is None else patience
    mask = _mask(Batch(macro_idx, dur), lengths).to(dur.dtype)
    ceiling = torch.full_like(dur, torch.inf) if ceiling is None else ceiling
    p = dur.clone().requires_grad_(True)
    opt = torch.optim.Adam([p], lr=lr)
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
            cost, g = central_gradient(ev, macro_idx, d.detach(), mask, ceiling)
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
    cd_rounds: int | None = None,
    adam_iters: int | None = None,
    adam_patience: int | None = None,
) -> OptimizeResult:
    """Run phases 1..``phases`` on every skeleton of ``nominal`` at once. ``cd_rounds`` and
    ``adam_iters`` cap phases 2 and 3 (defaults :data:`MAX_CD_ROUNDS`, :data:`ADAM_ITERS`);
    ``adam_patience`` stops phase 3 early (default :data:`ADAM_PATIENCE`)."""
    adam_iters = ADAM_ITERS if adam_iters is None else adam_iters
    info: list[PhaseInfo] = []

    def record(name: str, J: Tensor, n: int, n_eval: int, t0: float, r0: int) -> None:
        info.append(
            PhaseInfo(name, float(J.min()), n, n_eval, ev.n_rollouts - r0, time.perf_counter() - t0)
        )
        if progress:
            progress(name, float(J.min()))

    t0, r0 = time.perf_counter(), ev.n_rollouts
    ceiling = ceilings(nominal.durations, ev.max_step_s)  # (N, K)
    dur, J = phase1(ev, nominal, ceiling)
    N = len(lengths)
    record("uniform_scale", J, N, 1, t0, r0)
    keep = prune(J)  # skeleton indices still optimized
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
            max_rounds=cd_rounds,
        )
        dur[keep], J[keep] = d, j
        record("coordinate_descent", J, len(keep), rounds, t0, r0)
        keep = keep[alive]
    if phases >= 3:
        t0, r0 = time.perf_counter(), ev.n_rollouts
        keep = torch.tensor(refined(J, keep.tolist()), dtype=torch.long)
        lens = [lengths[i] for i in keep.tolist()]
        d, j, passes = phase3(
            ev,
            nominal.macro_idx[keep],
            dur[keep],
            J[keep],
            lens,
            ceiling[keep],
            iters=adam_iters,
            patience=adam_patience,
        )
        dur[keep], J[keep] = d, j
        record("adam", J, len(keep), passes, t0, r0)
    return OptimizeResult(dur.detach(), J.detach(), int(J.argmin()), info)


def kept(J: Tensor, idx: list[int]) -> list[int]:
    """The skeletons of ``idx`` that :func:`prune` keeps at costs ``J`` ``(N,)``."""
    keep = set(prune(J).tolist())
    return [i for i in idx if i in keep]


def refined(J: Tensor, idx: list[int]) -> list[int]:
    """The skeletons of ``idx`` that phase 3 refines: J within :data:`REFINE_RATIO` of the best
    of all ``J`` ``(N,)``."""
    limit = REFINE_RATIO * float(J.min())
    return [i for i in idx if float(J[i]) <= limit]


def prune(J: Tensor) -> Tensor:
    """Indices ``(n,)`` of the skeletons whose phase-1 J ``(N,)`` lets them go on to phases 2-3."""
    return (PRUNE_RATIO * J.min() + PRUNE_SLACK >= J).nonzero().squeeze(-1)
