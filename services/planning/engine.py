"""Batched, differentiable evaluation of skeleton durations through the world model.

A batch holds ``B`` candidates, each a padded skeleton of ``K`` macros with durations. Durations
enter the rollout differentiably: the command held during planning step ``[t0, t0 + dt)`` is the
coverage-weighted mix ``sum_k w_k cmd_k`` with ``w_k = |[s_k, e_k) & [t0, t0 + dt)| / dt``, the
exact zero-order-hold average, whose derivative with respect to a step's start and end is
non-zero on the step where the switch happens. After the plan ends the vehicle holds
``stabilize``; the cost is read ``settle_s`` later, interpolated between planning steps.
One tensor op sequence per time step serves every candidate.

A planning step is a control tick: the vehicle takes one command per ``dt`` (0.1 s, 10 Hz) and
the executor sends the same mixed command on a tick where a step ends (:func:`tick_commands`).
Switching at the exact instant instead is a different input: the T200 curve is quadratic in
the command, so a 0.05 s step at full command gives twice the impulse of a half-weighted 0.1 s
tick, and the optimizer used such short steps to place the AUV (AUV ``slalom``: predicted
0.01 m, exact switching 1.5 m off, the tick commands 0.01 m).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import Tensor

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.cost import CostTerms, collision_field_components, plan_cost

SETTLE_S = 3.0  # s after the last step at which the goal distance is measured


@dataclass
class Batch:
    """Padded candidates: ``macro_idx`` ``(B, K)`` long, ``durations`` ``(B, K)`` s, padded
    steps have duration 0 (they do nothing)."""

    macro_idx: Tensor
    durations: Tensor


class PlanEvaluator:
    """Scores candidate durations for one mission from one start state.

    Args:
        model: the platform's surrogate (float32 is fine for planning).
        mission: goal, planner boxes, environment.
        x0: ``(S,)`` start state.
        settle_s: hold time after the plan before the goal distance is read.
        compiled: compiled rollouts (``HybridSurrogate.scan_rollout``; the per-step
            ``compiled_step`` where a gradient is asked for) and compiled tick commands and
            cost (:func:`_compiled`).
    """

    def __init__(
        self,
        model: HybridSurrogate,
        mission: Mission,
        x0: Tensor,
        settle_s: float = SETTLE_S,
        compiled: bool = False,
    ) -> None:
        self.model = model
        self.mission = mission
        self.dtype = model.feat_mean.dtype
        self.x0 = x0.to(self.dtype)
        self.dt = model.dt
        self.settle_s = settle_s
        self.compiled = compiled
        # longest macro step the model is validated for (None: any); see optimizer.ceilings
        self.max_step_s: float | None = model.max_step_s
        ms = macro_set(mission.platform)
        self.commands = ms.commands(self.dtype)  # (n_macros, A)
        self.hold = self.commands[ms.index("stabilize")]
        self.goal = torch.tensor(mission.goal, dtype=self.dtype)
        D = mission.dim
        self.centers = torch.tensor([b.center for b in mission.boxes], dtype=self.dtype).reshape(
            -1, D
        )
        self.halves = torch.tensor([b.half for b in mission.boxes], dtype=self.dtype).reshape(-1, D)
        self.forcing = mission.environment.dynamics().forcing(self.dtype)
        self.n_rollouts = 0  # candidates evaluated (for perf reporting)
        self.rollout_s = 0.0  # wall time inside the world model's rollouts (for perf reporting)
        self.n_rescored = 0  # of those, incumbents re-scored as shared-prefix roots (phase 2)

    def _fast(self, B: int) -> bool:
        """Use the compiled helpers (:func:`_compiled`): compiled, no gradient wanted, and a
        batch of two or more (dynamo specializes size-1 dimensions: one more graph)."""
        return self.compiled and B > 1 and not torch.is_grad_enabled()

    def actions(self, batch: Batch, T: int) -> Tensor:
        """Command sequence ``(B, T, A)`` for the batch's (differentiable) durations."""
        if self._fast(batch.durations.shape[0]):  # fresh tensors: views would be guarded on
            return _compiled(tick_commands_of)(
                self.commands,
                self.hold,
                batch.macro_idx.clone(),
                batch.durations.clone(),
                T,
                self.dt,
            )
        return tick_commands_of(
            self.commands, self.hold, batch.macro_idx, batch.durations, T, self.dt
        )

    def horizon(self, batch: Batch) -> int:
        total = batch.durations.detach().clamp(min=0.0).sum(-1).max().item()
        return max(1, math.ceil((total + self.settle_s) / self.dt) + 1)

    def rollout(
        self,
        batch: Batch,
        base: Tensor | None = None,
        keep: tuple[int, ...] | None = None,
        components: bool = False,
        x0: Tensor | None = None,
        forcing: Tensor | None = None,
    ) -> tuple[Tensor, int]:
        """Predicted states ``(B, T + 1, S)`` (or the ``keep`` components; ``(K, T + 1, B)``
        with ``components``) and ``T``. With ``base`` ``(B,)`` (each candidate's parent, a root
        with ``base[r] == r`` and the same start and forcing), ticks a candidate shares with its
        parent are simulated once (``HybridSurrogate.rollout_shared``): same result, less work.
        ``x0`` ``(B, S)`` / ``forcing`` ``(B, FORCING_DIM)``: per-candidate starts and forcing
        (default the evaluator's own, :mod:`services.planning.robust` passes scenarios)."""
        T = self.horizon(batch)
        acts = self.actions(batch, T)
        B = acts.shape[0]
        x0 = self.x0.expand(B, -1) if x0 is None else x0
        forcing = self.forcing if forcing is None else forcing
        self.n_rollouts += B
        t0 = time.perf_counter()
        if base is not None:
            traj = self.model.rollout_shared(
                x0, acts, forcing, base, compiled=self.compiled, keep=keep, components=components
            )
        else:
            traj = self.model.rollout(
                x0, acts, forcing, compiled=self.compiled, keep=keep, components=components
            )
        self.rollout_s += time.perf_counter() - t0
        return traj, T

    def evaluate(self, batch: Batch, base: Tensor | None = None) -> CostTerms:
        """Cost terms ``(B,)`` of every candidate (differentiable in ``batch.durations``);
        ``base`` as in :meth:`rollout`."""
        pos = tuple(self.model.vehicle.pos_idx)
        P, _ = self.rollout(batch, base, keep=pos, components=True)  # (D, T + 1, B)
        return self.score(P, batch)

    def score(self, P: Tensor, batch: Batch) -> CostTerms:
        """Cost terms ``(B,)`` of the batch's predicted positions ``P`` ``(D, T + 1, B)``
        (component-major, as :meth:`rollout` gives them with ``components``)."""
        t_eval = (batch.durations.clamp(min=0.0).sum(-1) + self.settle_s) / self.dt  # (B,)
        if self._fast(P.shape[2]):  # contiguous: the compiled graph is guarded on strides
            terms = _compiled(score_positions)(
                P.contiguous(), t_eval, self.goal, self.centers, self.halves
            )
        else:
            terms = score_positions(P, t_eval, self.goal, self.centers, self.halves)
        return plan_cost(*terms)


def evaluate_many(
    items: list[tuple[PlanEvaluator, Batch, Tensor | None]],
) -> list[CostTerms]:
    """:meth:`PlanEvaluator.evaluate` of several problems (one evaluator, batch and ``base`` each;
    different missions, starts and forcing, one model) in ONE batched rollout to the longest
    horizon. The rollout is per-op-overhead bound, so eight small problems cost about what one
    does. Each problem's terms equal its own ``evaluate`` up to float rounding (rows are
    independent; a longer horizon only appends ticks its cost never reads)."""
    if len(items) == 1:
        ev, batch, base = items[0]
        return [ev.evaluate(batch, base)]
    model = items[0][0].model
    if any(ev.model is not model for ev, _, _ in items):
        raise ValueError("evaluate_many: every problem must use the same model")
    T = max(ev.horizon(b) for ev, b, _ in items)
    acts, x0, forcing, bases, offset = [], [], [], [], 0
    for ev, batch, base in items:
        n = batch.durations.shape[0]
        acts.append(ev.actions(batch, T))
        x0.append(ev.x0.expand(n, -1))
        forcing.append(ev.forcing.expand(n, -1))
        bases.append(offset + (torch.arange(n) if base is None else base))
        ev.n_rollouts += n
        offset += n
    pos = tuple(model.vehicle.pos_idx)
    compiled = items[0][0].compiled
    P = model.rollout_shared(
        torch.cat(x0),
        torch.cat(acts),
        torch.cat(forcing),
        torch.cat(bases),
        compiled=compiled,
        keep=pos,
        components=True,
    )  # (D, T + 1, B)
    out, offset = [], 0
    for ev, batch, _ in items:
        n = batch.durations.shape[0]
        out.append(ev.score(P[:, : ev.horizon(batch) + 1, offset : offset + n], batch))
        offset += n
    return out


def score_positions(
    P: Tensor,
    t_eval: Tensor,
    goal: Tensor,
    centers: Tensor,
    halves: Tensor,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The cost terms of predicted positions ``P`` ``(D, T + 1, B)`` (component-major, as
    ``HybridSurrogate.rollout(..., components=True)`` gives them) read at tick ``t_eval``
    ``(B,)`` (fractional, interpolated; the path and the collision sum stop there): goal
    distance, path length, collision sum ``(B,)`` and final position ``(B, D)``."""
    T = P.shape[1] - 1
    t_eval = t_eval.clamp(max=T - 1e-6)
    i = t_eval.floor().long()
    frac = t_eval - i.to(P.dtype)  # (B,)
    ar = torch.arange(P.shape[2])
    final = P[:, i, ar] * (1 - frac) + P[:, i + 1, ar] * frac  # (D, B)
    d_goal = (final - goal[:, None]).norm(dim=0)
    steps = torch.arange(T, dtype=P.dtype)
    m = (t_eval - steps[:, None]).clamp(0.0, 1.0)  # (T, B) share of segment t used
    seg = (P[:, 1:] - P[:, :-1]).norm(dim=0)  # (T, B)
    path = (seg * m).sum(0)
    coll = (collision_field_components(P[:, 1:], centers, halves) * m).sum(0)
    return d_goal, path, coll, final.T


_COMPILED: dict = {}
# Inductor sums more than this many float32 terms with a different (chunked) kernel, and guards
# a graph on which side of it the reduction size lies (``need_use_acc_helper`` in its C++
# backend): a plan longer than 4096 ticks would compile the cost once more.
_ACC_CHUNK = 4096


def warm_up_cost(dim: int, dtype: torch.dtype) -> None:
    """Compile every graph of the compiled cost (:func:`score_positions`) a plan may need, for
    positions of ``dim`` components, so that none compiles inside a timed plan: a symbolic box
    count, zero boxes and one box (dynamo specializes sizes 0 and 1), each for horizons up to
    :data:`_ACC_CHUNK` ticks and beyond.

    The first call traces with a box count that equals no other size (``dim + 2`` boxes, 37
    candidates): dynamo gives equal sizes one symbol, so a first mission with ``dim`` boxes
    would specialize the graph to that count (measured: ASV 2 boxes, then 4, recompiled in the
    first plan of obstacle_field: its phase 1 took 7.8 s instead of 0.17 s)."""
    f = _compiled(score_positions)
    B = 37
    with torch.no_grad():
        for boxes in (dim + 2, 0, 1):
            for T in (300, _ACC_CHUNK + 100):
                f(
                    torch.zeros(dim, T + 1, B, dtype=dtype),
                    torch.full((B,), T / 2, dtype=dtype),
                    torch.zeros(dim, dtype=dtype),
                    torch.zeros(boxes, dim, dtype=dtype),
                    torch.ones(boxes, dim, dtype=dtype),
                )


# Graphs of the compiled cost a process may hold: per position dimension (2 for the ASV, 3 for
# the AUV: dynamo specializes it), a symbolic box count, zero and one box, each either side of
# _ACC_CHUNK (:func:`warm_up_cost`). Past dynamo's default limit of 8 graphs per function it
# runs new shapes eager, silently: warming up the ASV and then the AUV left the AUV's zero-box
# missions (straight_line, diagonal_descent) on the eager cost.
_COST_GRAPHS = 2 * 3 * 2


def _allow_recompiles(n: int) -> None:
    """Raise dynamo's per-function graph limit to at least ``n`` (``recompile_limit``, named
    ``cache_size_limit`` before torch 2.7)."""
    cfg = torch._dynamo.config
    name = "recompile_limit" if hasattr(cfg, "recompile_limit") else "cache_size_limit"
    setattr(cfg, name, max(getattr(cfg, name), n))


def _compiled(fn):
    """``fn`` under ``torch.compile`` (dynamic shapes), built once per process: the tick
    commands and the cost are a few element-wise passes over ``(B, T, A)`` and ``(B, T, O)``
    tensors, which eager torch runs as one memory-bound op each (ASV obstacle_field, compiled
    rollouts: 3.2 s of a 13.6 s plan in ``tick_commands``, 2.1 s in ``collision_field``, when
    the tick commands still weighted every step at every tick; the sparse ones compiled: 12.7
    vs 27.6 ms eager at 540 x 20 steps x 2400 ticks)."""
    if fn not in _COMPILED:
        _allow_recompiles(_COST_GRAPHS)
        _COMPILED[fn] = torch.compile(fn, dynamic=True)
    return _COMPILED[fn]


def tick_commands(commands: Tensor, hold: Tensor, batch: Batch, T: int, dt: float) -> Tensor:
    """The command of each control tick ``(B, T, A)``: tick ``[t, t + dt)`` holds the
    coverage-weighted mix of the macros active in it (``commands`` ``(n_macros, A)``), and
    ``hold`` ``(A,)`` for the share after the plan. The planner rolls these out and the executor
    (``evaluate.execute``) sends exactly these, one per tick: a plan means one thing to both."""
    return tick_commands_of(commands, hold, batch.macro_idx, batch.durations, T, dt)


def tick_commands_of(
    commands: Tensor, hold: Tensor, macro_idx: Tensor, durations: Tensor, T: int, dt: float
) -> Tensor:
    """:func:`tick_commands` on the batch's tensors (``macro_idx``, ``durations`` ``(B, K)``).

    A tick inside one step holds that step's command (one row lookup per tick); only the ticks
    a step may end in (the tick of each step end and its two neighbours, so float rounding of
    ``end / dt`` cannot hide one) take the coverage-weighted mix, over ``(B, 3K, K)`` weights.
    Same commands as weighting all ``K`` steps at every tick (a test checks it), without the
    ``(B, K, T)`` weights: compiled, 3-6x faster at planning batch sizes (540 candidates x 20
    steps x 2400 ticks x 2 commands: 73 -> 13 ms; 500 x 12 x 3400 x 8: 99 -> 33 ms), and the
    gradient with respect to the durations lives on those mixed ticks either way."""
    d = durations.clamp(min=0.0)
    ends = d.cumsum(-1)
    starts = ends - d
    B, K = d.shape
    cmds = commands.to(d.dtype)[macro_idx]  # (B, K, A)
    A = cmds.shape[-1]
    hold = hold.to(d.dtype)
    steps = torch.cat((cmds, hold.expand(B, 1, A)), 1).reshape(B * (K + 1), A)  # K: after the plan
    t0 = torch.arange(T, dtype=d.dtype) * dt  # (T,)
    inside = torch.searchsorted(ends, t0.expand(B, T).contiguous(), right=True)  # (B, T) step
    out = steps.index_select(0, (inside + (K + 1) * torch.arange(B)[:, None]).reshape(-1))
    c = (ends.detach() / dt).floor().long()
    tk = torch.cat((c - 1, c, c + 1), 1).clamp(0, T - 1).sort(1).values  # (B, 3K) mixed ticks
    tk0 = (tk.to(d.dtype) * dt).unsqueeze(-1)  # (B, 3K, 1) their start times
    lo = torch.maximum(starts.unsqueeze(1), tk0)  # (B, 3K, K)
    hi = torch.minimum(ends.unsqueeze(1), tk0 + dt)
    w = (hi - lo).clamp(min=0.0) / dt
    rest = (1.0 - w.sum(-1)).clamp(min=0.0).unsqueeze(-1)  # (B, 3K, 1)
    mixed = torch.einsum("bjk,bka->bja", w, cmds) + rest * hold
    # A tick listed twice gets one value; only one copy may carry the gradient (scatter's
    # backward hands every copy the tick's gradient).
    again = torch.cat((torch.zeros_like(tk[:, :1], dtype=torch.bool), tk[:, 1:] == tk[:, :-1]), 1)
    mixed = torch.where(again.unsqueeze(-1), mixed.detach(), mixed)
    return out.reshape(B, T, A).scatter(1, tk.unsqueeze(-1).expand(-1, -1, A), mixed)


def pad(skeleton_idx: list[list[int]], durations: list[list[float]], dtype: torch.dtype) -> Batch:
    """Stack skeletons of different lengths into a :class:`Batch` (zero-duration padding)."""
    K = max(len(s) for s in skeleton_idx)
    idx = torch.zeros(len(skeleton_idx), K, dtype=torch.long)
    dur = torch.zeros(len(skeleton_idx), K, dtype=dtype)
    for b, (s, d) in enumerate(zip(skeleton_idx, durations, strict=True)):
        idx[b, : len(s)] = torch.tensor(s)
        dur[b, : len(d)] = torch.tensor(d, dtype=dtype)
    return Batch(idx, dur)
