"""``wmplan bench --suite skeletons``: the LLM skeleton characterization
(:mod:`services.bench.skeletons`), one table row per platform."""

from __future__ import annotations

import argparse

from app.cli.common import emit, llm_client, log
from models.dynamics import PLATFORMS


def cmd_bench_skeletons(args: argparse.Namespace) -> int:
    from models.surrogate.checkpoint import load
    from services.bench.skeletons import characterize_platform
    from services.llm.local import LocalModel
    from services.scenarios import all_missions
    from services.scenarios.generated import generated_missions

    if args.planners or args.sim or args.missions or args.disturbances or args.boxes:
        raise SystemExit("wmplan: --suite skeletons takes --platform, --trials, --llm, --seed")
    client = llm_client(args.llm)
    say = log("bench")
    say(f"skeletons from {client.backend} ({client.model})")
    platforms = PLATFORMS if (args.platform or "all") == "all" else (args.platform,)
    doc = {"backend": client.backend, "model": client.model, "platforms": {}}
    for p in platforms:
        bench = all_missions(p)
        missions = bench + generated_missions(p, len(bench), args.seed)

        def client_for(t: int, c=client):
            return c.with_seed(args.seed + t) if isinstance(c, LocalModel) else c

        doc["platforms"][p] = characterize_platform(
            client_for, missions, load(p), args.trials or 20, say
        )
    emit(doc, args.json, table(doc))
    return 0


def table(doc: dict) -> str:
    head = (
        f"skeletons from {doc['backend']} ({doc['model']})\n\n"
        "| platform | trials | valid, constrained | valid, free | topology (valid) | distinct "
        "| kept by the optimizer | J / best geometric (median) | s per call (p50, constrained "
        "/ free) |\n|---|---|---|---|---|---|---|---|---|"
    )
    rows = []
    for p, r in doc["platforms"].items():
        topo = ", ".join(f"{k} {v}" for k, v in sorted(r["topology"].items())) or "-"
        on, off = r["seconds_per_call_constrained"], r["seconds_per_call_unconstrained"]
        rows.append(
            f"| {p} | {r['trials']} | {r['valid_constrained']} | {r['valid_unconstrained']} "
            f"| {topo} | {r['distinct_skeletons']} | {r['kept_by_optimizer']} "
            f"| {r['J_over_best_geometric_median']} | {on.get('p50')} / {off.get('p50')} |"
        )
    return "\n".join([head, *rows])
