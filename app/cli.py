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
        rep: dict = {"platform": p, "checks": [r.as_dict() for r in results]}
        if not args.checks:
            from models.checkpoint_io import CheckpointError, load
            from models.validation import validate_surrogate

            try:
                model = load(p)
            except CheckpointError as exc:
                print(f"wmplan: {exc}", file=sys.stderr)
                return 2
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
            if "maneuver_120s" in rep:
                mv = rep["maneuver_120s"]
                print(
                    f"  120 s maneuver: final position error {mv['final_position_error_m']:.4f} m,"
                    f" energy R^2 {mv['energy_r2']:.6f}"
                )
    return 1 if failed else 0


def cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from models.training.pipeline import run_training
    from models.training.train import TrainConfig

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    cfg = TrainConfig(seed=args.seed, max_minutes=args.max_minutes, max_epochs=args.max_epochs)
    card = run_training(args.platform, n_transitions=args.transitions, seed=args.seed, cfg=cfg,
                        out=Path(args.out) if args.out else None,
                        validate=not args.no_validate, progress=not args.json)  # fmt: skip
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
                print(
                    f"  {h:>3} s position RMSE {v['position_m']:.5f} m "
                    f"(physics-only {b['position_m']:.5f} m)"
                )
    return 0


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
        "--checks",
        action="store_true",
        help="only the twelve component checks (default: checks + surrogate RMSE table)",
    )
    p_val.add_argument("--seed", type=int, default=1000, help="seed of the validation set")
    p_val.add_argument("--json", action="store_true", help="machine-readable output")
    p_val.set_defaults(func=cmd_validate)

    p_tr = sub.add_parser("train", help="(re)train a surrogate checkpoint, with progress")
    p_tr.add_argument("--platform", choices=PLATFORMS, required=True)
    p_tr.add_argument("--transitions", type=int, help="default: auv 500000, asv 200000")
    p_tr.add_argument("--seed", type=int, default=0)
    p_tr.add_argument("--max-minutes", type=float, default=40.0, help="wall-clock budget")
    p_tr.add_argument("--max-epochs", type=int, default=200)
    p_tr.add_argument("--threads", type=int, default=0, help="torch threads (0: torch default)")
    p_tr.add_argument("--out", help="checkpoint path (default: the shipped one)")
    p_tr.add_argument("--no-validate", action="store_true", help="skip the RMSE table")
    p_tr.add_argument("--json", action="store_true", help="print the model card")
    p_tr.set_defaults(func=cmd_train)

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
