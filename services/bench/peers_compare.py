"""``wmplan perf --peers``: every method of :mod:`services.bench.peers` (and ``mppi``) on each
generated mission, with its J at the budgets, its time to within 1 % of the best J any method
found, and a summary: on how many missions ours got there first, and how much sooner than the
best peer (the median of ``best peer's time / ours``; a method that never got there counts as
infinitely late)."""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from pathlib import Path

import torch

from models.surrogate import HybridSurrogate
from services.bench.peers import (
    BUDGETS_S,
    METHODS,
    WITHIN,
    Points,
    Problem,
    best_at,
    problem,
    time_to,
)
from services.bench.peers_mppi import run_mppi
from services.scenarios.generated import generated_missions

ALL = {**METHODS, "mppi": run_mppi}
Log = Callable[[str], None]


def run_method(prob: Problem, name: str, budget_s: float, seed: int) -> Points:
    """One method on ``prob`` for ``budget_s``: its trace, ``[(s, best J)]``."""
    prob.trace.start()
    ALL[name](prob, budget_s, seed)
    return list(prob.trace.points)


def mission_rows(traces: dict[str, Points]) -> dict:
    """A mission's comparison from its methods' traces."""
    best = min(j for pts in traces.values() for _, j in pts)
    target = best * (1 + WITHIN) if best > 0 else best + WITHIN
    methods = {}
    for name, pts in traces.items():
        methods[name] = {
            "J_at": {str(b): best_at(pts, b) for b in BUDGETS_S},
            "final_J": pts[-1][1] if pts else math.inf,
            "time_to_within_1pct_s": time_to(pts, target),
            "trace": [[round(s, 4), j] for s, j in pts],
        }
    return {"best_J": best, "methods": methods}


def summary(missions: list[dict], peers: list[str]) -> dict:
    """Ours first (strictly sooner than every peer, or the only one to get there) on what share
    of missions; the median of best peer's time over ours; per method the median of J / best
    at each budget and the share of missions it got within 1 % of the best."""
    first, ratios = 0, []
    for m in missions:
        ours = m["methods"]["ours"]["time_to_within_1pct_s"]
        peer = min(m["methods"][p]["time_to_within_1pct_s"] for p in peers)
        first += ours < peer
        ratios.append(peer / ours if math.isfinite(ours) else 0.0)
    per = {}
    for name in ["ours", *peers]:
        rows = [m["methods"][name] for m in missions]
        per[name] = {
            "J_over_best_p50": {
                str(b): statistics.median(
                    r["J_at"][str(b)] / m["best_J"] for r, m in zip(rows, missions, strict=True)
                )
                for b in BUDGETS_S
            },
            "within_1pct": sum(math.isfinite(r["time_to_within_1pct_s"]) for r in rows) / len(rows),
            "time_to_within_1pct_p50_s": statistics.median(
                r["time_to_within_1pct_s"] for r in rows
            ),
        }
    return {
        "missions": len(missions),
        "ours_first": first / len(missions),
        "speedup_vs_best_peer_p50": statistics.median(ratios),
        "methods": per,
    }


def compare(
    models: dict[str, HybridSurrogate],
    n: int,
    seed: int,
    methods: tuple[str, ...] = tuple(ALL),
    budget_s: float = max(BUDGETS_S),
    log: Log = lambda _m: None,
) -> dict:
    """Every method on ``n`` generated missions per platform (seed ``seed``), each for
    ``budget_s`` of wall time (ours until its phases end). One untimed run of every method
    first on each platform's first mission, so no lazy initialization is timed."""
    peers = [m for m in methods if m != "ours"]
    out: dict = {"budgets_s": list(BUDGETS_S), "threads": torch.get_num_threads(), "platforms": {}}
    for platform, model in models.items():
        missions = generated_missions(platform, n, seed)
        warm = problem(model, missions[0])
        for name in methods:
            run_method(warm, name, 0.3, seed)
        rows = []
        for mission in missions:
            prob = problem(model, mission)
            traces = {name: run_method(prob, name, budget_s, seed) for name in methods}
            row = mission_rows(traces) | {"mission": mission.name, "skeletons": len(prob.lengths)}
            rows.append(row)
            log(
                f"{mission.name}: best J {row['best_J']:.3f}; to within 1 %: "
                + ", ".join(
                    f"{k} {v['time_to_within_1pct_s']:.2f} s" for k, v in row["methods"].items()
                )
            )
        out["platforms"][platform] = {"missions": rows, "summary": summary(rows, peers)}
    return out


def plot(result: dict, path: Path) -> Path:
    """Median over missions of ``J / best - 1`` against wall time, a panel a platform."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    plats = result["platforms"]
    fig, axes = plt.subplots(1, len(plats), figsize=(6 * len(plats), 4.2), squeeze=False)
    grid = np.geomspace(0.01, max(result["budgets_s"]), 80)
    for ax, (platform, r) in zip(axes[0], plats.items(), strict=True):
        names = list(r["missions"][0]["methods"])
        for name in names:
            gaps = []
            for m in r["missions"]:
                pts = [tuple(p) for p in m["methods"][name]["trace"]]
                gaps.append([best_at(pts, t) / m["best_J"] - 1 for t in grid])
            med = np.median(np.array(gaps), axis=0)
            ax.plot(grid, np.clip(med, 1e-4, None), label=name, lw=2 if name == "ours" else 1)
        ax.axhline(WITHIN, color="grey", ls=":", lw=1)
        ax.set(xscale="log", yscale="log", xlabel="wall time [s]", ylabel="median J / best - 1")
        ax.set_title(f"{platform}: {len(r['missions'])} generated missions")
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
