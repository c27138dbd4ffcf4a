"""Replans of several vessels solved as one batched rollout answer what each gets alone."""

from __future__ import annotations

import pytest
import torch

from models.surrogate.checkpoint import load
from services.planning.geometric import geometric_candidates
from services.planning.planner import start_state
from services.planning.replan import ReplanProblem, replan, replan_many
from services.scenarios import all_missions


def _problems(platform: str, model) -> list[ReplanProblem]:
    """One problem per benchmark mission: its first geometric skeleton from the second step on,
    from a start nudged off the plan, each mission's own current and boxes."""
    g = torch.Generator().manual_seed(0)
    out = []
    for k, m in enumerate(all_missions(platform)):
        sk = geometric_candidates(m)[0]
        x = start_state(model, m).clone()
        pos = list(model.vehicle.pos_idx)
        x[pos] += 0.3 * torch.randn(len(pos), generator=g)
        steps = sk.steps[1:] if k % 2 else sk.steps  # skeletons of different lengths
        out.append(
            ReplanProblem(m, [s.macro for s in steps], [s.duration for s in steps], x, 0.2 * k)
        )
    return out


@pytest.mark.parametrize("platform", ["asv", "auv"])
def test_a_batch_of_replans_answers_each_what_it_gets_alone(platform: str) -> None:
    model = load(platform, "hifi")  # the residual network in the loop (its matmuls batch)
    problems = _problems(platform, model)
    together = replan_many(model, problems)
    for p, got in zip(problems, together, strict=True):
        alone = replan(model, p.mission, p.macros, p.warm, p.measured, wave_hs=p.wave_hs)
        assert got.accepted == alone.accepted and got.reason == alone.reason
        assert got.durations == pytest.approx(alone.durations, abs=1e-4)
        assert pytest.approx(alone.J, rel=1e-4, abs=1e-5) == got.J
        assert got.predicted_d_goal_m == pytest.approx(alone.predicted_d_goal_m, abs=1e-4)
    assert len({tuple(d.durations) for d in together}) == len(problems)  # distinct answers


def test_one_model_per_batch() -> None:
    asv = load("asv")
    p = _problems("asv", asv)[:1]
    with pytest.raises(ValueError, match="same platform"):
        replan_many(asv, p + _problems("auv", load("auv"))[:1])
