"""``wmplan perf --family N``: plan time on generated missions, cold and warm, with the plans'
executed goal distance, so what a user's missions get is tracked (the ten benchmark missions
are a fixed, small target to be fast on).

- cold: a fresh Python process (interpreter, torch import, checkpoint load, the step kernel
  from ``kernel_cache`` when given; compiled: the warm-up compile too) planning the family's
  first mission, wall time from spawn to answer: what the first request of a just-started
  service waits;
- warm: every mission of the family planned in this process after one untimed plan (compiled:
  after ``warm_up_compiled``), the plan's own ``plan_time_s``;
- rollout share: of the warm plans' time, the share inside the world model's rollouts (the
  rest is tick commands, cost, the optimizer's own Python and torch dispatch);
- executed: each plan flown open loop once in the truth simulator with no trial disturbances
  (the planner's quality alone), goal distance and collisions.

The ``gradient`` planner on geometric candidates: no LLM, whose latency is not ours to time.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from models.surrogate import HybridSurrogate
from services.planning.evaluate import execute
from services.planning.planner import plan_mission, warm_up_compiled
from services.scenarios.generated import generated_missions

Log = Callable[[str], None]


def quantile(xs: list[float], q: float) -> float:
    """The ``q`` quantile by linear interpolation between order statistics (nan if empty)."""
    if not xs:
        return float("nan")
    s = sorted(xs)
    pos = q * (len(s) - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def _summary(xs: list[float]) -> dict:
    return {"p50": quantile(xs, 0.5), "p95": quantile(xs, 0.95), "max": max(xs, default=math.nan)}


def cold_first_plan(
    platform: str, seed: int, compiled: bool, kernel_cache: Path | None = None
) -> dict:
    """Wall time (s) of a fresh process planning the family's first mission, and the plan's own
    time inside it."""
    cache = None if kernel_cache is None else str(kernel_cache)
    code = (
        "import json, sys; from services.bench.family import _first_plan; "
        f"print(json.dumps(_first_plan({platform!r}, {seed}, {compiled}, {cache!r})))"
    )
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=1800
    )
    wall = time.perf_counter() - t0
    return {"wall_s": wall, **json.loads(out.stdout.strip().splitlines()[-1])}


def _first_plan(platform: str, seed: int, compiled: bool, kernel_cache: str | None) -> dict:
    """In the fresh process of :func:`cold_first_plan`: load, (compile,) plan one mission."""
    from models.surrogate import kernels
    from models.surrogate.checkpoint import load

    model = load(platform)
    kernel = kernels.prepare(model, Path(kernel_cache), False) if kernel_cache else None
    t0 = time.perf_counter()
    if compiled:
        warm_up_compiled(model, platform)
    warm_up = time.perf_counter() - t0
    res = plan_mission(
        generated_missions(platform, 1, seed)[0], "gradient", model, compiled=compiled
    )
    return {"warm_up_s": warm_up, "plan_s": res.plan_time_s, "kernel": kernel}


def family_latency(
    models: dict[str, HybridSurrogate],
    n: int,
    seed: int,
    compiled: bool,
    cold: bool = True,
    log: Log | None = None,
    kernel_cache: Path | None = None,
) -> dict:
    """Per platform in ``models``: the cold first plan (``cold``), the warm plan times over
    ``n`` generated missions (``seed``) and their plans' executed goal distances. The models'
    rollouts run as they come (a step kernel attached or not); ``kernel_cache``: where the cold
    process finds its kernel (None: it runs eager)."""
    out = {}
    for platform, model in models.items():
        missions = generated_missions(platform, n, seed)
        first = cold_first_plan(platform, seed, compiled, kernel_cache) if cold else None
        if first and log:
            log(f"{platform}: a fresh process planned its first mission in {first['wall_s']:.1f} s")
        if compiled:
            warm_up_compiled(model, platform)
        plan_mission(missions[0], "gradient", model, compiled=compiled)  # untimed
        rows = []
        for m in missions:
            res = plan_mission(m, "gradient", model, compiled=compiled)
            trial = execute(m, res.skeleton, seed=0, model=model, disturbances=())
            rows.append(
                {
                    "mission": m.name,
                    "towers": len(m.boxes),
                    "plan_s": res.plan_time_s,
                    "rollout_s": res.rollout_s,
                    "d_goal_m": trial.d_goal_m,
                    "reached": trial.reached,
                    "collisions": trial.collisions,
                }
            )
            if log:
                log(
                    f"{platform} {m.name}: plan {res.plan_time_s:.2f} s, executed "
                    f"{trial.d_goal_m:.2f} m from the goal"
                )
        d = [r["d_goal_m"] for r in rows]
        out[platform] = {
            "rollouts": model.rollout_mode(compiled),
            "cold": first,
            "plan_s": _summary([r["plan_s"] for r in rows]),
            # of the warm plans' time, the share inside the world model's rollouts
            "rollout_share": sum(r["rollout_s"] for r in rows) / sum(r["plan_s"] for r in rows),
            "d_goal_m": {"mean": sum(d) / len(d), **_summary(d)},
            "reach": sum(r["reached"] for r in rows) / len(rows),
            "collisions": sum(r["collisions"] for r in rows),
            "missions": rows,
        }
    return {"family": {"n": n, "seed": seed, "compiled": compiled, "platforms": out}}
