"""The ``wmplan`` command line: one module per command group, each with its ``register``. Every
command accepts ``--json``: machine-readable output on stdout, logs on stderr."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from app.cli import map_cmds, model_cmds, perf_cmds, plan_cmds, service_cmds, vessel_cmds

GROUPS = (model_cmds, plan_cmds, perf_cmds, service_cmds, map_cmds, vessel_cmds)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wmplan",
        description="World-model-grounded LLM planning for marine robots near offshore wind farms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; exit 2 with the fix named when a checkpoint is missing or stale."""
    args = build_parser().parse_args(argv)
    from models.surrogate.checkpoint import CheckpointError
    from services.planning.malloc_tuning import keep_freed_memory

    keep_freed_memory()  # planning rounds reuse heap memory instead of page-faulting it in
    try:
        return int(args.func(args))
    except CheckpointError as exc:
        print(f"wmplan: {exc}", file=sys.stderr)
        return 2
