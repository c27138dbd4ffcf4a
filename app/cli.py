"""The ``wmplan`` command line. Every command accepts ``--json``: machine-readable output on
stdout, logs on stderr."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence

from models.dynamics import PLATFORMS


def _print(obj: dict, as_json: bool, text: str) -> None:
    print(json.dumps(obj, indent=2) if as_json else text)


def cmd_validate(args: argparse.Namespace) -> int:
    from models.dynamics.checks import run_checks

    if args.floor_worlds and (args.sim != "hifi" or args.checks):
        print("wmplan: --floor-worlds needs --sim hifi (and not --checks)", file=sys.stderr)
        return 2
    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    reports = []
    failed = 0
    for p in platforms:
        results = run_checks(p)
        failed += sum(not r.passed for r in results)
        rep: dict = {"platform": p, "checks": [r.as_dict() for r in results]}
        if not args.checks:
            from models.checkpoint_io import CheckpointError, load
            from models.validation import validate_surrogate

            try:
                model = load(p)
            except CheckpointError as exc:
                print(f"wmplan: {exc}", file=sys.stderr)
                return 2
            if args.sim == "hifi":
                rep["hifi"] = _hifi_report(p, model, args.floor_worlds)
            else:
                rep.update(validate_surrogate(model, seed=args.seed))
        reports.append(rep)
    if args.json:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    else:
        for rep in reports:
            n_ok = sum(c["passed"] for c in rep["checks"])
            print(f"{rep['platform']}: {n_ok}/{len(rep['checks'])} component checks passed")
            for c in rep["checks"]:
                print(f"  [{'PASS' if c['passed'] else 'FAIL'}] {c['name']}: {c['detail']}")
            if "rmse" in rep:
                print(f"  open-loop RMSE vs truth ({rep['trajectories']} trajectories):")
                print(
                    "    horizon  surrogate pos [m]  yaw [rad]  | physics-only pos [m]  yaw [rad]"
                )
                for h, v in rep["rmse"].items():
                    b = rep["physics_only_rmse"][h]
                    print(
                        f"    {h:>5} s  {v['position_m']:17.5f}  {v['yaw_rad']:9.5f}  |"
                        f" {b['position_m']:20.5f}  {b['yaw_rad']:9.5f}"
                    )
                if "correction_only_rmse" in rep:
                    text = ", ".join(
                        f"{h} s {v['position_m']:.5f} m"
                        for h, v in rep["correction_only_rmse"].items()
                    )
                    print(f"    physics + Richardson correction, no network: {text}")
            if "hifi" in rep:
                for which in ("before_finetune", "after_finetune"):
                    t = (rep["hifi"][which] or {}).get("rmse")
                    text = (
                        ", ".join(f"{h} s {v['position_m']:.3f} m" for h, v in t.items())
                        if t
                        else rep["hifi"].get("note", "none")
                    )
                    print(f"  hi-fi open-loop position RMSE, {which.replace('_', ' ')}: {text}")
                if rep["hifi"].get("reduction_60s") is not None:
                    print(f"  60 s reduction: {100 * rep['hifi']['reduction_60s']:.0f} %")
                if "floor" in rep["hifi"]:
                    fl = rep["hifi"]["floor"]
                    models = ", ".join(
                        f"{k.removesuffix('_m').replace('_', ' ')} {fl[k]:.2f} m"
                        for k in ("before_finetune_m", "after_finetune_m")
                        if fl.get(k) is not None
                    )
                    print(
                        f"  60 s floor ({fl['worlds']} more worlds, {fl['spread_m']:.2f} m"
                        f" apart): the validation's world {fl['validation_world_m']:.2f} m"
                        f" from their mean (best reduction"
                        f" {100 * fl['best_reduction_60s']:.0f} %); from the mean: {models}"
                    )
            if "maneuver_120s" in rep:
                mv = rep["maneuver_120s"]
                print(
                    f"  120 s maneuver: final position error {mv['final_position_error_m']:.4f} m,"
                    f" energy R^2 {mv['energy_r2']:.6f}"
                )
    return 1 if failed else 0


def _hifi_report(platform: str, model, floor_worlds: int = 0) -> dict:
    """``validate --sim hifi``: the shipped surrogate and, when it exists, the fine-tuned
    ``P-hifi`` checkpoint on the same hi-fi trajectories, and the 60 s RMSE reduction. With
    ``floor_worlds`` (K >= 2), also the validation's floor against the mean of K more worlds
    (``models.hifi_validation.worlds_mean_report``) and each model's distance from that mean."""
    from models.checkpoint_io import checkpoint_path, load
    from models.hifi_validation import validate_hifi, worlds_mean_report

    before = validate_hifi(model)
    after_model = load(platform, "hifi") if checkpoint_path(platform, "hifi").exists() else None
    rep: dict = {"before_finetune": before, "after_finetune": None}
    if after_model is None:
        rep["note"] = (
            f"no {platform}-hifi checkpoint: run `wmplan train --platform {platform} --hifi`"
        )
    else:
        rep["after_finetune"] = validate_hifi(after_model)
        b = before["rmse"]["60"]["position_m"]
        a = rep["after_finetune"]["rmse"]["60"]["position_m"]
        rep["reduction_60s"] = 1.0 - a / b if b > 0 else None
    if floor_worlds:
        fl = worlds_mean_report(model, floor_worlds)
        fl["best_reduction_60s"] = (
            1.0 - fl["validation_world_m"] / before["rmse"]["60"]["position_m"]
        )
        fl["before_finetune_m"] = fl.pop("model_m")
        fl["after_finetune_m"] = None
        if after_model is not None:
            fl["after_finetune_m"] = worlds_mean_report(after_model, floor_worlds)["model_m"]
        rep["floor"] = fl
    return rep


def _number(text: str) -> float:
    """A float from an argparse value, or argparse's error naming the text."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _floor_worlds(text: str) -> int:
    """argparse type: 0 (off) or a world count >= 2."""
    k = _steps(text)
    if k == 1:
        raise argparse.ArgumentTypeError(f"{k}: the floor needs 0 (off) or at least 2 worlds")
    return k


def _fraction(text: str) -> float:
    """argparse type: a number in [0, 1]."""
    v = _number(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{v} is outside [0, 1]")
    return v


def _finite(text: str) -> float:
    v = _number(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{v} is not a finite number")
    return v


def _positive(text: str) -> float:
    """argparse type: a finite number above 0."""
    v = _finite(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"{v} is not above 0")
    return v


def _nonnegative(text: str) -> float:
    """argparse type: a finite number, 0 or more."""
    v = _finite(text)
    if v < 0.0:
        raise argparse.ArgumentTypeError(f"{v} is below 0")
    return v


def _steps(text: str) -> int:
    """argparse type: a whole number of steps, 0 or more."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is below 0")
    return v


# ``bench --disturbances`` default: every ``services.planning.evaluate.DISTURBANCES`` (a test
# checks it; the services load lazily, per subcommand, so the parser names them itself)
ALL_DISTURBANCES = "start,current"
# replan.REPLAN_SEARCHES, spelled here so that parsing imports no torch (a test checks they agree)
REPLAN_SEARCHES = ("local", "full")


def _disturbances(text: str) -> tuple[str, ...]:
    """``--disturbances``: 'none' or a comma list of known trial perturbations."""
    from services.planning.evaluate import check_disturbances

    names = () if text.strip() == "none" else tuple(t.strip() for t in text.split(",") if t.strip())
    try:
        return check_disturbances(names)
    except ValueError as exc:
        raise SystemExit(f"wmplan: {exc}, or none") from None


def _positive_int(text: str) -> int:
    """argparse type: a whole number, 1 or more."""
    v = _steps(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} is below 1")
    return v


def cmd_fit_drift(args: argparse.Namespace) -> int:
    from pathlib import Path

    from models.checkpoint_io import CheckpointError
    from models.training.pipeline import run_fit_drift

    try:
        card = run_fit_drift(
            args.platform,
            runs=args.runs,
            seed=args.seed,
            src=Path(args.src) if args.src else None,
            out=Path(args.out) if args.out else None,
            progress=not args.json,
            forcing=args.forcing,
            iterations=args.iterations,
            sway=args.sway,
            plan_fraction=args.plan_fraction,
            steep=args.steep,
        )
    except CheckpointError as exc:
        print(f"wmplan: {exc}", file=sys.stderr)
        return 2
    b = (card["before_drift"] or {}).get("rmse", {}).get("60", {}).get("position_m")
    a = card["validation"]["rmse"]["60"]["position_m"]
    print(
        f"[wmplan fit-drift] {args.platform} hi-fi 60 s open-loop RMSE: before "
        f"{b if b is None else round(b, 3)} m, after {a:.3f} m",
        file=sys.stderr,
    )
    if args.json:
        print(json.dumps(card, indent=2))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from models.training.pipeline import run_training, train_config

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    given = {
        "max_minutes": args.max_minutes,
        "lr_schedule": args.lr_schedule,
        "rollout_norm_steps": args.rollout_norm_steps,
        "long_rollout_len": args.long_rollout,
        "long_rollout_yaw_m": args.long_rollout_yaw,
    }
    given = {k: v for k, v in given.items() if v is not None}  # the rest: each mode's defaults
    out = Path(args.out) if args.out else None
    if args.long_rollout and not args.hifi:
        raise SystemExit(
            "wmplan: --long-rollout needs --hifi (it reads the fine-tune's 60 s macro runs)"
        )
    if args.long_rollout_yaw and not args.long_rollout:
        raise SystemExit(
            "wmplan: --long-rollout-yaw needs --long-rollout N (it is that term's heading share)"
        )
    if args.plan_runs is not None and not args.hifi:
        raise SystemExit("wmplan: --plan-runs needs --hifi (it shapes the fine-tune's macro runs)")
    if args.hifi:
        from models.training.pipeline import finetune_config, run_finetune

        cfg = finetune_config(args.platform, args.seed, max_epochs=args.max_epochs, **given)
        card = run_finetune(
            args.platform,
            n_transitions=args.transitions,
            seed=args.seed,
            cfg=cfg,
            out=out,
            progress=not args.json,
            run_fraction=args.macro_run_fraction,
            sea_state=args.sea_state,
            plan_share=args.plan_runs,
            hull_forcing=args.hull_forcing,
        )
        b, a = card["before_finetune"]["rmse"]["60"], card["validation"]["rmse"]["60"]
        print(
            f"[wmplan train] {args.platform} hi-fi 60 s open-loop RMSE: before "
            f"{b['position_m']:.3f} m, after {a['position_m']:.3f} m",
            file=sys.stderr,
        )
        if args.json:
            print(json.dumps(card, indent=2))
        return 0
    cfg = train_config(args.platform, args.seed, max_epochs=args.max_epochs, **given)
    card = run_training(
        args.platform,
        n_transitions=args.transitions,
        seed=args.seed,
        cfg=cfg,
        out=out,
        validate=not args.no_validate,
        progress=not args.json,
    )
    if args.json:
        print(json.dumps(card, indent=2))
    else:
        tr = card["train"]
        print(
            f"{args.platform}: {tr['epochs']} epochs (best {tr['best_epoch']}, "
            f"stopped: {tr['stopped']}) in {tr['wall_s']:.0f} s"
        )
        if "validation" in card:
            for h, v in card["validation"]["rmse"].items():
                b = card["validation"]["physics_only_rmse"][h]
                c = card["validation"].get("correction_only_rmse", {}).get(h)
                extra = f", without the network {c['position_m']:.5f} m" if c else ""
                print(
                    f"  {h:>3} s position RMSE {v['position_m']:.5f} m "
                    f"(physics-only {b['position_m']:.5f} m{extra})"
                )
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from app.server import serve

    return serve(args.host, args.port, with_worker=not args.no_worker)


def cmd_worker(args: argparse.Namespace) -> int:
    from app.server import worker

    return worker(args.metrics_port)


def cmd_soak(args: argparse.Namespace) -> int:
    from pathlib import Path

    from app.soak.report import run_soak, write

    doc = run_soak(quick=args.quick)
    if args.out:
        write(doc, Path(args.out))
    print(
        json.dumps(doc, indent=2)
        if args.json
        else f"soak done in {doc['seconds']} s" + (f"; report: {args.out}" if args.out else "")
    )
    return 0


def cmd_load_replan(args: argparse.Namespace) -> int:
    from app.soak.load import load_command

    doc = load_command(args.vessels, args.rate, args.duration, args.compile)
    if args.json:
        print(json.dumps(doc))
    else:
        print(
            f"{doc['vessels']} vessels x {doc['rate_hz_each']} Hz for {doc['duration_s']} s: "
            f"{doc['answered_per_s']} replans/s, p50 {doc['p50_ms']} ms, p99 "
            f"{doc['p99_ms']} ms, errors {doc['errors'] or 0}"
        )
    return 0


def cmd_keys(args: argparse.Namespace) -> int:
    from app.server import keys_command

    return keys_command(args.keys_cmd, args)


def _load_mission(args: argparse.Namespace):
    from pydantic import ValidationError

    from services.domain import Mission
    from services.scenarios import load_mission

    if args.file:
        try:
            with open(args.file) as fh:
                doc = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise SystemExit(f"wmplan: cannot read mission file {args.file}: {exc}") from exc
        doc.setdefault("platform", args.platform)
        try:
            return Mission.model_validate(doc)
        except ValidationError as exc:
            errs = "; ".join(
                f"{'.'.join(map(str, e['loc'])) or 'mission'}: {e['msg']}" for e in exc.errors()
            )
            raise SystemExit(f"wmplan: invalid mission {args.file}: {errs}") from exc
    try:
        return load_mission(args.platform, args.mission)
    except KeyError as exc:
        raise SystemExit(f"wmplan: {exc.args[0]}") from exc


def _llm_client():
    """The Ollama client configured by ``WMPLAN_OLLAMA_HOST`` / ``WMPLAN_LLM_MODEL``."""
    from app.settings import Settings
    from services.llm import LLMClient

    st = Settings.from_env()
    return LLMClient(st.ollama_host, st.llm_model, st.llm_timeout_s)


def _planning_model(platform: str, sim: str | None):
    """The surrogate to plan with: for ``--sim hifi`` the fine-tuned ``P-hifi`` checkpoint when
    there is one (as the paper planned for GazeboSim), else the shipped one, said on stderr."""
    from models.checkpoint_io import checkpoint_path, load

    if sim == "hifi":
        if checkpoint_path(platform, "hifi").exists():
            print(
                f"[wmplan] planning {platform} with the hi-fi fine-tuned surrogate", file=sys.stderr
            )
            return load(platform, "hifi")
        print(
            f"[wmplan] no {platform}-hifi checkpoint: planning with the analytical surrogate "
            f"(run `wmplan train --platform {platform} --hifi`)",
            file=sys.stderr,
        )
    return load(platform)


def cmd_plan(args: argparse.Namespace) -> int:
    from models.checkpoint_io import CheckpointError
    from services.planning.evaluate import execute
    from services.planning.planner import plan_mission

    mission = _load_mission(args)
    try:
        model = _planning_model(mission.platform, args.sim)
    except CheckpointError as exc:
        print(f"wmplan: {exc}", file=sys.stderr)
        return 2

    def progress(phase: str, best: float) -> None:
        print(f"[wmplan plan] {phase}: best J {best:.3f}", file=sys.stderr, flush=True)

    llm = None
    if not args.no_llm:
        from services.planning.llm_skeleton import llm_skeleton

        llm = llm_skeleton(mission, _llm_client())  # the one LLM call of this mission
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

    from models.checkpoint_io import CheckpointError
    from services.bench.tables import BENCH_PLANNERS, run_bench, table_md, write_outputs
    from services.planning.planner import PLANNERS
    from services.scenarios import all_missions

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    planners = list(PLANNERS) if args.planners == "all" else args.planners.split(",")
    bad = [p for p in planners if p not in BENCH_PLANNERS]
    if bad:
        raise SystemExit(f"wmplan: unknown planner(s) {bad}; known: {', '.join(BENCH_PLANNERS)}")
    disturbances = _disturbances(args.disturbances)
    try:
        models = {p: _planning_model(p, args.sim) for p in platforms}
    except CheckpointError as exc:
        print(f"wmplan: {exc}", file=sys.stderr)
        return 2
    missions = {
        p: [m for m in all_missions(p) if not args.missions or m.name in args.missions]
        for p in platforms
    }
    if args.boxes == "map":  # the paper's drop-in: boxes from chart renderings of the scenes
        from services.mapping.chart_classifier import ChartColourClassifier
        from services.mapping.evaluation import map_derived
        from services.mapping.render import SCENE_EXTRAS

        if "auv" in platforms:
            raise SystemExit("wmplan: --boxes map is for the ASV (maps give 2-D boxes)")
        from services.planning.planner import LLMOutcome, plan_mission

        def predicted(mm):  # the plan the bench will make, to check it stays on the map
            return plan_mission(
                mm, "gradient", models["asv"], llm=LLMOutcome(), compiled=args.compile
            ).predicted_path

        derived = []
        for m in missions["asv"]:
            if m.name in SCENE_EXTRAS:
                mm, info = map_derived(
                    m, ChartColourClassifier(), planner=predicted, extras=args.map_extras
                )
                print(
                    f"[wmplan bench] {m.name}: {len(mm.boxes)} map-derived boxes from "
                    f"{info['cells']} cells; unmapped points on the predicted path per "
                    f"check: {info['unmapped_points']}",
                    file=sys.stderr,
                )
                derived.append(mm)
        missions["asv"] = derived
    llm = None
    if not args.no_llm:
        from services.planning.llm_skeleton import llm_skeleton

        client = _llm_client()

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
    from models.checkpoint_io import CheckpointError, load
    from services.bench.perf import rollout_report

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    reports, models = [], {}
    for p in platforms:
        try:
            models[p] = model = load(p)
        except CheckpointError as exc:
            print(f"wmplan: {exc}", file=sys.stderr)
            return 2
        reports.append(rollout_report(model, compiled=args.compile, threads=args.threads))
    out: dict = {"rollout": reports}
    if not args.rollouts_only:
        from services.bench.latency import plan_and_replan_latency, reference_comparison

        def log(msg: str) -> None:
            print(f"[wmplan perf] {msg}", file=sys.stderr, flush=True)

        out |= plan_and_replan_latency(models, compiled=args.compile, log=log)
        out |= reference_comparison(models, log=log)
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


def cmd_map_render(args: argparse.Namespace) -> int:
    from PIL import Image

    from services.mapping.render import render, scene_for
    from services.scenarios import load_mission

    m = load_mission("asv", args.mission)
    raster = render(scene_for(m), seed=args.seed)
    Image.fromarray(raster.pixels).save(args.out)
    doc = {
        "image": args.out,
        "georef": raster.georef.model_dump(exclude_none=True),
        "start": m.start,
        "goal": m.goal,
    }
    _print(doc, args.json, f"wrote {args.out}; georef {doc['georef']}")
    return 0


def cmd_map_ingest(args: argparse.Namespace) -> int:
    from pathlib import Path

    from app.map_jobs import ingest_with, write_graph
    from app.settings import Settings
    from services.domain import Environment
    from services.forecast.base import ForecastUnavailable
    from services.mapping.raster import Georef, MapInputError, load_raster

    st = Settings.from_env()
    map_id = Path(args.image).stem
    try:
        georef = Georef(
            m_per_px=args.m_per_px,
            top_left_ned=args.top_left_ned,
            top_left_latlon=args.top_left_latlon,
            origin_latlon=args.origin_latlon,
        )
        raster = load_raster(Path(args.image).read_bytes(), georef)
        env = (
            Environment.model_validate_json(Path(args.environment).read_text())
            if args.environment
            else Environment()
        )

        def say(note: str) -> None:
            print(f"[wmplan map] {note}", file=sys.stderr)

        res, doc = ingest_with(
            st,
            raster,
            args.start,
            args.goal,
            args.classifier,
            args.forecast,
            env,
            map_id,
            progress=say,
        )
    except (OSError, ValueError, MapInputError, ForecastUnavailable) as exc:
        print(f"wmplan map ingest: {exc}", file=sys.stderr)
        return 2
    if args.graph:
        from app.runtime import open_graph

        doc["graph"] = write_graph(open_graph(st), map_id, res, {"summary": res.summary})
    text = (
        f"{len(res.cells)} cells ({res.classifier}), {len(res.boxes)} boxes\n"
        f"{res.summary}\n"
        + "\n".join(f"  {b.label}: center {b.center} half {b.half}" for b in res.boxes)
    )
    _print(doc, args.json, text)
    return 0


def cmd_map_fetch(args: argparse.Namespace) -> int:
    from pathlib import Path

    from PIL import Image

    from app.settings import Settings
    from services.mapping.kartverket import ATTRIBUTION, KartverketCharts
    from services.mapping.raster import MapInputError

    st = Settings.from_env()
    if not st.user_agent:
        print(
            "wmplan map fetch: set WMPLAN_USER_AGENT (identify this service and a contact)",
            file=sys.stderr,
        )
        return 2
    charts = KartverketCharts(
        st.user_agent, st.data_dir / "cache" / "kartverket", base_url=args.base_url
    )
    try:
        raster = charts.chart(
            tuple(args.origin_latlon),
            tuple(args.north),
            tuple(args.east),
            zoom=args.zoom,
            m_per_px=args.m_per_px,
        )
    except MapInputError as exc:
        print(f"wmplan map fetch: {exc}", file=sys.stderr)
        return 2
    finally:
        charts.close()
    Image.fromarray(raster.pixels).save(args.out)
    doc = {
        "image": args.out,
        "georef": raster.georef.model_dump(exclude_none=True),
        "tiles_fetched": charts.requests,
        "attribution": ATTRIBUTION,
    }
    _print(
        doc,
        args.json,
        f"wrote {args.out} ({charts.requests} tiles fetched); "
        f"georef {doc['georef']}; {ATTRIBUTION}",
    )
    return 0 if Path(args.out).exists() else 1


def cmd_map_eval(args: argparse.Namespace) -> int:
    from services.mapping.chart_classifier import ChartColourClassifier
    from services.mapping.evaluation import evaluate

    clf = ChartColourClassifier()
    if args.classifier == "vlm":
        from services.mapping.vlm import VLMClassifier

        st_client = _llm_client()
        clf = VLMClassifier(st_client, clf)
    doc = evaluate(clf)
    text = (
        f"{doc['cells']} cells, classifier {doc['classifier']}: navigable accuracy "
        f"{doc['navigable_accuracy']:.3f} (target >= 0.96), six-class "
        f"{doc['six_class_accuracy']:.3f} (>= 0.87), box max error "
        f"{doc['box_max_error_m']:.2f} m (<= 0.75); missed: "
        f"{doc['boxes_missed'] or 'none'}"
    )
    _print(doc, args.json, text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from models.training.train import LR_SCHEDULES

    parser = argparse.ArgumentParser(
        prog="wmplan",
        description="World-model-grounded LLM planning for marine robots near offshore wind farms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p_val = sub.add_parser(
        "validate", help="component checks of the analytical simulators (exit 1 if one fails)"
    )
    p_val.add_argument("--platform", choices=(*PLATFORMS, "all"), required=True)
    p_val.add_argument(
        "--checks",
        action="store_true",
        help="only the twelve component checks (default: checks + surrogate RMSE table)",
    )
    p_val.add_argument("--seed", type=int, default=1000, help="seed of the validation set")
    p_val.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        default="analytical",
        help="hifi: 60 s open-loop RMSE vs the hi-fi simulator (macro trajectories)",
    )
    p_val.add_argument(
        "--floor-worlds",
        type=_floor_worlds,
        default=0,
        metavar="K",
        help="with --sim hifi: also run the validation's commands in K (>= 2) more hi-fi worlds"
        " and report the floor (the validation's world from their mean) and each model's"
        " distance from that mean (default 0: off; 6 costs about a minute on 2 cores)",
    )
    p_val.add_argument("--json", action="store_true", help="machine-readable output")
    p_val.set_defaults(func=cmd_validate)

    p_tr = sub.add_parser("train", help="(re)train a surrogate checkpoint, with progress")
    p_tr.add_argument("--platform", choices=PLATFORMS, required=True)
    p_tr.add_argument("--transitions", type=int, help="default: auv 500000, asv 200000")
    p_tr.add_argument("--seed", type=int, default=0)
    p_tr.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="wall-clock budget (default: AUV 40, ASV 24; 15 with --hifi)",
    )
    p_tr.add_argument(
        "--hifi",
        action="store_true",
        help="fine-tune the shipped residual on hi-fi transitions (default 250k) "
        "and write models/checkpoints/P-hifi.pt",
    )
    p_tr.add_argument(
        "--macro-run-fraction",
        type=_fraction,
        default=None,
        help="with --hifi: share of the data from 60 s macro runs, 0-1 (default 0.4)",
    )
    p_tr.add_argument(
        "--plan-runs",
        type=_fraction,
        default=None,
        help="with --hifi: share of those macro runs that are plan-shaped, forward legs after "
        "brief manoeuvres, 0-1 (default 0)",
    )
    p_tr.add_argument(
        "--sea-state",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="with --hifi: the residual network also reads the sea state (Hs, Tp) (default: off)",
    )
    p_tr.add_argument(
        "--hull-forcing",
        action="store_true",
        help="with --hifi: the residual network also reads the current and wind in the hull's "
        "frame (default: off)",
    )
    p_tr.add_argument(
        "--lr-schedule",
        choices=LR_SCHEDULES,
        default=None,
        help="constant lr 1e-3, or cosine-annealed over the budget "
        "(default: cosine, for the analytical training and the --hifi fine-tune)",
    )
    p_tr.add_argument(
        "--rollout-norm-steps",
        type=_positive,
        default=None,
        help="normalize the rollout term's error at every step by res_std x N instead of "
        "res_std x (k + 1) at step k, so late steps count in full (default: the latter)",
    )
    p_tr.add_argument(
        "--long-rollout",
        type=_steps,
        default=None,
        help="with --hifi: add the long-rollout term, position error along N-step rollouts "
        "from whole 60 s macro runs (default 0: off)",
    )
    p_tr.add_argument(
        "--long-rollout-yaw",
        type=_nonnegative,
        default=None,
        metavar="M",
        help="with --long-rollout: add the heading error along those rollouts, as the miss it "
        "makes over M metres (default 0: positions only)",
    )
    p_tr.add_argument("--max-epochs", type=int, default=200)
    p_tr.add_argument("--threads", type=int, default=0, help="torch threads (0: torch default)")
    p_tr.add_argument("--out", help="checkpoint path (default: the shipped one)")
    p_tr.add_argument("--no-validate", action="store_true", help="skip the RMSE table")
    p_tr.add_argument("--json", action="store_true", help="print the model card")
    p_tr.set_defaults(func=cmd_train)

    p_fd = sub.add_parser(
        "fit-drift",
        help="fit the hi-fi checkpoint's mean wave drift (surge, sway, yaw accelerations from"
        " the sea state) to 60 s hi-fi macro runs; the network stays frozen",
    )
    p_fd.add_argument("--platform", choices=PLATFORMS, required=True)
    p_fd.add_argument(
        "--runs",
        type=_positive_int,
        default=None,
        help="60 s hi-fi macro runs to fit to (default 800)",
    )
    p_fd.add_argument("--seed", type=int, default=None, help="seed of the runs (default 7777)")
    p_fd.add_argument("--from", dest="src", help="checkpoint to start from (default P-hifi.pt)")
    p_fd.add_argument(
        "--forcing",
        action="store_true",
        help="also fit current and wind terms (in the hull's frame)",
    )
    p_fd.add_argument(
        "--sway",
        action="store_true",
        help="also fit the waves' sway damping terms (the sea state times the"
        " sway speed through the water)",
    )
    p_fd.add_argument(
        "--steep",
        action="store_true",
        help="also fit the steep-sea terms (hinges in the wave steepness 2 pi Hs / (g Tp^2))",
    )
    p_fd.add_argument(
        "--plan-fraction",
        type=_fraction,
        default=0.0,
        help="share of the runs that are plan-shaped (forward legs after brief"
        " manoeuvres; default 0)",
    )
    p_fd.add_argument(
        "--iterations",
        type=_positive_int,
        default=2,
        help="Gauss-Newton steps from the drift it has (default 2)",
    )
    p_fd.add_argument("--out", help="checkpoint path (default: the shipped P-hifi.pt)")
    p_fd.add_argument("--json", action="store_true", help="print the model card")
    p_fd.set_defaults(func=cmd_fit_drift)

    from services.planning.planner import PLANNERS

    p_plan = sub.add_parser("plan", help="plan one mission locally and print the steps")
    p_plan.add_argument("--platform", choices=PLATFORMS, required=True)
    src = p_plan.add_mutually_exclusive_group(required=True)
    src.add_argument("--mission", help="a benchmark mission name")
    src.add_argument("--file", help="a mission JSON file")
    p_plan.add_argument("--planner", choices=PLANNERS, default="gradient")
    p_plan.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        help="also execute it in a simulator (hifi: the stand-in for GazeboSim)",
    )
    p_plan.add_argument("--seed", type=int, default=0, help="trial seed for --sim")
    p_plan.add_argument("--compile", action="store_true", help="torch.compile the rollouts")
    p_plan.add_argument(
        "--no-llm", action="store_true", help="do not ask the LLM (geometric candidates only)"
    )
    p_plan.add_argument("--json", action="store_true")
    p_plan.set_defaults(func=cmd_plan)

    p_bench = sub.add_parser("bench", help="reproduce the paper's planning table (slow)")
    p_bench.add_argument("--platform", choices=(*PLATFORMS, "all"), default="all")
    p_bench.add_argument(
        "--planners",
        default="all",
        help="comma list or 'all' (grad_mpc, gradient, gradient_robust, uniform, no_wm); "
        "grad_mpc_noguard = grad_mpc replanning "
        "without the trust-region guard, for the ablation side by side with grad_mpc",
    )
    p_bench.add_argument("--trials", type=int, default=3)
    p_bench.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        default="analytical",
        help="execute in the analytical truth simulator or the hi-fi stand-in",
    )
    p_bench.add_argument(
        "--no-guard",
        action="store_true",
        help="grad_mpc replans without the trust-region guard (ablation)",
    )
    p_bench.add_argument(
        "--replan",
        choices=REPLAN_SEARCHES,
        default="local",
        help="grad_mpc's replan search: local (the service's bounded warm-started search) or "
        "full (phases 1-3 from the measured state, the paper's; seconds per replan); "
        "default %(default)s",
    )
    p_bench.add_argument(
        "--disturbances",
        default=ALL_DISTURBANCES,
        help="comma list of the trial perturbations that apply, or 'none': start (pose error "
        "0.1 m / 0.02 rad) and current (speed +-20 %%, direction +-10 deg); "
        "default %(default)s",
    )
    p_bench.add_argument("--missions", nargs="*", help="restrict to these mission names")
    p_bench.add_argument("--seed", type=int, default=0, help="first trial seed")
    p_bench.add_argument("--out", help="write results.json, table.md and plots/*.png here")
    p_bench.add_argument("--compile", action="store_true")
    p_bench.add_argument("--no-llm", action="store_true")
    p_bench.add_argument(
        "--boxes",
        choices=("hand", "map"),
        default="hand",
        help="map: replace the ASV missions' boxes by those the map pipeline "
        "extracts from chart renderings of their scenes (drop-in check)",
    )
    p_bench.add_argument(
        "--map-extras",
        action="store_true",
        help="with --boxes map: also draw the evaluation scenes' rocks, "
        "shallows, channel and restricted area on the charts",
    )
    p_bench.add_argument("--json", action="store_true")
    p_bench.set_defaults(func=cmd_bench)

    perf_help = (
        "performance benchmark: rollout throughput vs matmul peak, plan/replan "
        "latency, speed-up vs the sequential reference"
    )
    p_perf = sub.add_parser("perf", help=perf_help)
    p_perf.add_argument("--platform", choices=(*PLATFORMS, "all"), default="all")
    p_perf.add_argument("--compile", action="store_true", help="torch.compile the rollouts")
    p_perf.add_argument("--threads", type=int, default=0)
    p_perf.add_argument(
        "--rollouts-only",
        action="store_true",
        help="skip plan/replan latency and the reference comparison (minutes)",
    )
    p_perf.add_argument("--json", action="store_true")
    p_perf.set_defaults(func=cmd_perf)

    p_srv = sub.add_parser(
        "serve",
        help="API + in-process worker (+ embedded PostgreSQL when WMPLAN_DATABASE_URL is unset)",
    )
    p_srv.add_argument("--host", default="127.0.0.1")
    p_srv.add_argument("--port", type=int, default=8000)
    p_srv.add_argument("--no-worker", action="store_true", help="API only (run `wmplan worker`)")
    p_srv.add_argument("--json", action="store_true", help="accepted for the CLI contract")
    p_srv.set_defaults(func=cmd_serve)

    p_wrk = sub.add_parser("worker", help="a Procrastinate worker only (any number of machines)")
    p_wrk.add_argument("--metrics-port", type=int, help="serve this worker's Prometheus metrics")
    p_wrk.add_argument("--json", action="store_true", help="accepted for the CLI contract")
    p_wrk.set_defaults(func=cmd_worker)

    p_map = sub.add_parser("map", help="map ingest: chart raster -> obstacle boxes")
    msub = p_map.add_subparsers(dest="map_cmd", required=True)
    p_mi = msub.add_parser("ingest", help="run the map pipeline on an image (no service needed)")
    p_mi.add_argument("--image", required=True, help="PNG or JPEG chart raster")
    p_mi.add_argument("--m-per-px", type=float, required=True, help="metres per pixel")
    where = p_mi.add_mutually_exclusive_group(required=True)
    where.add_argument("--top-left-ned", type=float, nargs=2, metavar=("NORTH", "EAST"))
    where.add_argument("--top-left-latlon", type=float, nargs=2, metavar=("LAT", "LON"))
    p_mi.add_argument(
        "--origin-latlon",
        type=float,
        nargs=2,
        metavar=("LAT", "LON"),
        help="the mission frame's origin (needed for live forecasts)",
    )
    p_mi.add_argument("--start", type=float, nargs=2, required=True, metavar=("NORTH", "EAST"))
    p_mi.add_argument("--goal", type=float, nargs=2, required=True, metavar=("NORTH", "EAST"))
    p_mi.add_argument(
        "--classifier",
        choices=("auto", "chart"),
        default="auto",
        help="auto: the VLM when Ollama answers, else chart colours",
    )
    p_mi.add_argument("--forecast", choices=("scenario", "metno", "copernicus"), default="scenario")
    p_mi.add_argument("--environment", help="environment JSON for the scenario forecast")
    p_mi.add_argument(
        "--graph",
        action="store_true",
        help="also write the knowledge graph (WMPLAN_NEO4J_URI or embedded)",
    )
    p_mi.add_argument("--json", action="store_true")
    p_mi.set_defaults(func=cmd_map_ingest)
    p_me = msub.add_parser("eval", help="accuracy on the labelled evaluation set")
    p_me.add_argument("--classifier", choices=("chart", "vlm"), default="chart")
    p_me.add_argument("--json", action="store_true")
    p_me.set_defaults(func=cmd_map_eval)
    p_mf = msub.add_parser("fetch", help="Kartverket sea-chart tiles -> a georeferenced PNG")
    p_mf.add_argument(
        "--origin-latlon",
        type=float,
        nargs=2,
        required=True,
        metavar=("LAT", "LON"),
        help="the mission frame's origin",
    )
    p_mf.add_argument("--north", type=float, nargs=2, required=True, metavar=("MIN", "MAX"))
    p_mf.add_argument("--east", type=float, nargs=2, required=True, metavar=("MIN", "MAX"))
    p_mf.add_argument("--zoom", type=int, default=18)
    p_mf.add_argument("--m-per-px", type=float, default=0.1)
    p_mf.add_argument("--base-url", default="https://cache.kartverket.no/v1/wmts/1.0.0")
    p_mf.add_argument("--out", required=True, help="PNG path")
    p_mf.add_argument("--json", action="store_true")
    p_mf.set_defaults(func=cmd_map_fetch)
    p_mr = msub.add_parser("render", help="draw a benchmark mission's scene as a chart image")
    p_mr.add_argument("--mission", required=True, help="an ASV mission name")
    p_mr.add_argument("--out", required=True, help="PNG path")
    p_mr.add_argument("--seed", type=int, default=0)
    p_mr.add_argument("--json", action="store_true")
    p_mr.set_defaults(func=cmd_map_render)

    p_soak = sub.add_parser(
        "soak",
        help="attacks, faults, scale-out and load against real "
        "processes on loopback: the reliability report (minutes)",
    )
    p_soak.add_argument("--quick", action="store_true", help="fewer missions, kills, seconds")
    p_soak.add_argument("--out", help="write the report (Markdown), e.g. docs/reliability.md")
    p_soak.add_argument("--json", action="store_true")
    p_soak.set_defaults(func=cmd_soak)
    p_ld = sub.add_parser(
        "load-replan",
        help="vessels replanning at a fixed rate against a "
        "fresh wmplan serve: replans/s, p50 / p99, errors",
    )
    p_ld.add_argument("--vessels", type=int, default=16)
    p_ld.add_argument("--rate", type=float, default=2.0, help="reports per second per vessel")
    p_ld.add_argument("--duration", type=float, default=60.0, help="seconds")
    p_ld.add_argument(
        "--compile", action="store_true", help="compiled rollouts (waits for the warm-up first)"
    )
    p_ld.add_argument("--json", action="store_true")
    p_ld.set_defaults(func=cmd_load_replan)

    p_keys = sub.add_parser("keys", help="API keys")
    ksub = p_keys.add_subparsers(dest="keys_cmd", required=True)
    p_kc = ksub.add_parser("create", help="create a key (printed once)")
    p_kc.add_argument("--role", choices=("operator", "vessel", "viewer"), required=True)
    p_kc.add_argument("--vehicle", help="vehicle id (vessel keys only)")
    p_kc.add_argument("--name", default="", help="a label for listings")
    p_kc.add_argument(
        "--expires-in-days",
        type=float,
        help="the key stops working after this many days (default: never)",
    )
    p_kc.add_argument("--json", action="store_true")
    p_kc.set_defaults(func=cmd_keys)
    p_kl = ksub.add_parser("list", help="the keys (id, prefix, role, state; never the key)")
    p_kl.add_argument("--all", action="store_true", help="include revoked and expired keys")
    p_kl.add_argument("--json", action="store_true")
    p_kl.set_defaults(func=cmd_keys)
    p_kr = ksub.add_parser("revoke", help="revoke a key by its id (from keys list)")
    p_kr.add_argument("id")
    p_kr.add_argument("--json", action="store_true")
    p_kr.set_defaults(func=cmd_keys)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from services.planning.allocator import keep_freed_memory

    keep_freed_memory()  # planning rounds reuse heap memory instead of page-faulting it in
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
