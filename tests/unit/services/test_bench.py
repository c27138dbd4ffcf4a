"""The bench aggregation and a one-mission, one-trial run through the CLI."""

import json
from dataclasses import replace

from app.cli import main
from services.bench.tables import aggregate, table_md


def test_aggregate_counts_like_the_paper() -> None:
    rows = [
        {
            "platform": "asv",
            "planner": "gradient",
            "trials": [
                {"d_goal_m": 0.2, "reached": True, "collisions": 0},
                {"d_goal_m": 1.4, "reached": False, "collisions": 2},
            ],
        }
    ]
    (r,) = aggregate(rows)
    assert r["collision_free"] == 0.5 and r["goal_reach"] == 0.5
    assert abs(r["dist_m"] - 0.8) < 1e-12 and abs(r["dist_std_m"] - 0.6) < 1e-12
    assert r["collisions"] == 1.0 and r["within_1_5m"] == 1.0
    md = table_md({"sim": "hifi", "trials": 2, "seeds": [0, 1], "rows": [r]})
    assert "| asv | gradient | 0.50 | 0.50 | 1.00 | 0.80 +- 0.60 | 1.0 | - | - | - |" in md
    assert md.startswith("Hi-fi-simulator")  # the title names the simulator the trials ran in


def test_bias_and_spread_split_a_rows_misses() -> None:
    # Mission a: both trials end 2 m east of the goal, 1.2 m apart: bias 2, spreads 0.6 each,
    # so neither reached the goal but both would have with the bias removed. Mission b: ends
    # at the goal and 3 m north of it: mean 1.5 m north, spreads 1.5 each.
    rows = [
        {
            "platform": "asv",
            "planner": "gradient",
            "goal": [10.0, 0.0],
            "trials": [
                {"d_goal_m": 2.1, "reached": False, "collisions": 0, "end": [12.0, 0.6]},
                {"d_goal_m": 2.1, "reached": False, "collisions": 0, "end": [12.0, -0.6]},
            ],
        },
        {
            "platform": "asv",
            "planner": "gradient",
            "goal": [0.0, 5.0],
            "trials": [
                {"d_goal_m": 0.0, "reached": True, "collisions": 0, "end": [0.0, 5.0]},
                {"d_goal_m": 3.0, "reached": False, "collisions": 0, "end": [0.0, 8.0]},
            ],
        },
    ]
    (r,) = aggregate(rows)
    assert abs(r["bias_m"] - (2.0 + 1.5) / 2) < 1e-12
    assert abs(r["spread_m"] - (0.6 + 0.6 + 1.5 + 1.5) / 4) < 1e-12
    assert r["goal_reach"] == 0.25 and r["reach_if_unbiased"] == 0.5
    md = table_md({"sim": "hifi", "trials": 2, "seeds": [0, 1], "rows": [r]})
    assert "| 1.75 | 1.05 | 0.50 |" in md


def test_bench_cli_one_mission(tmp_path, capsys, monkeypatch) -> None:
    from services import scenarios
    from services.planning import optimizer

    real = scenarios.all_missions  # straight_line shortened 30 -> 8 m: the executions' cost
    monkeypatch.setattr(
        scenarios,
        "all_missions",
        lambda p: [
            m.model_copy(update={"goal": [8.0, 0.0]}) if m.name == "straight_line" else m
            for m in real(p)
        ],
    )
    short = replace(optimizer.DEFAULT, max_cd_rounds=2, adam_iters=1)
    monkeypatch.setattr(optimizer, "DEFAULT", short)
    args = [
        "bench",
        "--platform",
        "asv",
        "--planners",
        "uniform,no_wm",
        "--trials",
        "1",
        "--missions",
        "straight_line",
        "--no-llm",
        "--out",
        str(tmp_path),
        "--json",
    ]
    rc = main(args)
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["trials"] == 1 and doc["seeds"] == [0]
    assert doc["disturbances"] == ["start", "current"]  # by default a trial perturbs both
    assert doc["replan_search"] == "local"  # the service's bounded replan by default
    assert {r["planner"] for r in doc["rows"]} == {"uniform", "no_wm"}
    ends = [t["executed"][-1][0] for m in doc["missions"] for t in m["trials"]]
    assert len(ends) == 2 and max(ends) < 15.0  # the shortened mission ran (8 m, not 30)
    assert set(doc["rows"][0]) == {
        "platform",
        "planner",
        "collision_free",
        "goal_reach",
        "within_1_5m",
        "dist_m",
        "dist_std_m",
        "collisions",
        "bias_m",
        "spread_m",
        "reach_if_unbiased",
    }
    for r in doc["rows"]:  # one trial per mission: it is its own mean, the miss all bias
        assert abs(r["bias_m"] - r["dist_m"]) < 1e-9 and r["spread_m"] == 0.0
    no_wm = next(m for m in doc["missions"] if m["planner"] == "no_wm")
    assert no_wm["durations_source"] == "naive_kinematics"
    assert (tmp_path / "results.json").exists() and (tmp_path / "table.md").exists()
    png = tmp_path / "plots" / "asv_straight_line.png"
    assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"


def test_auv_plot_has_a_3d_view(tmp_path) -> None:
    from services.bench.plots import plot_mission
    from services.scenarios import load_mission

    m = load_mission("auv", "avoid_turbine")
    rows = [{"planner": "gradient", "trials": [{"executed": [[0, 0, 5], [5, 1, 5], [10, 0, 6]]}]}]
    out = plot_mission(m, rows, tmp_path / "auv.png")
    assert out.stat().st_size > 10_000


def test_guard_ablation_rows_side_by_side(monkeypatch) -> None:
    from models.surrogate.checkpoint import physics_only_model
    from services.bench.tables import run_bench
    from services.domain import Mission
    from services.planning import optimizer, replan

    short = replace(optimizer.DEFAULT, max_cd_rounds=2, adam_iters=1)
    monkeypatch.setattr(optimizer, "DEFAULT", short)
    monkeypatch.setattr(replan, "DEFAULT", replace(replan.DEFAULT, rounds=1))
    m = Mission.model_validate(
        {"name": "short", "platform": "asv", "start": [0, 0, 0], "goal": [6, 1]}
    )
    from services.bench import tables

    planned = []
    real_plan = tables.plan_mission
    monkeypatch.setattr(
        tables, "plan_mission", lambda *a, **k: planned.append(a[1]) or real_plan(*a, **k)
    )
    model = physics_only_model("asv")
    doc = run_bench(
        {"asv": model},
        {"asv": [m]},
        ["grad_mpc", "grad_mpc_noguard", "gradient"],
        trials=1,
        log=lambda _: None,
    )
    on, off, grad = doc["missions"]
    assert (on["planner"], off["planner"]) == ("grad_mpc", "grad_mpc_noguard")
    assert planned == ["gradient"]  # grad_mpc starts from the gradient plan: planned once
    assert on["steps"] == off["steps"] == grad["steps"]
    assert (on["guard"], off["guard"], grad["guard"]) == (True, False, False)
    assert on["trials"][0]["replans"] >= 1 and off["trials"][0]["replans_rejected"] == 0
    # a rejected replan is a collapsed one; without the guard a collapse is counted, not kept
    assert on["trials"][0]["replans_rejected"] == on["trials"][0]["replans_collapsed"]
    ratio = off["trials"][0]["replan_min_ratio"]  # the smallest proposed / warm total
    assert ratio is not None and ratio >= 0.0
    collapse = replan.guard_threshold(m.environment.wave_hs)  # calm: 0.5 x the warm start
    assert (ratio < collapse) == (off["trials"][0]["replans_collapsed"] > 0)  # counted, not kept
    assert grad["trials"][0]["replan_min_ratio"] is None  # no replans, no ratio
    assert grad["trials"][0]["replans"] == 0  # open loop
    assert [r["planner"] for r in doc["rows"]] == ["grad_mpc", "grad_mpc_noguard", "gradient"]


def test_disturbances_option_names_every_trial_perturbation() -> None:
    import pytest

    from app.cli.common import ALL_DISTURBANCES
    from app.cli.common import disturbances as _disturbances
    from services.planning.evaluate import DISTURBANCES

    assert _disturbances(ALL_DISTURBANCES) == DISTURBANCES  # the default is all of them
    assert _disturbances("none") == () and _disturbances("current") == ("current",)
    with pytest.raises(SystemExit, match="unknown disturbance.*'wind'"):
        _disturbances("start,wind")
    md = table_md({"sim": "analytical", "trials": 1, "seeds": [0], "rows": [], "disturbances": []})
    assert "disturbances: none" in md.splitlines()[0]


def test_replan_option_offers_every_replan_search() -> None:
    from app import cli
    from app.cli import common
    from services.planning import replan

    assert common.REPLAN_SEARCHES == replan.REPLAN_SEARCHES
    from app.cli.plan_cmds import bench_runs

    assert cli.build_parser().parse_args(["bench", "--replan", "full"]).replan == "full"
    assert bench_runs(cli.build_parser().parse_args(["bench"]))[1][0].replan == "local"
    md = table_md(
        {
            "sim": "hifi",
            "trials": 1,
            "seeds": [0],
            "rows": [],
            "disturbances": [],
            "replan_search": "full",
        }
    )
    assert "replan search: full" in md.splitlines()[0]


def test_every_suite_names_known_settings_and_owns_them() -> None:
    """Each suite's runs name planners, platforms, missions, disturbances and searches that
    exist (a typo would otherwise surface minutes into a run), and ``--suite`` refuses the flags
    it sets itself."""
    import pytest

    from app import cli
    from app.cli.plan_cmds import bench_runs
    from services.bench.suites import SUITES
    from services.bench.tables import BENCH_PLANNERS
    from services.planning.evaluate import check_disturbances
    from services.planning.replan import REPLAN_SEARCHES
    from services.scenarios import all_missions

    for name, suite in SUITES.items():
        if name == "skeletons":  # no bench runs: its own command (test_bench_skeletons_cli)
            assert not suite.runs
            continue
        label, runs = bench_runs(cli.build_parser().parse_args(["bench", "--suite", name]))
        assert label == name and runs == list(suite.runs) and runs
        for run in runs:
            assert set(run.planners) <= set(BENCH_PLANNERS) and run.trials >= 1
            assert check_disturbances(run.disturbances) == run.disturbances
            assert run.replan in REPLAN_SEARCHES and run.sim in ("analytical", "hifi")
            for platform in run.platforms:
                names = {m.name for m in all_missions(platform)}
                assert set(run.missions) <= names, (name, platform, run.missions)
            assert run.boxes == "hand" or run.platforms == ("asv",)
    with pytest.raises(SystemExit, match="sets --planners"):
        bench_runs(cli.build_parser().parse_args(["bench", "--suite", "paper", "--planners", "x"]))


def test_a_suite_runs_each_of_its_runs_and_reports_them_by_label(capsys, monkeypatch) -> None:
    from services import scenarios
    from services.bench import suites

    real = scenarios.all_missions  # straight_line shortened 30 -> 8 m: the executions' cost
    monkeypatch.setattr(
        scenarios,
        "all_missions",
        lambda p: [m.model_copy(update={"goal": [8.0, 0.0]}) for m in real(p)][:1],
    )
    one = suites.BenchRun("x", platforms=("asv",), planners=("no_wm",), trials=1)
    tiny = suites.Suite("two one-trial runs", (one, replace(one, label="y", disturbances=())))
    monkeypatch.setitem(suites.SUITES, "tiny", tiny)
    assert main(["bench", "--suite", "tiny", "--no-llm", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["suite"] == "tiny" and [r["label"] for r in doc["runs"]] == ["x", "y"]
    assert [r["result"]["disturbances"] for r in doc["runs"]] == [["start", "current"], []]
    assert doc["runs"][1]["settings"]["disturbances"] == []
    assert main(["bench", "--suite", "tiny", "--no-llm"]) == 0
    text = capsys.readouterr().out
    assert text.index("## x") < text.index("## y")


def test_skeleton_characterization_counts_valid_answers_and_plans_each_distinct_one() -> None:
    """A scripted model: under the schema it answers a direct then a left detour, without it
    prose. Both constrained answers are valid and planned beside the geometric candidates;
    no free answer is."""
    from models.surrogate.checkpoint import load
    from services.bench.skeletons import characterize_platform, topology
    from services.llm.base import LLMReply
    from services.scenarios import all_missions

    class Scripted:
        backend, model, calls = "scripted", "s", 0

        def chat_json(self, system, user, schema, images=None) -> LLMReply:
            self.calls += 1
            if schema is None:
                text = "You're on a tower. Go left."
            elif self.calls == 1:
                text = json.dumps({"steps": [{"macro": "move_forward", "duration": 8}]})
            else:
                text = json.dumps(
                    {
                        "steps": [
                            {"macro": "turn_left", "duration": 2},
                            {"macro": "move_forward", "duration": 8},
                        ]
                    }
                )
            return LLMReply(text, "s", 0.01, "h", "scripted")

    mission = all_missions("asv")[0].model_copy(update={"goal": [8.0, 0.0]})
    client = Scripted()
    row = characterize_platform(lambda t: client, [mission], load("asv"), 2)
    assert client.calls == 4  # one constrained and one free question per trial
    assert row["valid_constrained"] == 1.0 and row["valid_unconstrained"] == 0.0
    assert row["unconstrained_failures"] == {"answer is not JSON": 2}
    assert row["topology"] == {"direct": 1, "detour_left": 1} and row["distinct_skeletons"] == 2
    assert 0.0 <= row["kept_by_optimizer"] <= 1.0 and row["J_over_best_geometric_median"] > 0
    assert (
        topology(["turn_left", "move_forward", "turn_right", "move_forward", "turn_left"])
        == "multi_turn"
    )
