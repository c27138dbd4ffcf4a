"""``wmplan plan | bench | perf``: one plan, the paper's table, the speed benchmark."""

from __future__ import annotations

import argparse
import json
import sys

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


def cmd_bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    from services.bench.tables import BENCH_PLANNERS, run_bench, table_md, write_outputs
    from services.planning.planner import PLANNERS
    from services.scenarios import all_missions

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    planners = list(PLANNERS) if args.planners == "all" else args.planners.split(",")
    bad = [p for p in planners if p not in BENCH_PLANNERS]
    if bad:
        raise SystemExit(f"wmplan: unknown planner(s) {bad}; known: {', '.join(BENCH_PLANNERS)}")
    disturbances = parse_disturbances(args.disturbances)
    models = {p: planning_model(p, args.sim) for p in platforms}
    missions = {
        p: [m for m in all_missions(p) if not args.missions or m.name in args.missions]
        for p in platforms
    }
    if args.boxes == "map":  # the paper's drop-in: boxes from chart renderings of the scenes
        if "auv" in platforms:
            raise SystemExit("wmplan: --boxes map is for the ASV (maps give 2-D boxes)")
        from services.bench.map_missions import map_derived_missions

        missions["asv"] = map_derived_missions(
            missions["asv"], models["asv"], args.compile, args.map_extras, log("bench")
        )
    llm = None
    if not args.no_llm:
        from services.planning.llm_skeleton import llm_skeleton

        client = llm_client()

        def llm(m):
            return llm_skeleton(m, client)

    print(
        f"[wmplan bench] seeds {args.seed}..{args.seed + args.trials - 1}, disturbances: "
        f"{', '.join(disturbances) or 'none'}",
        file=sys.stderr,
    )
    doc = run_bench(
        models,
        missions,
        planners,
        args.trials,
        llm=llm,
        base_seed=args.seed,
        compiled=args.compile,
        sim=args.sim,
        use_guard=not args.no_guard,
        disturbances=disturbances,
        replan_search=args.replan,
    )
    if args.out:
        from services.bench.plots import write_plots

        write_outputs(doc, Path(args.out))
        for f in write_plots(doc, missions, Path(args.out)):
            print(f"[wmplan bench] wrote {f}", file=sys.stderr)
    print(json.dumps(doc, indent=1) if args.json else table_md(doc))
    return 0


def cmd_perf(args: argparse.Namespace) -> int:
    from models.surrogate.checkpoint import load
    from services.bench.perf import rollout_report

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    reports, models = [], {}
    for p in platforms:
        models[p] = model = load(p)
        reports.append(rollout_report(model, compiled=args.compile, threads=args.threads))
    out: dict = {"rollout": reports}
    if not args.rollouts_only:
        from services.bench.latency import plan_and_replan_latency, reference_comparison

        out |= plan_and_replan_latency(models, compiled=args.compile, log=log("perf"))
        out |= reference_comparison(models, log=log("perf"))
        out["compiled"] = args.compile
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for r in reports:
        print(
            f"{r['platform']}: surrogate rollout, {r['threads']} threads, matmul peak "
            f"{r['matmul_peak_gflops']:.1f} GFLOP/s"
        )
        print(
            "  model         batch  steps  compiled  ms/step  candidate-steps/s  GFLOP/s  of peak"
        )
        for row in r["rollout"]:
            kind = "hybrid" if row["residual"] else "physics-only"
            print(
                f"  {kind:<12}  {row['batch']:5d}  {row['steps']:5d}  {str(row['compiled']):>8}  "
                f"{row['ms_per_step']:7.2f}  {row['candidate_steps_per_s']:17.0f}  "
                f"{row['gflops']:7.2f}  {100 * row['fraction_of_peak']:6.1f}%"
            )
    if not args.rollouts_only:
        n = len(out["plan_latency_s"]["missions"])
        print(
            f"plan latency p50 {out['plan_latency_s']['p50']:.2f} s, replan latency p50 "
            f"{out['replan_latency_s']['p50']:.3f} s over {n} missions "
            f"(compiled={args.compile}); batched vs sequential reference: "
            f"{out['speedup_vs_reference']:.1f}x faster, J ratio "
            f"{out['j_ratio_vs_reference']:.4f}"
        )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """``plan``, ``bench`` and ``perf``."""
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

    p = command(sub, "bench", "reproduce the paper's planning table (slow)", cmd_bench)
    p.add_argument("--platform", choices=(*PLATFORMS, "all"), default="all")
    p.add_argument(
        "--planners",
        default="all",
        help="comma list or 'all' (grad_mpc, gradient, gradient_robust, uniform, no_wm); "
        "grad_mpc_noguard = grad_mpc replanning "
        "without the trust-region guard, for the ablation side by side with grad_mpc",
    )
    p.add_argument("--trials", type=positive_int, default=3)
    p.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        default="analytical",
        help="execute in the analytical truth simulator or the hi-fi stand-in",
    )
    p.add_argument(
        "--no-guard",
        action="store_true",
        help="grad_mpc replans without the trust-region guard (ablation)",
    )
    p.add_argument(
        "--replan",
        choices=REPLAN_SEARCHES,
        default="local",
        help="grad_mpc's replan search: local (the service's bounded warm-started search) or "
        "full (phases 1-3 from the measured state, the paper's; seconds per replan); "
        "default %(default)s",
    )
    p.add_argument(
        "--disturbances",
        default=ALL_DISTURBANCES,
        help="comma list of the trial perturbations that apply, or 'none': start (pose error "
        "0.1 m / 0.02 rad) and current (speed +-20 %%, direction +-10 deg); "
        "default %(default)s",
    )
    p.add_argument("--missions", nargs="*", help="restrict to these mission names")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--out", help="write results.json, table.md and plots/*.png here")
    p.add_argument("--compile", action="store_true")
    p.add_argument("--no-llm", action="store_true")
    p.add_argument(
        "--boxes",
        choices=("hand", "map"),
        default="hand",
        help="map: replace the ASV missions' boxes by those the map pipeline "
        "extracts from chart renderings of their scenes (drop-in check)",
    )
    p.add_argument(
        "--map-extras",
        action="store_true",
        help="with --boxes map: also draw the evaluation scenes' rocks, "
        "shallows, channel and restricted area on the charts",
    )

    p = command(
        sub,
        "perf",
        "performance benchmark: rollout throughput vs matmul peak, plan/replan latency, "
        "speed-up vs the sequential reference",
        cmd_perf,
    )
    p.add_argument("--platform", choices=(*PLATFORMS, "all"), default="all")
    p.add_argument("--compile", action="store_true", help="torch.compile the rollouts")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument(
        "--rollouts-only",
        action="store_true",
        help="skip plan/replan latency and the reference comparison (minutes)",
    )
