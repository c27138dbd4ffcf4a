"""``wmplan plan | bench | perf``: one plan, the paper's table, the speed benchmark."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from app.cli.common import (
    ALL_DISTURBANCES,
    REPLAN_SEARCHES,
    command,
    llm_client,
    load_mission,
    log,
    planning_model,
    positive_int,
)
from app.cli.common import disturbances as parse_disturbances
from models.dynamics import PLATFORMS


def cmd_plan(args: argparse.Namespace) -> int:
    from services.planning.evaluate import execute
    from services.planning.planner import plan_mission

    mission = load_mission(args)
    model = planning_model(mission.platform, args.sim)
    say = log("plan")

    def progress(phase: str, best: float) -> None:
        say(f"{phase}: best J {best:.3f}")

    llm = None
    if not args.no_llm:
        from services.planning.llm_skeleton import llm_skeleton

        llm = llm_skeleton(mission, llm_client())  # the one LLM call of this mission
        if llm.status != "ok":
            print(
                f"[wmplan plan] LLM {llm.status}: {llm.detail.get('reason')}; planning on "
                "geometric candidates",
                file=sys.stderr,
            )
    res = plan_mission(
        mission, args.planner, model, llm=llm, compiled=args.compile, progress=progress
    )
    out = {"mission": mission.name, "platform": mission.platform, **res.as_dict()}
    if args.sim:
        trial = execute(
            mission,
            res.skeleton,
            seed=args.seed,
            model=model,
            mpc=args.planner == "grad_mpc",
            compiled=args.compile,
            sim=args.sim,
        )
        out["executed"] = {"sim": args.sim, "seed": args.seed, **trial.as_dict()}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"{mission.platform} {mission.name} -- planner {args.planner} "
        f"({res.plan_time_s:.1f} s, durations from {res.durations_source}, "
        f"LLM {res.llm['status']})"
    )
    for i, st in enumerate(res.skeleton.steps):
        print(f"  {i + 1:2d}. {st.macro:<14} {st.duration:7.2f} s")
    p = out["predicted"]
    print(
        f"  predicted: J {p['J']:.3f}, goal distance {p['d_goal_m']:.3f} m, "
        f"path {p['path_m']:.1f} m, collision field {p['collision']:.4f}"
    )
    for w in res.safety["warnings"]:
        print(f"  UNSAFE: {w}")
    if "executed" in out:
        e = out["executed"]
        print(
            f"  executed ({e['sim']}, seed {e['seed']}): goal distance {e['d_goal_m']:.3f} m, "
            f"reached {e['reached']}, collisions {e['collisions']}, path {e['path_m']:.1f} m, "
            f"energy {e['energy_j']:.0f} J"
        )
    return 0


# bench flags that define a run's table; a suite sets them all (services.bench.suites)
RUN_FLAGS = {
    "platform": "--platform",
    "planners": "--planners",
    "trials": "--trials",
    "sim": "--sim",
    "missions": "--missions",
    "disturbances": "--disturbances",
    "replan": "--replan",
    "boxes": "--boxes",
    "map_extras": "--map-extras",
}


def bench_runs(args: argparse.Namespace) -> tuple[str | None, list]:
    """The suite's name and its runs, or (None, the one run the flags describe)."""
    from services.bench.suites import SUITES, BenchRun
    from services.planning.planner import PLANNERS

    if args.suite:
        given = [
            flag for dest, flag in RUN_FLAGS.items() if getattr(args, dest) not in (None, False)
        ]
        if given:
            raise SystemExit(f"wmplan: --suite {args.suite} sets {', '.join(given)} itself")
        return args.suite, list(SUITES[args.suite].runs)
    platform = args.platform or "all"
    planners = args.planners or "all"
    run = BenchRun(
        label="",
        platforms=PLATFORMS if platform == "all" else (platform,),
        planners=tuple(PLANNERS) if planners == "all" else tuple(planners.split(",")),
        trials=args.trials or 3,
        sim=args.sim or "analytical",
        missions=tuple(args.missions or ()),
        disturbances=parse_disturbances(args.disturbances or ALL_DISTURBANCES),
        replan=args.replan or "local",
        boxes=args.boxes or "hand",
        map_extras=bool(args.map_extras),
    )
    return None, [run]


def run_one(run, args: argparse.Namespace) -> tuple[dict, dict]:
    """One bench run: its ``--json`` document and the missions it ran, by platform."""
    from services.bench.tables import BENCH_PLANNERS, run_bench
    from services.scenarios import all_missions

    bad = [p for p in run.planners if p not in BENCH_PLANNERS]
    if bad:
        raise SystemExit(f"wmplan: unknown planner(s) {bad}; known: {', '.join(BENCH_PLANNERS)}")
    models = {p: planning_model(p, run.sim) for p in run.platforms}
    missions = {
        p: [m for m in all_missions(p) if not run.missions or m.name in run.missions]
        for p in run.platforms
    }
    if run.family:
        from services.scenarios.generated import generated_missions

        missions = {p: generated_missions(p, run.family) for p in run.platforms}
    if run.boxes == "map":  # the paper's drop-in: boxes from chart renderings of the scenes
        if "auv" in run.platforms:
            raise SystemExit("wmplan: --boxes map is for the ASV (maps give 2-D boxes)")
        from services.bench.map_missions import map_derived_missions

        missions["asv"] = map_derived_missions(
            missions["asv"], models["asv"], args.compile, run.map_extras, log("bench")
        )
    llm = None
    if not args.no_llm:
        from services.planning.llm_skeleton import llm_skeleton

        client = llm_client(args.llm)

        def llm(m):
            return llm_skeleton(m, client)

    log("bench")(
        f"{run.label + ': ' if run.label else ''}seeds {args.seed}..{args.seed + run.trials - 1}, "
        f"disturbances: {', '.join(run.disturbances) or 'none'}"
    )
    doc = run_bench(
        models,
        missions,
        list(run.planners),
        run.trials,
        llm=llm,
        base_seed=args.seed,
        compiled=args.compile,
        sim=run.sim,
        disturbances=run.disturbances,
        replan_search=run.replan,
        hulls=run.hulls,
        report_s=run.report_s,
    )
    return doc, missions


def cmd_bench(args: argparse.Namespace) -> int:

    from services.bench.tables import table_md, write_outputs

    if args.suite == "skeletons":
        from app.cli.bench_skeletons import cmd_bench_skeletons

        return cmd_bench_skeletons(args)
    suite, runs = bench_runs(args)
    docs = []
    for k, run in enumerate(runs):
        doc, missions = run_one(run, args)
        docs.append({"label": run.label, "settings": asdict(run), "result": doc})
        if args.out:
            from services.bench.plots import write_plots

            out = Path(args.out) / (f"run{k + 1}" if len(runs) > 1 else "")
            write_outputs(doc, out)
            for f in write_plots(doc, missions, out):
                log("bench")(f"wrote {f}")
        if not args.json:
            print(f"## {run.label}\n" if suite else "", end="")
            print(table_md(doc))
    if args.json:
        print(
            json.dumps(
                docs[0]["result"] if suite is None else {"suite": suite, "runs": docs}, indent=1
            )
        )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """``plan`` and ``bench``."""
    from services.planning.planner import PLANNERS

    p = command(sub, "plan", "plan one mission locally and print the steps", cmd_plan)
    p.add_argument("--platform", choices=PLATFORMS, required=True)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--mission", help="a benchmark mission name")
    src.add_argument("--file", help="a mission JSON file")
    p.add_argument("--planner", choices=PLANNERS, default="gradient")
    p.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        help="also execute it in a simulator (hifi: the stand-in for GazeboSim)",
    )
    p.add_argument("--seed", type=int, default=0, help="trial seed for --sim")
    p.add_argument("--compile", action="store_true", help="torch.compile the rollouts")
    p.add_argument(
        "--no-llm", action="store_true", help="do not ask the LLM (geometric candidates only)"
    )

    from services.bench.suites import SUITES

    p = command(sub, "bench", "reproduce the paper's planning table (slow)", cmd_bench)
    p.add_argument(
        "--suite",
        choices=tuple(SUITES),
        help="a named suite of runs (its settings are data: services/bench/suites.py): "
        + "; ".join(f"{k}: {v.description}" for k, v in SUITES.items()),
    )
    p.add_argument("--platform", choices=(*PLATFORMS, "all"), help="default all")
    p.add_argument(
        "--planners",
        help="comma list or 'all' (the default: grad_mpc, gradient, gradient_robust, uniform, "
        "no_wm); grad_mpc_noguard = grad_mpc replanning without the trust-region guard; "
        "grad_mpc_measured = grad_mpc replanning from measured telemetry only",
    )
    p.add_argument("--trials", type=positive_int, help="trial seeds per plan (default 3)")
    p.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        help="execute in the analytical truth simulator (default) or the hi-fi stand-in",
    )
    p.add_argument(
        "--replan",
        choices=REPLAN_SEARCHES,
        help="grad_mpc's replan search: local (default; the service's bounded warm-started "
        "search) or full (phases 1-3 from the measured state, the paper's; seconds per replan)",
    )
    p.add_argument(
        "--disturbances",
        help="comma list of the trial perturbations that apply, or 'none': start (pose error "
        "0.1 m / 0.02 rad) and current (speed +-20 %%, direction +-10 deg); "
        f"default {ALL_DISTURBANCES}",
    )
    p.add_argument("--missions", nargs="*", help="restrict to these mission names")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--out", help="write results.json, table.md and plots/*.png here")
    p.add_argument("--compile", action="store_true")
    p.add_argument("--no-llm", action="store_true")
    p.add_argument(
        "--llm",
        choices=("ollama", "openai", "local"),
        help="the skeleton LLM of this run (default: WMPLAN_LLM_BACKEND's pick)",
    )
    p.add_argument(
        "--boxes",
        choices=("hand", "map"),
        help="map: replace the ASV missions' boxes by those the map pipeline "
        "extracts from chart renderings of their scenes (default hand)",
    )
    p.add_argument(
        "--map-extras",
        action="store_true",
        help="with --boxes map: also draw the evaluation scenes' rocks, "
        "shallows, channel and restricted area on the charts",
    )
