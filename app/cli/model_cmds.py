"""``wmplan validate | train | fit-drift``: the world models' checks, training and fit."""

from __future__ import annotations

import argparse
import json
import sys

from app.cli.common import command, floor_worlds, fraction, positive_int
from models.dynamics import PLATFORMS


def cmd_validate(args: argparse.Namespace) -> int:
    from models.validation.checks import run_checks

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
            from models.surrogate.checkpoint import load
            from models.validation.analytical import validate_surrogate
            from models.validation.hifi import hifi_report

            model = load(p)
            if args.sim == "hifi":
                rep["hifi"] = hifi_report(p, model, args.floor_worlds)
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


def cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from models.training.pipeline import run_training, train_config

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    given = {"max_minutes": args.max_minutes, "lr_schedule": args.lr_schedule}
    given = {k: v for k, v in given.items() if v is not None}  # the rest: each mode's defaults
    out = Path(args.out) if args.out else None
    if args.macro_run_fraction is not None and not args.hifi:
        raise SystemExit("wmplan: --macro-run-fraction needs --hifi (its runs are hi-fi)")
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


def cmd_fit_drift(args: argparse.Namespace) -> int:
    from pathlib import Path

    from models.training.pipeline import run_fit_drift

    try:
        card = run_fit_drift(
            args.platform,
            runs=args.runs,
            seed=args.seed,
            src=Path(args.src) if args.src else None,
            out=Path(args.out) if args.out else None,
            progress=not args.json,
            iterations=args.iterations,
        )
    except ValueError as exc:
        raise SystemExit(f"wmplan fit-drift: {exc}") from None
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


def register(sub: argparse._SubParsersAction) -> None:
    """``validate``, ``train`` and ``fit-drift``."""
    from models.training.train import LR_SCHEDULES

    p = command(
        sub,
        "validate",
        "component checks of the analytical simulators (exit 1 if one fails) and the surrogate's"
        " open-loop RMSE",
        cmd_validate,
    )
    p.add_argument("--platform", choices=(*PLATFORMS, "all"), required=True)
    p.add_argument(
        "--checks",
        action="store_true",
        help="only the twelve component checks (default: checks + surrogate RMSE table)",
    )
    p.add_argument("--seed", type=int, default=1000, help="seed of the validation set")
    p.add_argument(
        "--sim",
        choices=("analytical", "hifi"),
        default="analytical",
        help="hifi: 60 s open-loop RMSE vs the hi-fi simulator (macro trajectories)",
    )
    p.add_argument(
        "--floor-worlds",
        type=floor_worlds,
        default=0,
        metavar="K",
        help="with --sim hifi: also run the validation's commands in K (>= 2) more hi-fi worlds"
        " and report the floor (the validation's world from their mean) and each model's"
        " distance from that mean (default 0: off; 6 costs about a minute on 2 cores)",
    )

    p = command(sub, "train", "(re)train a surrogate checkpoint, with progress", cmd_train)
    p.add_argument("--platform", choices=PLATFORMS, required=True)
    p.add_argument("--transitions", type=positive_int, help="default: auv 500000, asv 200000")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="wall-clock budget (default: AUV 40, ASV 24; 15 with --hifi)",
    )
    p.add_argument(
        "--hifi",
        action="store_true",
        help="fine-tune the shipped residual on hi-fi transitions (default 250k), then fit the"
        " platform's mean drift, and write models/checkpoints/P-hifi.pt",
    )
    p.add_argument(
        "--macro-run-fraction",
        type=fraction,
        default=None,
        help="with --hifi: share of the data from 60 s macro runs, 0-1 (default 0.4)",
    )
    p.add_argument(
        "--lr-schedule",
        choices=LR_SCHEDULES,
        default=None,
        help="constant lr 1e-3, or cosine-annealed over the budget (default: cosine)",
    )
    p.add_argument("--max-epochs", type=positive_int, default=200)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch default)")
    p.add_argument("--out", help="checkpoint path (default: the shipped one)")
    p.add_argument("--no-validate", action="store_true", help="skip the RMSE table")

    p = command(
        sub,
        "fit-drift",
        "train --hifi's last stage alone: refit the hi-fi checkpoint's mean drift to 60 s hi-fi"
        " macro runs (the network stays frozen; ~15 min)",
        cmd_fit_drift,
    )
    p.add_argument("--platform", choices=PLATFORMS, required=True)
    p.add_argument(
        "--runs", type=positive_int, default=None, help="60 s hi-fi macro runs (default 800)"
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the runs (default 7777)")
    p.add_argument("--from", dest="src", help="checkpoint to start from (default P-hifi.pt)")
    p.add_argument(
        "--iterations",
        type=positive_int,
        default=2,
        help="Gauss-Newton steps from the drift it has (default 2)",
    )
    p.add_argument("--out", help="checkpoint path (default: the shipped P-hifi.pt)")
