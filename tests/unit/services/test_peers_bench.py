"""``wmplan perf --peers``: every method scores only durations the planner could fly, through the
one traced evaluator, and the summary reads the traces right (the numbers themselves come from
the command, never from a test)."""

import math

import pytest
import torch

from models.surrogate.checkpoint import physics_only_model
from services.bench import peers
from services.bench.peers_compare import ALL, mission_rows, run_method, summary
from services.domain import Mission

TOWER = Mission.model_validate(
    {
        "name": "one_tower",
        "platform": "asv",
        "start": [0, 0, 0],
        "goal": [8, 0],
        "boxes": [{"center": [4, 0.3], "half": [0.6, 0.6]}],
    }
)


def test_the_summary_counts_who_got_within_1_percent_first() -> None:
    first = mission_rows({"ours": [(0.1, 2.0), (0.3, 1.0)], "cma": [(0.05, 1.5), (1.2, 1.005)]})
    assert first["best_J"] == 1.0
    assert first["methods"]["ours"]["time_to_within_1pct_s"] == 0.3
    assert first["methods"]["cma"]["time_to_within_1pct_s"] == 1.2
    assert first["methods"]["cma"]["J_at"]["0.25"] == 1.5  # its best by then
    # here a peer found a J 5 % lower, which ours never came within 1 % of
    beaten = mission_rows({"ours": [(0.2, 1.05)], "cma": [(2.0, 1.0)]})
    assert math.isinf(beaten["methods"]["ours"]["time_to_within_1pct_s"])
    s = summary([first, beaten], ["cma"])
    assert s["ours_first"] == 0.5
    assert s["speedup_vs_best_peer_p50"] == pytest.approx((1.2 / 0.3 + 0.0) / 2)
    assert s["methods"]["cma"]["within_1pct"] == 1.0 and s["methods"]["ours"]["within_1pct"] == 0.5


@pytest.mark.slow
def test_every_method_scores_only_flyable_durations_and_its_trace_only_improves() -> None:
    prob = peers.problem(physics_only_model("asv"), TOWER)
    traced = prob.ev.evaluate
    seen: list[torch.Tensor] = []

    def spy(batch, base=None):
        d = batch.durations.detach()
        rows = (batch.macro_idx[:, None] == prob.nominal.macro_idx[None]).all(-1)  # (M, N)
        owner = rows.float().argmax(1)
        assert rows.any(1).all(), "a candidate on a skeleton that is not the mission's"
        assert (d >= 0).all() and (d <= prob.ceiling[owner] + 1e-6).all()
        assert (d * (1 - prob.mask[owner]) == 0).all(), "a padded step given a duration"
        seen.append(d)
        return traced(batch, base)

    prob.ev.evaluate = spy
    nominal = float(traced(prob.nominal).J.min())
    for name in ALL:
        seen.clear()
        points = run_method(prob, name, 0.3, seed=0)
        assert points, name
        if name != "mppi":  # MPPI scores its command sequences itself
            assert seen, name
        js = [j for _, j in points]
        assert js == sorted(js, reverse=True) and len(set(js)) == len(js), name  # improving
        if name in ("lbfgsb", "mppi"):  # their first score is the shot durations'
            assert js[0] == pytest.approx(nominal, rel=1e-4, abs=1e-4), name
