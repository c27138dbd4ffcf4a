"""Named benchmark suites (``wmplan bench --suite NAME``): each is data, one or more bench runs
whose settings a table in ``docs/results.md`` was measured with, so an ablation is reproduced by
its name rather than by a remembered flag combination."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class BenchRun:
    """One ``wmplan bench`` run: the settings that define its table (the rest, ``--compile``,
    ``--no-llm``, ``--seed``, ``--out``, ``--json``, stay the caller's)."""

    label: str
    platforms: tuple[str, ...] = ("auv", "asv")
    planners: tuple[str, ...] = ("grad_mpc", "gradient", "gradient_robust", "uniform", "no_wm")
    trials: int = 3
    sim: str = "analytical"
    missions: tuple[str, ...] = ()  # empty: every mission of the platform
    disturbances: tuple[str, ...] = ("start", "current")
    replan: str = "local"
    boxes: str = "hand"
    map_extras: bool = False
    family: int = 0  # > 0: that many generated missions (services.scenarios.generated) instead
    hulls: bool = False  # hi-fi only: trial seed s flies hull s of models.sim.hulls
    report_s: float = 0.0  # > 0: MPC rows also replan this often inside a step


@dataclass(frozen=True)
class Suite:
    description: str
    runs: tuple[BenchRun, ...] = field(default_factory=tuple)


SUITES: dict[str, Suite] = {
    "skeletons": Suite(
        "the LLM's skeletons, with and without the schema forced: valid share, topology, how "
        "often the optimizer keeps them and their J against the geometric candidates' "
        "(services/bench/skeletons.py; --trials, --platform and --llm apply)"
    ),
    "paper": Suite(
        "the paper's planning table in the truth simulator, both platforms, every planner",
        (BenchRun("truth simulator"),),
    ),
    "transfer": Suite(
        "the transfer table: every planner in the hi-fi simulator, 10 trials",
        (BenchRun("hi-fi simulator", trials=10, sim="hifi"),),
    ),
    "disturbance-split": Suite(
        "the open-loop plans under each trial disturbance alone, and under none (the paper's"
        " comparable row)",
        tuple(
            BenchRun(
                f"gradient, disturbances: {', '.join(d) or 'none'}",
                planners=("gradient",),
                disturbances=d,
            )
            for d in (("start", "current"), ("current",), ("start",), ())
        ),
    ),
    "guard-ablation": Suite(
        "grad_mpc with and without the trust-region guard, side by side (hi-fi, the paper's"
        " replanner)",
        (
            BenchRun(
                "AUV slalom, full replan",
                platforms=("auv",),
                planners=("grad_mpc", "grad_mpc_noguard"),
                sim="hifi",
                missions=("slalom",),
                trials=10,
                replan="full",
            ),
        ),
    ),
    "telemetry": Suite(
        "grad_mpc replanning from the sensor's full state, and from what a vessel measures only"
        " (thrust, charge and autopilot state estimated), side by side",
        (BenchRun("full state vs measured", planners=("grad_mpc", "grad_mpc_measured")),),
    ),
    "hulls": Suite(
        "the ASV on generated missions (1-4 towers, 15-40 m) in the hi-fi simulator, each trial"
        " a different hull (thrusters, lag, drag perturbed: models/sim/hulls.py), reporting"
        " measured telemetry: open loop, replanned after each step, and every 2 s inside steps",
        tuple(
            BenchRun(
                label,
                platforms=("asv",),
                planners=planners,
                sim="hifi",
                trials=3,
                family=3,
                hulls=True,
                report_s=report_s,
            )
            for label, planners, report_s in (
                ("reports after each step", ("gradient", "grad_mpc_measured"), 0.0),
                ("reports every 2 s", ("grad_mpc_measured",), 2.0),
            )
        ),
    ),
    "map-boxes": Suite(
        "the paper's drop-in check: ASV missions on boxes the map pipeline extracts from chart"
        " renderings, against the hand-specified boxes",
        tuple(
            BenchRun(
                f"{boxes} boxes",
                platforms=("asv",),
                planners=("grad_mpc", "gradient"),
                missions=("avoid_tower", "slalom"),
                trials=5,
                boxes=boxes,
            )
            for boxes in ("map", "hand")
        ),
    ),
}
