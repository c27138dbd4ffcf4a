"""MPC-style replanning with the trust-region guard: state in, decision out.

After each executed step the vessel's measured state comes back; the remaining steps of the same
skeleton are re-optimized from it, warm-started from the previous remaining durations, with no
LLM call. The guard rejects a replan whose remaining total duration collapses below
``0.5 x`` the warm start (``0.7 x`` when the significant wave height exceeds 1.0 m), keeping the
previous remaining plan: the surrogate queried from a drifted, off-distribution state tends to
mis-predict an early goal reach.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import Tensor

from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.planning.engine import Batch, PlanEvaluator
from services.planning.optimizer import phase2, phase3

GUARD_RATIO = 0.5
GUARD_RATIO_ROUGH = 0.7
ROUGH_HS_M = 1.0
REPLAN_CD_ROUNDS = 8
REPLAN_ADAM_ITERS = 5


def guard_threshold(wave_hs: float) -> float:
    """Collapse threshold as a fraction of the warm-start remaining total."""
    return GUARD_RATIO_ROUGH if wave_hs > ROUGH_HS_M else GUARD_RATIO


@dataclass
class ReplanDecision:
    accepted: bool
    reason: str
    threshold: float
    warm_total_s: float
    new_total_s: float
    durations: list[float]  # the remaining durations to execute (new if accepted, else warm)
    proposed: list[float]
    predicted_d_goal_m: float
    J: float

    def as_dict(self) -> dict:
        return asdict(self)


def guard(warm_total: float, new_total: float, wave_hs: float) -> tuple[bool, str, float]:
    """The trust-region test alone: (accepted, reason, threshold ratio)."""
    thr = guard_threshold(wave_hs)
    if new_total < thr * warm_total:
        return False, (f"remaining duration collapsed to {new_total:.2f} s, below "
                       f"{thr:.1f} x the warm start {warm_total:.2f} s"), thr  # fmt: skip
    return True, f"remaining duration {new_total:.2f} s within the trust region", thr


def replan(model: HybridSurrogate, mission: Mission, macros: list[str], warm: list[float],
           measured: Tensor, wave_hs: float | None = None, use_guard: bool = True,
           compiled: bool = False) -> ReplanDecision:  # fmt: skip
    """Re-optimize the remaining ``macros`` from the ``measured`` state ``(S,)``.

    Args:
        macros, warm: remaining skeleton and its current durations (s).
        wave_hs: significant wave height (m); default the mission's.
        use_guard: False disables the trust region (ablation only).
    """
    hs = mission.environment.wave_hs if wave_hs is None else wave_hs
    ms = macro_set(mission.platform)
    ev = PlanEvaluator(model, mission, measured, compiled=compiled)
    idx = torch.tensor([[ms.index(m) for m in macros]])
    d0 = torch.tensor([warm], dtype=ev.dtype)
    with torch.no_grad():
        J0 = ev.evaluate(Batch(idx, d0)).J
    lengths = [len(macros)]
    d, J, _ = phase2(ev, idx, d0.clone(), J0.clone(), lengths, max_rounds=REPLAN_CD_ROUNDS)
    d, J = phase3(ev, idx, d, J, lengths, iters=REPLAN_ADAM_ITERS)
    proposed = d[0].tolist()
    warm_total, new_total = float(sum(warm)), float(sum(proposed))
    if use_guard:
        ok, reason, thr = guard(warm_total, new_total, hs)
    else:
        ok, reason, thr = True, "guard disabled", 0.0
    chosen = proposed if ok else list(warm)
    with torch.no_grad():
        terms = ev.evaluate(Batch(idx, torch.tensor([chosen], dtype=ev.dtype)))
    return ReplanDecision(ok, reason, thr, warm_total, new_total, chosen, proposed,
                          float(terms.d_goal[0]), float(terms.J[0]))  # fmt: skip
