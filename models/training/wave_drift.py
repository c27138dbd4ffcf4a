"""Fit the hybrid model's mean wave drift (``SurrogateConfig.wave_drift``) to hi-fi macro runs.

The fine-tuned residual network of a hi-fi model does not read the sea state, so it predicts
the waves' mean effect averaged over the seas it was trained in, and most of its 60 s bias
lies in the high seas. The drift term is a linear map ``drift_w`` (3, F) from
:meth:`models.surrogate.HybridSurrogate.drift_features` (the sea state's, and with
``SurrogateConfig.drift_forcing`` the current's and wind's) to surge, sway and yaw
accelerations. It is linear in its coefficients, but what the validation scores is where a
60 s rollout ends, so the fit is Gauss-Newton on the positions of whole rollouts: every
iteration perturbs each of the ``3 F`` coefficients by ``eps`` in its own copy of the runs, all
copies in one batched rollout (~25k rows for 800 runs: ~4 min an iteration on 2 cores), and
solves the ridge-regularized normal equations. The network stays frozen.
"""

from __future__ import annotations

import sys
import time

import torch

from models.sim.macro_runs import simulate_macro_trajectories
from models.surrogate import WAVE_DRIFT_STATES, HybridSurrogate, with_wave_drift

F64 = torch.float64
DRIFT_RUNS = 800  # 60 s hi-fi macro runs from rest (120 overfit, 400 fell short)
DRIFT_SEED = 7777  # not the validation's 2000 / 2001, nor the fine-tune's data seeds
SAMPLE_S = 10.0  # s between the rollout positions the fit compares
RIDGE = 1.0  # x runs: the normal equations' regularization, (m / (m/s^2))^2 per coefficient
# The forward-difference step: coefficient p moves by EPS / max(1, RMS of feature p over the
# runs), so no perturbation moves the acceleration by more than EPS (m/s^2) RMS. The wave
# features stay below 1 (their step is EPS per unit feature); the wind's |w| w are ~20 m^2/s^2.
EPS = 0.01


def _positions(
    model: HybridSurrogate,
    acts: torch.Tensor,
    forcing: torch.Tensor,
    x0: torch.Tensor,
    w: torch.Tensor,
    every: int,
) -> torch.Tensor:
    """Rollout positions ``(B, T // every, P)`` every ``every`` steps with drift ``w``
    ``(3, F)`` or one per row ``(B, 3, F)``."""
    model.drift_w = w
    with torch.no_grad():
        traj = model.rollout(x0, acts, forcing)
    return traj[:, every::every][..., list(model.vehicle.pos_idx)]


def fit_wave_drift(
    model: HybridSurrogate,
    runs: int = DRIFT_RUNS,
    seed: int = DRIFT_SEED,
    iterations: int = 2,
    ridge: float = RIDGE,
    progress: bool = True,
    forcing: bool = False,
) -> tuple[HybridSurrogate, dict]:
    """A copy of ``model`` (a hi-fi checkpoint) with its wave drift (with ``forcing``, also its
    current and wind terms, ``SurrogateConfig.drift_forcing``) fitted to ``runs`` 60 s hi-fi
    macro runs (:func:`models.sim.macro_runs.simulate_macro_trajectories` of ``seed``):
    :func:`fit_to_runs` on them, from the drift ``model`` has. Returns the model (float64,
    eval) and the fit's report."""
    t0 = time.monotonic()
    m = with_wave_drift(model, forcing).double().eval()
    m.residual_enabled = True
    acts, forcing_runs, truth = simulate_macro_trajectories(m.vehicle.name, runs, seed)
    report = fit_to_runs(m, acts, forcing_runs, truth, iterations, ridge, progress)
    return m, {
        "runs": runs,
        "seed": seed,
        **report,
        "seconds": time.monotonic() - t0,
    }


def fit_to_runs(
    m: HybridSurrogate,
    acts: torch.Tensor,
    forcing: torch.Tensor,
    truth: torch.Tensor,
    iterations: int = 2,
    ridge: float = RIDGE,
    progress: bool = False,
) -> dict:
    """Fit ``m.drift_w`` in place (``m``: float64, in eval mode, with ``config.wave_drift``) to
    runs from their first state: actions ``(N, T, A)``, forcing ``(N, FORCING_DIM)``, states
    ``(N, T + 1, S)``, compared every :data:`SAMPLE_S`. Returns the report: the coefficients
    and the runs' RMS position error at their end before and after (m). Memory grows with
    ``N (3 F + 1)`` rollout rows (800 runs of 60 s, F = 10: ~25k rows, ~3 GB resident)."""
    t0 = time.monotonic()
    runs = acts.shape[0]
    every = round(SAMPLE_S / m.dt)
    target = truth[:, every::every][..., list(m.vehicle.pos_idx)]  # (N, K, P)
    x0 = truth[:, 0]
    w = m.drift_w.clone()  # start from the model's own (zero for a new drift)
    n_f = w.shape[1]
    n_w = len(WAVE_DRIFT_STATES) * n_f
    states = truth[:, :-1]
    f = forcing[:, None].expand(-1, states.shape[1], -1).unbind(-1)
    phi = m.drift_features(states[..., m.vehicle.yaw_idx], states[..., m.surge_idx], f)
    eps = EPS / phi.pow(2).mean((0, 1)).sqrt().clamp(min=1.0)  # (F,)
    eps_p = eps.repeat(len(WAVE_DRIFT_STATES))  # (n_w,): coefficient p is row p // n_f

    def end_rms(pos: torch.Tensor) -> float:
        return (pos[:, -1] - target[:, -1]).pow(2).sum(-1).mean().sqrt().item()

    rms_before = None
    for it in range(iterations):
        ws = w.expand(n_w + 1, runs, *w.shape).clone()
        for p in range(n_w):  # copy p + 1 has coefficient p moved by its eps
            ws[p + 1, :, p // n_f, p % n_f] += eps_p[p]
        pos = _positions(
            m,
            acts.repeat(n_w + 1, 1, 1),
            forcing.repeat(n_w + 1, 1),
            x0.repeat(n_w + 1, 1),
            ws.reshape(-1, *w.shape),
            every,
        )
        pos = pos.reshape(n_w + 1, runs, *target.shape[1:])
        if rms_before is None:
            rms_before = end_rms(pos[0])
        r = (pos[0] - target).reshape(-1)
        jac = (pos[1:] - pos[0]) / eps_p[:, None, None, None]
        jac = jac.reshape(n_w, -1).T  # (N K P, n_w)
        a = jac.T @ jac + ridge * runs * torch.eye(n_w, dtype=F64)
        w = w - torch.linalg.solve(a, jac.T @ r).reshape(w.shape)
        if progress:
            print(
                f"[wmplan fit-drift] iteration {it + 1}/{iterations}: error at the runs' end"
                f" {end_rms(pos[0]):.3f} m before it ({time.monotonic() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    after = end_rms(_positions(m, acts, forcing, x0, w, every))
    m.drift_w = w
    return {
        "iterations": iterations,
        "ridge": ridge,
        "eps": eps.tolist(),
        "sample_s": SAMPLE_S,
        "states": list(WAVE_DRIFT_STATES),
        "forcing_terms": m.config.drift_forcing,
        "coefficients": w.tolist(),
        "runs_end_rmse_m": {"before": rms_before, "after": after},
    }
