"""A whole planning flow on a short mission: one LLM call, MPC replans without the LLM."""

import json
from dataclasses import replace

import torch

from app.soak.ollama_stub import OllamaStub
from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission
from services.llm import OllamaClient
from services.planning.evaluate import execute
from services.planning.llm_skeleton import llm_skeleton
from services.planning.planner import plan_mission


def test_one_llm_call_per_mission_and_none_on_replan(monkeypatch) -> None:
    # a smaller search than the product's, to keep the suite fast; the algorithm is the same
    from services.planning import optimizer, replan

    short = replace(optimizer.DEFAULT, max_cd_rounds=6, adam_iters=3)
    monkeypatch.setattr(optimizer, "DEFAULT", short)
    monkeypatch.setattr(replan, "DEFAULT", replace(replan.DEFAULT, rounds=1))
    torch.manual_seed(0)
    m = Mission.model_validate(
        {"name": "short", "platform": "asv", "start": [0, 0, 0], "goal": [6, 1]}
    )
    model = physics_only_model("asv")
    answer = json.dumps(
        {
            "steps": [
                {"macro": "turn_right", "duration": 0.5},
                {"macro": "move_forward", "duration": 7},
            ]
        }
    )
    with OllamaStub() as srv:
        client = OllamaClient(host=srv.url, timeout_s=5)
        srv.answers = [answer]
        outcome = llm_skeleton(m, client)
        res = plan_mission(m, "grad_mpc", model, llm=outcome)
        trial = execute(m, res.skeleton, seed=1, model=model, mpc=True)
    assert client.calls == 1 and len(srv.requests) == 1
    assert res.llm["status"] == "ok" and res.candidates[0]["source"] == "llm"
    assert min(c["J"] for c in res.candidates) + 1e-6 >= res.J
    # one replan per control tick in which a step ended (zero-length steps share a tick)
    assert 1 <= len(trial.replans) <= len(res.skeleton.steps) - 1
    assert [r["step"] for r in trial.replans] == sorted({r["step"] for r in trial.replans})
    for r in trial.replans:
        assert r["threshold"] == 0.5 and isinstance(r["accepted"], bool)
    assert trial.d_goal_m < 1.5  # physics-only surrogate = the truth model at a coarser step
