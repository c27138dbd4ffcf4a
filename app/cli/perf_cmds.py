"""``wmplan perf``: rollout throughput, plan and replan latency, the generated family
(``--family``) and the peers comparison (``--peers``)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from app.cli.common import command, log, positive_int, with_kernel
from models.dynamics import PLATFORMS


def cmd_perf(args: argparse.Namespace) -> int:
    from models.surrogate.checkpoint import load
    from services.bench.perf import rollout_report

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    if args.peers:
        return _perf_peers(args, platforms)
    if args.family:
        return _perf_family(args, platforms)
    reports, models = [], {}
    for p in platforms:
        models[p] = model = with_kernel(load(p))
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
            "  model         batch  steps  rollouts  ms/step  candidate-steps/s  GFLOP/s  of peak"
        )
        for row in r["rollout"]:
            kind = "hybrid" if row["residual"] else "physics-only"
            print(
                f"  {kind:<12}  {row['batch']:5d}  {row['steps']:5d}  {row['rollouts']:>8}  "
                f"{row['ms_per_step']:7.2f}  {row['candidate_steps_per_s']:17.0f}  "
                f"{row['gflops']:7.2f}  {100 * row['fraction_of_peak']:6.1f}%"
            )
    if not args.rollouts_only:
        n = len(out["plan_latency_s"]["missions"])
        print(
            f"plan latency p50 {out['plan_latency_s']['p50']:.2f} s, replan latency p50 "
            f"{out['replan_latency_s']['p50']:.3f} s over {n} missions "
            f"(rollouts: {', '.join(r['rollouts'] for r in reports)}); batched vs sequential "
            "reference: "
            f"{out['speedup_vs_reference']:.1f}x faster, J ratio "
            f"{out['j_ratio_vs_reference']:.4f}"
        )
    return 0


def _perf_family(args: argparse.Namespace, platforms: tuple[str, ...]) -> int:
    from app.settings import Settings
    from models.surrogate.checkpoint import load
    from services.bench.family import family_latency

    st = Settings()
    models = {p: with_kernel(load(p)) for p in platforms}
    cache = st.data_dir / "kernels" if st.kernels else None
    out = family_latency(
        models, args.family, args.seed, args.compile, log=log("perf"), kernel_cache=cache
    )
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    modes = ", ".join(f"{p} {r['rollouts']}" for p, r in out["family"]["platforms"].items())
    print(f"{args.family} generated missions per platform, seed {args.seed}, rollouts: {modes}")
    print(
        "platform  cold first plan  warm p50  p95    max    rollouts  "
        "executed d_goal mean/p95  reach"
    )
    for p, r in out["family"]["platforms"].items():
        cold = r["cold"]["wall_s"] if r["cold"] else float("nan")
        s, d = r["plan_s"], r["d_goal_m"]
        print(
            f"{p:<8}  {cold:13.1f} s  {s['p50']:6.2f} s {s['p95']:5.2f} s {s['max']:5.2f} s"
            f"  {100 * r['rollout_share']:6.0f} %"
            f"  {d['mean']:5.2f} / {d['p95']:5.2f} m          {r['reach']:.2f}"
            f"  ({r['collisions']} collisions)"
        )
    return 0


def _perf_peers(args: argparse.Namespace, platforms: tuple[str, ...]) -> int:
    from models.surrogate.checkpoint import load

    try:
        from services.bench.peers_compare import compare, plot
    except ImportError as exc:
        msg = f"wmplan perf --peers needs the peers extra: pip install 'wmplan[peers]' ({exc})"
        raise SystemExit(msg) from None
    models = {p: with_kernel(load(p)) for p in platforms}
    out = compare(models, args.family or 6, args.seed, log=log("perf"))
    if args.out:
        out["plot"] = str(plot(out, Path(args.out) / "perf_peers.png"))
    if args.json:
        print(json.dumps(_finite(out), indent=2))
        return 0
    budgets = out["budgets_s"]
    for p, r in out["platforms"].items():
        s = r["summary"]
        print(
            f"{p}: {s['missions']} generated missions; ours first within 1 % of the best J on "
            f"{100 * s['ours_first']:.0f} %, best peer's time / ours p50 "
            f"{s['speedup_vs_best_peer_p50']:.2f}"
        )
        print("  method   " + "  ".join(f"J/best@{b:g}s" for b in budgets) + "  within 1 %  t p50")
        for name, m in s["methods"].items():
            js = "  ".join(f"{m['J_over_best_p50'][str(b)]:10.3f}" for b in budgets)
            t = m["time_to_within_1pct_p50_s"]
            print(f"  {name:<7}  {js}  {m['within_1pct']:9.2f}  {t:5.2f} s")
    return 0


def _finite(obj):
    """``obj`` with infinities as None (JSON has no infinity)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def register(sub: argparse._SubParsersAction) -> None:
    """``perf``."""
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
    p.add_argument(
        "--family",
        type=positive_int,
        default=0,
        metavar="N",
        help="instead: plan N generated missions per platform, cold (a fresh process) and warm, "
        "with their executed goal distance",
    )
    p.add_argument("--seed", type=int, default=0, help="the generated family's seed")
    p.add_argument(
        "--peers",
        action="store_true",
        help="instead: our optimizer against CMA-ES, CEM, scipy DE and L-BFGS-B, and "
        "pytorch_mppi on per-tick commands, at equal wall-clock budgets on generated missions "
        "(--family N, default 6)",
    )
    p.add_argument("--out", help="with --peers: write perf_peers.png here")
