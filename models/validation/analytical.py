"""Open-loop validation of a surrogate against the fine truth simulator.

50 random trajectories (the training data's command families, 60 s, a fresh seed), rolled out
by the surrogate and, in the same run, by the physics-only model at the same coarse step (and,
for a surrogate with the Richardson correction, by physics plus correction without the network:
what the network itself adds).
Position / yaw RMSE at 10, 30 and 60 s; for the AUV also a scripted 120 s maneuver (final
position error, energy-use R^2).
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor

from models.dynamics.integrate import simulate_truth
from models.dynamics.macros import macro_set
from models.surrogate import HybridSurrogate
from models.training.data import generate

F64 = torch.float64
HORIZONS_S = (10, 30, 60)


def rmse_table(veh, pred: Tensor, truth: Tensor, dt: float) -> dict[str, dict[str, float]]:
    out = {}
    pi = list(veh.pos_idx)
    yaw = veh.yaw_idx
    for h in HORIZONS_S:
        k = round(h / dt)
        pos = (pred[:, k, pi] - truth[:, k, pi]).norm(dim=-1).pow(2).mean().sqrt().item()
        dy = pred[:, k, yaw] - truth[:, k, yaw]
        yw = torch.atan2(torch.sin(dy), torch.cos(dy)).pow(2).mean().sqrt().item()
        out[str(h)] = {"position_m": pos, "yaw_rad": yw}
    return out


AUV_MANEUVER = (
    ("move_forward", 20),
    ("turn_right", 8),
    ("sway_left", 15),
    ("descend", 10),
    ("move_forward", 20),
    ("ascend", 10),
    ("turn_left", 8),
    ("move_backward", 15),
    ("stabilize", 14),
)


def without_network(model: HybridSurrogate) -> HybridSurrogate:
    """A copy of ``model`` whose network outputs zero: the physics step plus, with
    ``config.richardson``, its correction (an untrained surrogate)."""
    m = copy.deepcopy(model)
    with torch.no_grad():
        m.net.head.weight.zero_()
        m.net.head.bias.zero_()
        m.res_mean.zero_()
    return m


def _auv_maneuver(model: HybridSurrogate, dt: float) -> dict[str, float]:
    veh = model.vehicle
    ms = macro_set("auv")
    cmds = ms.commands(F64)
    seq = torch.cat([cmds[ms.index(m)].expand(round(s / dt), -1) for m, s in AUV_MANEUVER])
    x0 = veh.rest_state(torch.zeros(1, 6, dtype=F64))
    forcing = torch.tensor([0.15, -0.1, 0.0, 0.0, 0.0], dtype=F64)
    truth = simulate_truth(veh, x0, seq[None], forcing, dt=dt)
    with torch.no_grad():
        pred = model.rollout(x0, seq[None], forcing)
    err = (pred[0, -1, :3] - truth[0, -1, :3]).norm().item()
    cap = veh.params.battery.capacity_j
    e_true = (truth[0, 0, veh.soc_idx] - truth[0, :, veh.soc_idx]) * cap
    e_pred = (pred[0, 0, veh.soc_idx] - pred[0, :, veh.soc_idx]) * cap
    r2 = 1 - ((e_pred - e_true) ** 2).sum() / ((e_true - e_true.mean()) ** 2).sum()
    return {
        "duration_s": float(sum(s for _, s in AUV_MANEUVER)),
        "final_position_error_m": err,
        "energy_used_j": e_true[-1].item(),
        "energy_r2": r2.item(),
    }


def validate_surrogate(model: HybridSurrogate, seed: int = 1000, n: int = 50) -> dict:
    """RMSE tables of the surrogate and the physics-only baseline (float64 evaluation)."""
    m = copy.deepcopy(model).double().eval()
    m.residual_enabled = True  # validate the network itself, whatever the loader decided
    veh = m.vehicle
    dt = m.dt
    data = generate(veh, n * round(60 / dt), seed=seed, dt=dt, horizon_s=60.0)
    truth = data.states
    x0 = truth[:, 0]
    with torch.no_grad():
        pred = m.rollout(x0, data.actions, data.forcing)
        phys = m.rollout(x0, data.actions, data.forcing, use_residual=False)
    report = {
        "trajectories": int(truth.shape[0]),
        "seed": seed,
        "dt_s": dt,
        "rmse": rmse_table(veh, pred, truth, dt),
        "physics_only_rmse": rmse_table(veh, phys, truth, dt),
    }
    if m.config.richardson:
        with torch.no_grad():
            corr = without_network(m).rollout(x0, data.actions, data.forcing)
        report["correction_only_rmse"] = rmse_table(veh, corr, truth, dt)
    if veh.name == "auv":
        report["maneuver_120s"] = _auv_maneuver(m, dt)
    return report
