"""``wmplan vessel``: the onboard MAVLink bridge (``services.vessel.bridge``)."""

from __future__ import annotations

import argparse
import os
import sys

from app.cli.common import command, emit, number


def cmd_vessel(args: argparse.Namespace) -> int:
    from services.vessel.bridge import BridgeConfig, VesselBridge

    key = args.key or os.environ.get("WMPLAN_API_KEY")
    if not key:
        print("wmplan: give --key or set WMPLAN_API_KEY (a vessel key)", file=sys.stderr)
        return 2
    cfg = BridgeConfig(
        mavlink=args.mavlink,
        api=args.api,
        key=key,
        plan_id=args.plan,
        setpoint_hz=args.setpoint_hz,
        report_s=args.report_s,
    )
    lines: list[str] = []

    def say(msg: str) -> None:
        lines.append(msg)
        print(msg, file=sys.stderr, flush=True)

    code = VesselBridge(cfg, log=say).run()
    emit({"exit_code": code, "log": lines}, args.json, lines[-1] if lines else "")
    return code


def register(sub: argparse._SubParsersAction) -> None:
    p = command(
        sub,
        "vessel",
        "fly a plan on an ArduRover / ArduSub vehicle over MAVLink, replanning as it goes",
        cmd_vessel,
    )
    p.add_argument(
        "--mavlink",
        required=True,
        help="pymavlink connection: udpin:0.0.0.0:14550, tcp:127.0.0.1:5760, /dev/ttyACM0",
    )
    p.add_argument("--plan", required=True, help="the plan id (GET /v1/plans/{id})")
    p.add_argument("--api", default="http://127.0.0.1:8000", help="the service's base URL")
    p.add_argument("--key", help="a vessel key for the plan's vehicle (or WMPLAN_API_KEY)")
    p.add_argument(
        "--setpoint-hz", type=number, default=4.0, help="set-point stream rate (default 4)"
    )
    p.add_argument(
        "--report-s",
        type=number,
        default=2.0,
        help="seconds between reports inside a step (default 2)",
    )
