"""Plan one mission: skeletons (LLM once + geometric candidates), then durations.

For :data:`SHOT_PLANNERS` the geometric routes are timed by shooting through the planning
model (:mod:`services.planning.shooting`) before the optimizer's phases (the AUV's also keep
their nominal-duration skeletons beside the shot ones); ``uniform`` and ``no_wm`` keep the
routes' nominal durations, so the paper's ablation rows (phase 1 only, no world model) mean
what they did.

Planners: ``gradient`` (phases 1-3), ``grad_mpc`` (the same plan, replanned during execution),
``gradient_robust`` (phases 1-3 on the mean cost over forecast and start-heading scenarios,
:mod:`services.planning.robust`; open loop), ``uniform`` (phase 1 only) and ``no_wm`` (a
skeleton's own durations, unchecked: the LLM's if it answered, otherwise the first geometric
candidate with naive kinematic durations).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.domain import Mission, Skeleton, Step
from services.planning.engine import Batch, PlanEvaluator, pad, warm_up_cost
from services.planning.geometric import geometric_candidates
from services.planning.optimizer import DEFAULT, OptimizerParams, Progress, optimize
from services.planning.robust import ScenarioPlanEvaluator
from services.planning.safety import assess
from services.planning.shooting import shot_candidates

PLANNERS = ("grad_mpc", "gradient", "gradient_robust", "uniform", "no_wm")
SHOT_PLANNERS = ("grad_mpc", "gradient", "gradient_robust")  # shot route timing


class UnknownPlannerError(ValueError):
    pass


@dataclass
class LLMOutcome:
    """What the skeleton LLM did for this mission (recorded in every result)."""

    # ok | unavailable | timeout | skipped (breaker open) | rejected | not_configured
    status: str = "not_configured"
    skeleton: Skeleton | None = None
    detail: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """JSON form, persisted so a retried job never asks the LLM again."""
        sk = self.skeleton.model_dump() if self.skeleton is not None else None
        return {"status": self.status, "skeleton": sk, "detail": self.detail}

    @classmethod
    def from_json(cls, doc: dict) -> LLMOutcome:
        sk = doc.get("skeleton")
        return cls(
            doc["status"], Skeleton.model_validate(sk) if sk else None, doc.get("detail", {})
        )


@dataclass
class PlanResult:
    planner: str
    skeleton: Skeleton
    J: float
    d_goal_m: float
    path_m: float
    collision: float
    predicted_path: list[list[float]]
    candidates: list[dict]
    phases: list[dict]
    llm: dict
    durations_source: str
    plan_time_s: float
    safety: dict
    rollout_s: float = 0.0  # of plan_time_s, inside the world model's rollouts

    def as_dict(self) -> dict:
        return {
            "planner": self.planner,
            "steps": [s.model_dump() for s in self.skeleton.steps],
            "skeleton_source": self.skeleton.source,
            "durations_source": self.durations_source,
            "predicted": {
                "J": self.J,
                "d_goal_m": self.d_goal_m,
                "path_m": self.path_m,
                "collision": self.collision,
            },
            "candidates": self.candidates,
            "phases": self.phases,
            "llm": self.llm,
            "plan_time_s": self.plan_time_s,
            "rollout_s": self.rollout_s,
            "safety": self.safety,
        }


def start_state(model: HybridSurrogate, mission: Mission) -> Tensor:
    """State at rest at the mission's start pose, ``(S,)``."""
    return model.vehicle.rest_state(torch.tensor([mission.start], dtype=torch.float32))[0]


# How far past the longest geometric candidate an LLM skeleton's nominal total may reach. The
# LLM's durations only seed the optimizer, and every candidate is rolled out to the batch's
# longest horizon: a 12-step answer of 100 s steps (a small model's) would make a 30 s mission's
# rollouts forty times longer for every candidate.
LLM_HORIZON_FACTOR = 1.5


def bounded_horizon(sk: Skeleton, others: list[Skeleton]) -> Skeleton:
    """``sk`` with its durations scaled down, uniformly, so their sum is at most
    :data:`LLM_HORIZON_FACTOR` times the longest of ``others``' sums (unchanged if shorter)."""
    cap = LLM_HORIZON_FACTOR * max(sum(o.durations) for o in others)
    total = sum(sk.durations)
    if total <= cap:
        return sk
    k = cap / total
    steps = [Step(macro=s.macro, duration=s.duration * k) for s in sk.steps]
    return Skeleton(steps=steps, source=sk.source)


def plan_mission(
    mission: Mission,
    planner: str,
    model: HybridSurrogate,
    llm: LLMOutcome | None = None,
    x0: Tensor | None = None,
    compiled: bool = False,
    progress: Progress | None = None,
    params: OptimizerParams | None = None,
) -> PlanResult:
    """Plan ``mission`` with ``planner``; the LLM outcome (already obtained, once) is reused.
    ``params``: the optimizer's tunables (None: ``optimizer.DEFAULT``; a mission's budget caps
    ``max_cd_rounds`` and ``adam_iters`` for a draft-quality plan)."""
    if planner not in PLANNERS:
        raise UnknownPlannerError(f"unknown planner {planner!r}; known: {', '.join(PLANNERS)}")
    t0 = time.perf_counter()
    llm = llm or LLMOutcome()
    ms = macro_set(mission.platform)
    skeletons: list[Skeleton] = []
    if llm.skeleton is not None:
        skeletons.append(llm.skeleton)
    x0 = start_state(model, mission) if x0 is None else x0
    evaluator = ScenarioPlanEvaluator if planner == "gradient_robust" else PlanEvaluator
    ev = evaluator(model, mission, x0, compiled=compiled)
    if planner in SHOT_PLANNERS:
        skeletons += shot_candidates(ev, mission)
    else:
        skeletons += geometric_candidates(mission)
    if llm.skeleton is not None and len(skeletons) > 1 and planner != "no_wm":  # no_wm: as said
        skeletons[0] = bounded_horizon(skeletons[0], skeletons[1:])
    idx = [[ms.index(s.macro) for s in sk.steps] for sk in skeletons]
    lengths = [len(i) for i in idx]
    nominal = pad(idx, [sk.durations for sk in skeletons], ev.dtype)
    if planner == "no_wm":
        with torch.no_grad():
            terms = ev.evaluate(Batch(nominal.macro_idx[:1], nominal.durations[:1]))
        best, durations = 0, nominal.durations[0]
        phases: list[dict] = []
        all_J = [float(terms.J[0])] + [float("nan")] * (len(skeletons) - 1)
        src = "llm" if llm.skeleton is not None else "naive_kinematics"
    else:
        res = optimize(
            ev,
            nominal,
            lengths,
            phases=1 if planner == "uniform" else 3,
            progress=progress,
            params=params,
        )
        best, durations = res.best, res.durations[res.best]
        phases = [vars(p) for p in res.phases]
        all_J = res.J.tolist()
        src = "world_model"
    chosen = skeletons[best]
    steps = [
        Step(macro=s.macro, duration=round(float(d), 3))
        for s, d in zip(chosen.steps, durations[: lengths[best]].tolist(), strict=True)
    ]
    final = Skeleton(steps=steps, source=chosen.source)
    with torch.no_grad():
        b = Batch(nominal.macro_idx[best : best + 1], durations[None])
        traj, _ = ev.rollout(b)  # (1, T + 1, S): one rollout for the cost and the path
        pos = model.vehicle.position(traj[0])  # (T + 1, D)
        terms = ev.score(pos.T[:, :, None], b)  # component-major (D, T + 1, 1)
    path = pos[::10].tolist()  # 1 Hz predicted path
    cands = [
        {"source": sk.source, "macros": sk.macros, "J": j}
        for sk, j in zip(skeletons, all_J, strict=True)
    ]
    llm_info = {"status": llm.status, **llm.detail}
    d_goal = float(terms.d_goal[0])
    return PlanResult(
        planner,
        final,
        float(terms.J[0]),
        d_goal,
        float(terms.path[0]),
        float(terms.coll[0]),
        path,
        cands,
        phases,
        llm_info,
        src,
        time.perf_counter() - t0,
        assess(mission, pos, d_goal),
        ev.rollout_s,
    )


def warm_up_compiled(model: HybridSurrogate, platform: str) -> None:
    """Compile what a compiled plan runs: the cost's graphs (:func:`engine.warm_up_cost`), then
    the scan rollouts and the tick commands with one draft-budget plan of the platform's first
    benchmark mission with two or more obstacles. Minutes on a cold inductor cache, seconds on
    a warm one."""
    from services.scenarios import all_missions

    warm_up_cost(len(model.vehicle.pos_idx), model.feat_mean.dtype)
    mission = next(m for m in all_missions(platform) if len(m.boxes) >= 2)
    draft = replace(DEFAULT, max_cd_rounds=2, adam_iters=1)
    plan_mission(mission, "gradient", model, compiled=True, params=draft)
