"""Plan and replan latency of the batched planner, and its speed-up over the sequential
reference (the paper's Algorithm 1, one rollout at a time) at equal cost quality.

- ``plan_latency``: ``gradient`` planner on every benchmark mission (geometric candidates, no
  LLM: the LLM call is not ours to time), full phase budgets; compiled, after one untimed
  warm-up plan per platform (compilation is a process start-up cost, not a plan's).
- ``replan_latency``: one replan per mission after its first step, from the plan's predicted
  state there displaced by a seeded 0.3 m error.
- ``reference_comparison``: batched vs sequential optimizer on the same skeletons, start state and
  budget (phases 1-2 with a capped round count: the reference needs one rollout per candidate,
  ~1 s each, so a full budget would take hours), speed-up and J ratio.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import torch

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.planning import optimizer
from services.planning.engine import PlanEvaluator, pad
from services.planning.geometric import geometric_candidates
from services.planning.planner import plan_mission, start_state, warm_up_compiled
from services.planning.reference import optimize_reference
from services.planning.replan import replan
from services.scenarios import all_missions

Log = Callable[[str], None]


def _p50(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


def plan_and_replan_latency(
    models: dict[str, HybridSurrogate], compiled: bool, seed: int = 0, log: Log | None = None
) -> dict:
    """``{"plan_latency_s": {"p50", "missions"}, "replan_latency_s": {...}}`` over every
    benchmark mission of the platforms in ``models``."""
    g = torch.Generator().manual_seed(seed)
    plans, replans = [], []
    for platform, model in models.items():
        if compiled:  # untimed: the first plan of a process compiles (the service does it at start)
            warm_up_compiled(model, platform)
        for m in all_missions(platform):
            res = plan_mission(m, "gradient", model, compiled=compiled)
            plans.append(
                {"platform": platform, "mission": m.name, "s": res.plan_time_s, "J": res.J}
            )
            steps = res.skeleton.steps
            if len(steps) < 2:
                continue
            ev = PlanEvaluator(model, m, start_state(model, m), compiled=compiled)
            ms = macro_set(platform)
            first = pad([[ms.index(steps[0].macro)]], [[steps[0].duration]], ev.dtype)
            ev.settle_s = 0.0
            with torch.no_grad():
                traj, T = ev.rollout(first)
            x = traj[0, min(T, round(steps[0].duration / model.dt))].clone()
            x[:2] += 0.3 * torch.randn(2, generator=g, dtype=x.dtype)  # a navigation error
            t0 = time.perf_counter()
            dec = replan(
                model,
                m,
                [s.macro for s in steps[1:]],
                [s.duration for s in steps[1:]],
                x,
                compiled=compiled,
            )
            replans.append(
                {
                    "platform": platform,
                    "mission": m.name,
                    "s": time.perf_counter() - t0,
                    "accepted": dec.accepted,
                }
            )
            if log:
                log(
                    f"{platform} {m.name}: plan {res.plan_time_s:.1f} s, replan "
                    f"{replans[-1]['s']:.2f} s"
                )
    return {
        "plan_latency_s": {"p50": _p50([p["s"] for p in plans]), "missions": plans},
        "replan_latency_s": {"p50": _p50([r["s"] for r in replans]), "missions": replans},
    }


def reference_comparison(
    models: dict[str, HybridSurrogate],
    missions: tuple[str, ...] = ("straight_line",),
    cd_rounds: int = 3,
    log: Log | None = None,
) -> dict:
    """Batched vs sequential optimizer (phases 1-2, ``cd_rounds`` rounds) on the same missions.
    Returns ``speedup_vs_reference`` (reference wall / batched wall, summed over missions) and
    ``j_ratio_vs_reference`` (the worst batched J / reference J)."""
    params = replace(optimizer.DEFAULT, max_cd_rounds=cd_rounds)  # the same for both
    rows = []
    for platform, model in models.items():
        for m in all_missions(platform):
            if m.name not in missions:
                continue
            sks = geometric_candidates(m)
            ms = macro_set(platform)
            idx = [[ms.index(s.macro) for s in sk.steps] for sk in sks]
            nominal = [sk.durations for sk in sks]
            x0 = start_state(model, m)
            ev = PlanEvaluator(model, m, x0)
            t0 = time.perf_counter()
            res = optimizer.optimize(
                ev, pad(idx, nominal, ev.dtype), [len(i) for i in idx], 2, params=params
            )
            t_batched = time.perf_counter() - t0
            ev_ref = PlanEvaluator(model, m, x0)
            t0 = time.perf_counter()
            _, _, J_ref = optimize_reference(ev_ref, idx, nominal, 2, params)
            t_ref = time.perf_counter() - t0
            rows.append(
                {
                    "platform": platform,
                    "mission": m.name,
                    "batched_s": t_batched,
                    "reference_s": t_ref,
                    "J_batched": res.best_J,
                    "J_reference": J_ref,
                    "rollouts_batched": ev.n_rollouts,
                    "rescored_batched": ev.n_rescored,
                    "rollouts_reference": ev_ref.n_rollouts,
                }
            )
            if log:
                log(
                    f"{platform} {m.name}: batched {t_batched:.1f} s vs reference "
                    f"{t_ref:.1f} s, J {res.best_J:.4f} vs {J_ref:.4f}"
                )
    return {
        "speedup_vs_reference": sum(r["reference_s"] for r in rows)
        / max(1e-9, sum(r["batched_s"] for r in rows)),
        "j_ratio_vs_reference": max(r["J_batched"] / r["J_reference"] for r in rows),
        "reference_budget": {"phases": 2, "cd_rounds": cd_rounds},
        "reference_missions": rows,
    }
