"""``wmplan serve | worker | soak | load-replan | keys``: the service and its operations."""

from __future__ import annotations

import argparse
import json

from app.cli.common import command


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


def register(sub: argparse._SubParsersAction) -> None:
    """``serve``, ``worker``, ``soak``, ``load-replan`` and ``keys``."""
    p_srv = command(
        sub,
        "serve",
        "API + in-process worker (+ embedded PostgreSQL when WMPLAN_DATABASE_URL is unset)",
        cmd_serve,
    )
    p_srv.add_argument("--host", default="127.0.0.1")
    p_srv.add_argument("--port", type=int, default=8000)
    p_srv.add_argument("--no-worker", action="store_true", help="API only (run `wmplan worker`)")

    p_wrk = command(
        sub, "worker", "a Procrastinate worker only (any number of machines)", cmd_worker
    )
    p_wrk.add_argument("--metrics-port", type=int, help="serve this worker's Prometheus metrics")

    p_soak = command(
        sub,
        "soak",
        "attacks, faults, scale-out and load against real processes on loopback: the "
        "reliability report (minutes)",
        cmd_soak,
    )
    p_soak.add_argument("--quick", action="store_true", help="fewer missions, kills, seconds")
    p_soak.add_argument("--out", help="write the report (Markdown), e.g. docs/reliability.md")

    p_ld = command(
        sub,
        "load-replan",
        "vessels replanning at a fixed rate against a fresh wmplan serve: replans/s, "
        "p50 / p99, errors",
        cmd_load_replan,
    )
    p_ld.add_argument("--vessels", type=int, default=16)
    p_ld.add_argument("--rate", type=float, default=2.0, help="reports per second per vessel")
    p_ld.add_argument("--duration", type=float, default=60.0, help="seconds")
    p_ld.add_argument(
        "--compile", action="store_true", help="compiled rollouts (waits for the warm-up first)"
    )

    p_keys = sub.add_parser("keys", help="API keys")
    ksub = p_keys.add_subparsers(dest="keys_cmd", required=True)
    p_kc = command(ksub, "create", "create a key (printed once)", cmd_keys)
    p_kc.add_argument("--role", choices=("operator", "vessel", "viewer"), required=True)
    p_kc.add_argument("--vehicle", help="vehicle id (vessel keys only)")
    p_kc.add_argument("--name", default="", help="a label for listings")
    p_kc.add_argument(
        "--expires-in-days",
        type=float,
        help="the key stops working after this many days (default: never)",
    )
    p_kl = command(ksub, "list", "the keys (id, prefix, role, state; never the key)", cmd_keys)
    p_kl.add_argument("--all", action="store_true", help="include revoked and expired keys")
    p_kr = command(ksub, "revoke", "revoke a key by its id (from keys list)", cmd_keys)
    p_kr.add_argument("id")
