"""The ``wmplan`` command line. Every command accepts ``--json``: machine-readable output on
stdout, logs on stderr."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from models.dynamics import PLATFORMS


def _print(obj: dict, as_json: bool, text: str) -> None:
    print(json.dumps(obj, indent=2) if as_json else text)


def cmd_validate(args: argparse.Namespace) -> int:
    from models.dynamics.checks import run_checks

    platforms = PLATFORMS if args.platform == "all" else (args.platform,)
    reports = []
    failed = 0
    for p in platforms:
        results = run_checks(p)
        failed += sum(not r.passed for r in results)
        reports.append({"platform": p, "checks": [r.as_dict() for r in results]})
    if args.json:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    else:
        for rep in reports:
            n_ok = sum(c["passed"] for c in rep["checks"])
            print(f"{rep['platform']}: {n_ok}/{len(rep['checks'])} component checks passed")
            for c in rep["checks"]:
                print(f"  [{'PASS' if c['passed'] else 'FAIL'}] {c['name']}: {c['detail']}")
    return 1 if failed else 0


def cmd_serve(args: argparse.Namespace) -> int:
    from app.placeholder_server import serve

    serve(args.host, args.port)
    return 0


def build_parser() -> argparse.ArgumentParser:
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
        "--checks", action="store_true", help="run the twelve component checks (the default)"
    )
    p_val.add_argument("--json", action="store_true", help="machine-readable output")
    p_val.set_defaults(func=cmd_validate)

    p_srv = sub.add_parser("serve", help="run the HTTP service (placeholder until the API lands)")
    p_srv.add_argument("--host", default="127.0.0.1")
    p_srv.add_argument("--port", type=int, default=8000)
    p_srv.add_argument("--json", action="store_true", help="accepted for the CLI contract")
    p_srv.set_defaults(func=cmd_serve)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
