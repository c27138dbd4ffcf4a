"""The skeleton characterization (``wmplan bench --suite skeletons``): what an LLM answers for
the planning prompt, with and without the schema forced, and what the optimizer makes of it.

Trial ``t`` of a platform asks about mission ``t mod M`` of its benchmark missions followed by
as many generated ones (``services.scenarios.generated``), once under the skeleton schema (as
plans ask) and once with no schema. A valid answer parses, uses only the platform's macros,
has no sway on the ASV and sane durations (:func:`parse_skeleton`). Each distinct valid
constrained skeleton of a mission is then planned beside the geometric candidates
(``gradient``, a draft budget): whether the optimizer keeps it, and its J over the best
geometric candidate's.
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Callable
from dataclasses import replace

from services.domain import Mission, Skeleton
from services.llm.base import ChatLLM, LLMUnavailable
from services.planning.llm_skeleton import SkeletonRejected, build_prompt, parse_skeleton, schema
from services.planning.optimizer import DEFAULT
from services.planning.planner import LLMOutcome, plan_mission

LATERAL = {"turn_left": "L", "sway_left": "L", "turn_right": "R", "sway_right": "R"}
DRAFT = replace(DEFAULT, max_cd_rounds=2, adam_iters=1)  # enough to rank candidates


def topology(macros: list[str]) -> str:
    """direct (no turn or sway), detour_left / detour_right (one side, then at most one move
    back), multi_turn (the side changes more than once)."""
    sides = [LATERAL[m] for m in macros if m in LATERAL]
    runs = [s for i, s in enumerate(sides) if i == 0 or s != sides[i - 1]]
    if not runs:
        return "direct"
    if len(runs) <= 2:
        return "detour_left" if runs[0] == "L" else "detour_right"
    return "multi_turn"


def _ask(client: ChatLLM, m: Mission, constrained: bool) -> dict:
    system, user = build_prompt(m)
    try:
        reply = client.chat_json(system, user, schema(m.platform) if constrained else None)
    except LLMUnavailable as exc:
        return {"valid": False, "reason": f"unavailable: {exc}", "latency_s": None}
    try:
        sk = parse_skeleton(reply.content, m.platform)
    except SkeletonRejected as exc:
        return {"valid": False, "reason": str(exc).split(":")[0], "latency_s": reply.latency_s}
    return {"valid": True, "skeleton": sk, "latency_s": reply.latency_s, "model": reply.model}


def _share(n: int, d: int) -> float | None:
    return round(n / d, 3) if d else None


def _seconds(xs: list[float]) -> dict:
    if not xs:
        return {}
    q = statistics.quantiles(xs, n=20) if len(xs) > 1 else [xs[0]] * 19
    return {"p50": round(statistics.median(xs), 2), "p95": round(q[18], 2)}


def characterize_platform(
    client_for: Callable[[int], ChatLLM],
    missions: list[Mission],
    model,
    trials: int,
    progress: Callable[[str], None] = lambda s: None,
) -> dict:
    """``client_for(t)``: the client of trial ``t`` (a local model's sampling seed varies with
    it); ``model``: the surrogate the skeletons are planned with."""
    rows = []
    for t in range(trials):
        m = missions[t % len(missions)]
        client = client_for(t)
        rows.append({"mission": m, "on": _ask(client, m, True), "off": _ask(client, m, False)})
        if (t + 1) % 10 == 0 or t + 1 == trials:
            progress(f"{m.platform}: {t + 1}/{trials} trials")
    valid = [r for r in rows if r["on"]["valid"]]
    kept, ratios, planned = 0, [], {}
    for r in valid:
        key = (r["mission"].name, tuple(r["on"]["skeleton"].macros))
        if key not in planned:
            planned[key] = _plan(r["mission"], r["on"]["skeleton"], model)
        k, ratio = planned[key]
        kept += k
        if ratio is not None:
            ratios.append(ratio)
    off_reasons = Counter(r["off"]["reason"] for r in rows if not r["off"]["valid"])
    on_reasons = Counter(r["on"]["reason"] for r in rows if not r["on"]["valid"])
    return {
        "trials": trials,
        "missions": len(missions),
        "valid_constrained": _share(len(valid), trials),
        "valid_unconstrained": _share(sum(r["off"]["valid"] for r in rows), trials),
        "constrained_failures": dict(on_reasons),
        "unconstrained_failures": dict(off_reasons),
        "topology": dict(Counter(topology(r["on"]["skeleton"].macros) for r in valid)),
        "steps_median": statistics.median(len(r["on"]["skeleton"].steps) for r in valid)
        if valid
        else None,
        "distinct_skeletons": len(planned),
        "kept_by_optimizer": _share(kept, len(valid)),
        "J_over_best_geometric_median": round(statistics.median(ratios), 3) if ratios else None,
        "seconds_per_call_constrained": _seconds(
            [r["on"]["latency_s"] for r in rows if r["on"]["latency_s"] is not None]
        ),
        "seconds_per_call_unconstrained": _seconds(
            [r["off"]["latency_s"] for r in rows if r["off"]["latency_s"] is not None]
        ),
    }


def _plan(m: Mission, sk: Skeleton, model) -> tuple[int, float | None]:
    """(1 if the optimizer keeps the LLM skeleton, J_llm / J of the best geometric one)."""
    res = plan_mission(m, "gradient", model, llm=LLMOutcome("ok", sk), params=DRAFT)
    j_llm = res.candidates[0]["J"]
    j_geo = min(c["J"] for c in res.candidates[1:])
    return int(res.skeleton.source == "llm"), (j_llm / j_geo if j_geo > 0 else None)
