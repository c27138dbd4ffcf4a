"""The perf latency pieces on one short mission (smoke: shapes and the oracle agreement; the
numbers themselves come from ``wmplan perf``, never from a test)."""

from dataclasses import replace

from models.surrogate.checkpoint import physics_only_model
from services.bench import latency
from services.domain import Mission
from services.planning import optimizer

SHORT = Mission.model_validate(
    {"name": "straight_line", "platform": "asv", "start": [0, 0, 0], "goal": [4, 1]}
)


def test_latency_and_reference_comparison(monkeypatch) -> None:
    monkeypatch.setattr(latency, "all_missions", lambda platform: [SHORT])
    short = replace(optimizer.DEFAULT, max_cd_rounds=1, adam_iters=1)
    monkeypatch.setattr(optimizer, "DEFAULT", short)
    models = {"asv": physics_only_model("asv")}
    out = latency.plan_and_replan_latency(models, compiled=False)
    assert out["plan_latency_s"]["p50"] > 0 and len(out["plan_latency_s"]["missions"]) == 1
    assert len(out["replan_latency_s"]["missions"]) == 1
    # phase 1 only: the phase-2 rounds' agreement (and their re-scored incumbents) is
    # test_batched_optimizer_matches_the_reference's; each eager oracle round costs ~40 s here
    cmp = latency.reference_comparison(models, cd_rounds=0)
    row = cmp["reference_missions"][0]
    # the same candidates, one at a time (phase 1 re-scores no incumbents)
    assert row["rescored_batched"] == 0 and row["rollouts_batched"] > 0
    assert row["rollouts_reference"] == row["rollouts_batched"] - row["rescored_batched"]
    assert cmp["j_ratio_vs_reference"] <= 1.001
    assert short == optimizer.DEFAULT  # the comparison's budget is its own, passed in


def test_family_latency_summarizes_warm_plans(monkeypatch) -> None:
    from services.bench import family

    monkeypatch.setattr(family, "generated_missions", lambda p, n, seed: [SHORT] * n)
    monkeypatch.setattr(optimizer, "DEFAULT", replace(optimizer.DEFAULT, max_cd_rounds=1))
    out = family.family_latency({"asv": physics_only_model("asv")}, 2, 0, False, cold=False)
    r = out["family"]["platforms"]["asv"]
    assert len(r["missions"]) == 2 and r["cold"] is None and r["rollouts"] == "eager"
    assert 0 < r["plan_s"]["p50"] <= r["plan_s"]["p95"] <= r["plan_s"]["max"]
    assert r["d_goal_m"]["mean"] < 1.0 and r["reach"] == 1.0 and r["collisions"] == 0
    assert 0 < r["rollout_share"] < 1  # the rollouts' part of the plans' time
    assert all(0 < m["rollout_s"] < m["plan_s"] for m in r["missions"])


def test_quantile_interpolates_between_order_statistics() -> None:
    from services.bench.family import quantile

    assert quantile([3.0, 1.0, 2.0, 4.0], 0.5) == 2.5
    assert quantile([1.0, 2.0], 0.95) == 1.95 and quantile([5.0], 0.95) == 5.0
    assert quantile([], 0.5) != quantile([], 0.5)  # nan
