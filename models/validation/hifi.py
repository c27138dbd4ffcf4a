"""Open-loop validation of a surrogate against the hi-fi simulator (``--sim hifi``).

Macro-action trajectories (the planner's commands: random macro sequences, :data:`STEP_S`
2-10 s per step, 60 s), each with its own random mean current, wind and sea state; the hi-fi
world adds its Gauss-Markov current and waves, which the surrogate does not see (it gets the
mean forcing, as the planner does). Position and yaw RMSE at 10 / 30 / 60 s
(:func:`models.validation.analytical.rmse_table`).

No model that sees only the mean forcing can follow one world's Gauss-Markov current and wave
phases, so the validation has a floor: :func:`worlds_mean_report` runs the same commands in
more worlds and measures the validation's world, and a model, against their mean.
"""

from __future__ import annotations

import copy
import functools

import torch

from models.sim.hifi import make_hifi_vehicle
from models.sim.macro_runs import STEP_S, simulate_macro_trajectories
from models.surrogate import HybridSurrogate
from models.validation.analytical import rmse_table


@functools.lru_cache(maxsize=4)
def _reference_trajectories(
    platform: str, n: int, seed: int, dt: float, horizon_s: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`simulate_macro_trajectories`, kept per process: a fine-tune validates before and
    after on the same trajectories, and ``validate --sim hifi`` the shipped and the hi-fi model.
    The 0.01 s hi-fi step is op-bound (60 s of 50 ASV trajectories: ~26 s on 2 cores), and the
    result is deterministic. Callers only read the tensors, and pass every argument
    positionally so that they share one cache key."""
    return simulate_macro_trajectories(platform, n, seed, horizon_s=horizon_s, dt=dt)


# Seed offset of the extra worlds of the floor (the validation's world is seeded seed + 1).
FLOOR_WORLD_SEED_OFFSET = 7000


@functools.lru_cache(maxsize=4)
def _world_ends(
    platform: str, worlds: int, n: int, seed: int, dt: float, horizon_s: float
) -> torch.Tensor:
    """The validation's commands (:func:`macro_trajectories` of ``n``, ``seed``) run in
    ``worlds`` more hi-fi worlds, in one batch (the step is op-bound, so ``worlds`` cost about
    one): final positions ``(worlds, n, P)`` (m). Kept per process like
    :func:`_reference_trajectories`."""
    truth = simulate_macro_trajectories(
        platform,
        n,
        seed,
        horizon_s=horizon_s,
        dt=dt,
        worlds=worlds,
        world_seed=seed + FLOOR_WORLD_SEED_OFFSET,
    )[2]
    pos = list(make_hifi_vehicle(platform).pos_idx)
    return truth[:, -1, pos].reshape(worlds, n, -1)


def worlds_mean_report(
    model: HybridSurrogate, worlds: int, n: int = 50, seed: int = 2000, horizon_s: float = 60.0
) -> dict:
    """The validation's floor at ``horizon_s``: its commands in ``worlds`` (>= 2) more hi-fi
    worlds, and distances (m, RMS over the ``n`` trajectories) from their mean end point.

    ``spread_m``: the worlds around their mean. ``validation_world_m``: the validation's own
    world (seed + 1) from that mean, i.e. what a model exactly at the worlds' mean would score
    (the floor). ``model_m``: ``model`` (as the planner uses it) from the mean: its bias. The
    last two are corrected for the mean's own sampling error (the mean of K worlds is off the
    true mean by spread^2 / (K - 1) in the mean square)."""
    if worlds < 2:
        raise ValueError(f"the floor needs at least 2 worlds, got {worlds}")
    m = copy.deepcopy(model).double().eval()
    platform, pi = m.vehicle.name, list(m.vehicle.pos_idx)
    ends = _world_ends(platform, worlds, n, seed, m.dt, horizon_s)
    acts, forcing, truth = _reference_trajectories(platform, n, seed, m.dt, horizon_s)
    with torch.no_grad():
        pred = m.rollout(truth[:, 0], acts, forcing, use_residual=m.residual_enabled)
    mean = ends.mean(0)  # (n, P)
    spread2 = (ends - mean).pow(2).sum(-1).mean().item()

    def from_mean(end: torch.Tensor) -> float:
        ms = (end - mean).pow(2).sum(-1).mean().item() - spread2 / (worlds - 1)
        return max(ms, 0.0) ** 0.5

    return {
        "worlds": worlds,
        "horizon_s": horizon_s,
        "spread_m": spread2**0.5,
        "validation_world_m": from_mean(truth[:, -1, pi]),
        "model_m": from_mean(pred[:, -1, pi]),
    }


def validate_hifi(model: HybridSurrogate, n: int = 50, seed: int = 2000) -> dict:
    """Position (m) and yaw (rad) RMSE of ``model`` vs the hi-fi simulator at 10/30/60 s, and
    of its physics-only step."""
    m = copy.deepcopy(model).double().eval()
    enabled = m.residual_enabled  # as the planner would use it (the loader may have disabled it)
    acts, forcing, truth = _reference_trajectories(m.vehicle.name, n, seed, m.dt, 60.0)
    x0 = truth[:, 0]
    with torch.no_grad():
        pred = m.rollout(x0, acts, forcing, use_residual=enabled)
        phys = m.rollout(x0, acts, forcing, use_residual=False)
    veh = m.vehicle  # the hi-fi vehicles share its state layout
    return {
        "trajectories": n,
        "seed": seed,
        "family": "macro",
        "step_s": list(STEP_S),
        "rmse": rmse_table(veh, pred, truth, m.dt),
        "physics_only_rmse": rmse_table(veh, phys, truth, m.dt),
    }


def hifi_report(platform: str, model: HybridSurrogate, floor_worlds: int = 0) -> dict:
    """``wmplan validate --sim hifi``: ``model`` (the shipped surrogate) and, when it exists,
    the fine-tuned ``P-hifi`` checkpoint on the same hi-fi trajectories, and the 60 s RMSE
    reduction. With ``floor_worlds`` (K >= 2), also the validation's floor against the mean of
    K more worlds (:func:`worlds_mean_report`) and each model's distance from that mean."""
    from models.surrogate.checkpoint import checkpoint_path, load

    before = validate_hifi(model)
    after_model = load(platform, "hifi") if checkpoint_path(platform, "hifi").exists() else None
    rep: dict = {"before_finetune": before, "after_finetune": None}
    if after_model is None:
        rep["note"] = (
            f"no {platform}-hifi checkpoint: run `wmplan train --platform {platform} --hifi`"
        )
    else:
        rep["after_finetune"] = validate_hifi(after_model)
        b = before["rmse"]["60"]["position_m"]
        a = rep["after_finetune"]["rmse"]["60"]["position_m"]
        rep["reduction_60s"] = 1.0 - a / b if b > 0 else None
    if floor_worlds:
        fl = worlds_mean_report(model, floor_worlds)
        fl["best_reduction_60s"] = (
            1.0 - fl["validation_world_m"] / before["rmse"]["60"]["position_m"]
        )
        fl["before_finetune_m"] = fl.pop("model_m")
        fl["after_finetune_m"] = None
        if after_model is not None:
            fl["after_finetune_m"] = worlds_mean_report(after_model, floor_worlds)["model_m"]
        rep["floor"] = fl
    return rep
