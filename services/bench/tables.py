"""``wmplan bench``: the paper's planning table (Coll.-Free, Goal Reach, Dist, Coll.) per platform
and planner, from trials executed in the truth simulator.

Each (mission, planner) is planned once from the nominal start (the LLM, if any, is asked once
per mission and its outcome shared by all planners; ``grad_mpc`` rows reuse the ``gradient``
plan they start from), then executed for ``trials`` seeds, all seeds in one lockstep batch
(:func:`services.planning.evaluate.execute_trials`); seeds are ``base_seed + trial`` and are
printed in the output.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

from models.sim.hulls import perturbed_hull
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.evaluate import DISTURBANCES, GOAL_RADIUS_M, execute_trials
from services.planning.planner import PLANNERS, LLMOutcome, plan_mission

Log = Callable[[str], None]
WITHIN_M = 1.5  # the looser reach column: a vessel this close finishes by hand or by one nudge
# Bench rows: the planners, plus grad_mpc's plan replanned without the trust-region guard (the
# guard ablation), and replanned from measured telemetry only (the vessel reports what it
# measures; the internal states are estimated), so each prints beside grad_mpc in one table.
NO_GUARD = "grad_mpc_noguard"
MEASURED = "grad_mpc_measured"
BENCH_PLANNERS = (*PLANNERS, NO_GUARD, MEASURED)
MPC = ("grad_mpc", NO_GUARD, MEASURED)
# grad_mpc starts from exactly the gradient planner's plan (phases 1-3, then replans while it
# executes), so a bench plans it once for all three rows.
PLAN_OF = dict.fromkeys(MPC, "gradient")


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_bench(
    platform_models: dict[str, HybridSurrogate],
    missions: dict[str, list[Mission]],
    planners: list[str],
    trials: int,
    llm: Callable[[Mission], LLMOutcome] | None = None,
    base_seed: int = 0,
    compiled: bool = False,
    log: Log = _stderr,
    sim: str = "analytical",
    disturbances: tuple[str, ...] = DISTURBANCES,
    replan_search: str = "local",
    hulls: bool = False,
    report_s: float = 0.0,
) -> dict:
    """Plan and execute every (platform, mission, planner); returns the ``--json`` document.
    ``planners`` are :data:`BENCH_PLANNERS` (``grad_mpc_noguard``: ``grad_mpc``'s plan,
    replanned without the trust-region guard);
    ``disturbances``: which trial perturbations apply (``evaluate.trial_conditions``);
    ``replan_search``: the MPC rows' replan search (``replan.REPLAN_SEARCHES``); ``hulls``:
    trial seed s flies hull s of ``models.sim.hulls`` (hi-fi; one simulation per trial, since
    each has its own vehicle); ``report_s``: the MPC rows also replan that often inside steps."""
    mission_rows = []
    for platform, model in platform_models.items():
        for m in missions[platform]:
            outcome = llm(m) if llm else LLMOutcome()
            plans: dict = {}
            for planner in planners:
                base = PLAN_OF.get(planner, planner)
                if base not in plans:
                    plans[base] = plan_mission(m, base, model, llm=outcome, compiled=compiled)
                res = plans[base]
                mpc = planner in MPC
                guard = mpc and planner != NO_GUARD
                seeds = [base_seed + t for t in range(trials)]
                kw = dict(
                    model=model,
                    mpc=mpc,
                    compiled=compiled,
                    sim=sim,
                    use_guard=guard,
                    disturbances=disturbances,
                    replan_search=replan_search,
                    telemetry="measured" if planner == MEASURED else "state",
                    report_s=report_s,
                )
                if hulls:
                    results = [
                        execute_trials(
                            m, res.skeleton, [s], hull=perturbed_hull(platform, s), **kw
                        )[0]
                        for s in seeds
                    ]
                else:
                    results = execute_trials(m, res.skeleton, seeds, **kw)
                trials_out = []
                for seed, tr in zip(seeds, results, strict=True):
                    trials_out.append(
                        {
                            "seed": seed,
                            "d_goal_m": tr.d_goal_m,
                            "reached": tr.reached,
                            "collisions": tr.collisions,
                            "path_m": tr.path_m,
                            "energy_j": tr.energy_j,
                            "replans": len(tr.replans),
                            "replans_rejected": sum(not r["accepted"] for r in tr.replans),
                            "replans_collapsed": sum(r["collapsed"] for r in tr.replans),
                            "replan_min_ratio": _min_ratio(tr.replans),
                            "executed": tr.executed,
                            "end": tr.end,
                        }
                    )
                    log(
                        f"[bench] {platform} {m.name} {planner} seed {seed}: "
                        f"d_goal {tr.d_goal_m:.3f} m, collisions {tr.collisions}"
                    )
                mission_rows.append(
                    {
                        "platform": platform,
                        "mission": m.name,
                        "planner": planner,
                        "guard": guard,
                        "goal": list(m.goal),
                        "plan_time_s": res.plan_time_s,
                        "llm_status": res.llm["status"],
                        "durations_source": res.durations_source,
                        "steps": [s.model_dump() for s in res.skeleton.steps],
                        "predicted_path": res.predicted_path,
                        "trials": trials_out,
                    }
                )
    return {
        "sim": sim,
        "hulls": hulls,
        "report_s": report_s,
        "replan_search": replan_search,
        "disturbances": list(disturbances),
        "trials": trials,
        "seeds": [base_seed + t for t in range(trials)],
        "rows": aggregate(mission_rows),
        "missions": mission_rows,
    }


def _min_ratio(replans: list[dict]) -> float | None:
    """The smallest proposed / warm-start remaining total over a trial's replans (None without
    any): how close its replans came to the guard's collapse threshold."""
    ratios = [r["new_total_s"] / r["warm_total_s"] for r in replans if r["warm_total_s"] > 0]
    return min(ratios, default=None)


# The row keys :func:`bias_and_spread` adds, in the order ``table_md`` prints them.
SPLIT_KEYS = ("bias_m", "spread_m", "reach_if_unbiased")


def bias_and_spread(mission_rows: list[dict]) -> dict:
    """Splits a row's misses into what its plans get wrong on average and what the trials'
    randomness adds. Per mission: ``bias`` = the distance (m) from the goal to the mean of the
    trials' end points; each trial's ``spread`` = its end point's distance (m) to that mean.
    Returns ``bias_m`` (mean over missions), ``spread_m`` (mean over trials) and
    ``reach_if_unbiased``: the share of trials within the goal radius of their mission's mean
    end, i.e. the goal reach the same trials would score if every mission's mean end lay on
    the goal -- for an open-loop plan, the ceiling its disturbances leave (an estimate from N
    trials). All None where a row lacks end points (results from before they were recorded)."""
    if not all("goal" in r and all(t.get("end") for t in r["trials"]) for r in mission_rows):
        return dict.fromkeys(SPLIT_KEYS)
    biases, spreads = [], []
    for r in mission_rows:
        ends = [t["end"] for t in r["trials"]]
        mean = [statistics.fmean(axis) for axis in zip(*ends, strict=True)]
        biases.append(math.dist(mean, r["goal"]))
        spreads += [math.dist(e, mean) for e in ends]
    return {
        "bias_m": statistics.fmean(biases),
        "spread_m": statistics.fmean(spreads),
        "reach_if_unbiased": sum(s < GOAL_RADIUS_M for s in spreads) / len(spreads),
    }


def aggregate(mission_rows: list[dict]) -> list[dict]:
    """Per (platform, planner): collision-free share, goal reach, mean/std distance, collisions,
    and the split of the distance into bias and spread (:func:`bias_and_spread`)."""
    keys = sorted({(r["platform"], r["planner"]) for r in mission_rows})
    rows = []
    for platform, planner in keys:
        mine = [r for r in mission_rows if (r["platform"], r["planner"]) == (platform, planner)]
        ts = [t for r in mine for t in r["trials"]]
        d = [t["d_goal_m"] for t in ts]
        rows.append(
            {
                "platform": platform,
                "planner": planner,
                "collision_free": sum(t["collisions"] == 0 for t in ts) / len(ts),
                "goal_reach": sum(t["reached"] for t in ts) / len(ts),
                "within_1_5m": sum(t["d_goal_m"] <= WITHIN_M for t in ts) / len(ts),
                "dist_m": statistics.fmean(d),
                "dist_std_m": statistics.pstdev(d),
                "collisions": statistics.fmean(t["collisions"] for t in ts),
                **bias_and_spread(mine),
            }
        )
    return rows


SIM_TITLE = {"analytical": "Analytical-simulator", "hifi": "Hi-fi-simulator (GazeboSim stand-in)"}


def table_md(doc: dict) -> str:
    sim = SIM_TITLE.get(doc["sim"], doc["sim"])
    dist = ", ".join(doc.get("disturbances", DISTURBANCES)) or "none"
    search = doc.get("replan_search", "local")
    extra = ", a perturbed hull per trial" if doc.get("hulls") else ""
    if doc.get("report_s"):
        extra += f", MPC reports every {doc['report_s']:g} s inside steps"
    lines = [
        f"{sim} planning results (N = {doc['trials']} trials/mission, "
        f"seeds {doc['seeds']}, disturbances: {dist}, replan search: {search}{extra})",
        "",
        "| Platform | Planner | Coll.-Free | Goal Reach | Within 1.5 m | Dist. [m] | Coll. "
        "| Bias [m] | Spread [m] | Reach if unbiased |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        split = " | ".join(_num(r.get(k)) for k in SPLIT_KEYS)
        lines.append(
            f"| {r['platform']} | {r['planner']} | {r['collision_free']:.2f} | "
            f"{r['goal_reach']:.2f} | {_num(r.get('within_1_5m'))} | "
            f"{r['dist_m']:.2f} +- {r['dist_std_m']:.2f} | {r['collisions']:.1f} | {split} |"
        )
    return "\n".join(lines) + "\n" + SPLIT_NOTE


SPLIT_NOTE = (
    "\nBias: the mean end point's distance from the goal, averaged over missions; "
    "spread: each trial's distance from its mission's mean end point; reach if "
    "unbiased: the share of trials within the goal radius of that mean (the ceiling "
    "the trials' randomness leaves a plan that is right on average).\n"
)


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def write_outputs(doc: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / "table.md").write_text(table_md(doc))
