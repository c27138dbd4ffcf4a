"""Fit the residual network with the paper's composite loss.

Terms (all on normalized quantities, see :func:`composite_loss`): one-step residual (w1),
absolute next state after the invariant projection (w2), angle-aware sin/cos (w3), 50-step
rollout (w4), equilibrium (w_eq), residual magnitude (w_res). Adam, lr 1e-3, batch 512, early
stopping on the validation one-step loss (patience 15 epochs) or a wall-clock budget, checked
before every batch (an epoch cut short is still validated and kept if it is the best).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import torch
from torch import Tensor

from models.dynamics.environment import FORCING_DIM
from models.surrogate import HybridSurrogate, state_difference
from models.training.data import TransitionData

F64 = torch.float64


@dataclass(frozen=True)
class LossWeights:
    """The paper's ASV weights; used for both platforms."""

    one_step: float = 1.0  # w1
    absolute: float = 0.5  # w2
    angle: float = 2.0  # w3
    rollout: float = 0.5  # w4
    equilibrium: float = 1.0  # w_eq
    residual: float = 0.1  # w_res


@dataclass
class TrainConfig:
    lr: float = 1e-3
    batch: int = 512
    max_epochs: int = 200
    patience: int = 15
    max_minutes: float = 40.0
    rollout_len: int = 50
    rollout_batch: int = 32
    rollout_every: int = 8  # batches between rollout-loss evaluations (cost: 50 serial steps)
    eq_batch: int = 256  # equilibrium states in every batch's w_eq term
    seed: int = 0
    # "constant" (the paper's Adam lr 1e-3) or "cosine": lr decays to LR_FLOOR x lr over the
    # budget (the time budget or max_epochs, whichever runs out first), see :func:`lr_factor`
    lr_schedule: str = "constant"
    weights: LossWeights = field(default_factory=LossWeights)


@dataclass
class TrainResult:
    epochs: int
    best_epoch: int
    stopped: str
    final_losses: dict[str, float]
    history: list[dict[str, float]]
    wall_s: float


@dataclass
class Prepared:
    """Flattened transitions with their physics step and residual target (float64)."""

    x: Tensor  # (M, S)
    a: Tensor  # (M, A)
    f: Tensor  # (M, F)
    x_next: Tensor  # (M, S)
    target: Tensor  # (M, S) the network's target: truth - model.base_step
    # (M, in_dim) the network's normalized inputs (model.features), float32: fixed per
    # transition once the normalization is fitted, so computed once (set_features)
    z: Tensor | None = None


# rows per physics/feature pass over a whole data set: bounds the float64 intermediates
PASS_ROWS = 65536


def prepare(model: HybridSurrogate, data: TransitionData) -> Prepared:
    """Compute the steps the network corrects (``model.base_step``: the coarse physics step,
    plus its Richardson correction) and the network's targets for every transition (float64,
    no grad).

    Leaves ``model.vehicle`` in float64 (the caller decides when to go back to float32)."""
    veh = model.vehicle.double()
    N, T, S = data.states.shape[0], data.actions.shape[1], data.states.shape[-1]
    x = data.states[:, :-1].reshape(-1, S)
    x_next = data.states[:, 1:].reshape(-1, S)
    a = data.actions.reshape(N * T, -1)
    f = data.forcing[:, None, :].expand(N, T, -1).reshape(N * T, -1)
    with torch.no_grad():
        xp = torch.cat(
            [
                model.base_step(x[i : i + PASS_ROWS], a[i : i + PASS_ROWS], f[i : i + PASS_ROWS])
                for i in range(0, x.shape[0], PASS_ROWS)
            ]
        )
    return Prepared(x, a, f, x_next, state_difference(veh, x_next, xp))


def fit_normalization(model: HybridSurrogate, prep: Prepared) -> None:
    """Set feature and residual normalization buffers from the training set, and fill
    ``prep.z`` with its normalized inputs from the same feature pass."""
    with torch.no_grad():
        model.feat_mean.zero_()
        model.feat_std.fill_(1.0)
        z = model.features(prep.x, prep.a, prep.f)
        model.feat_mean.copy_(z.mean(0).float())
        model.feat_std.copy_(z.std(0).clamp(min=1e-6).float())
        model.res_mean.copy_(prep.target.mean(0).float())
        model.res_std.copy_(prep.target.std(0).clamp(min=1e-12).float())
        # what model.features now gives: the same float64 arithmetic on the same raw inputs
        prep.z = ((z - model.feat_mean) / model.feat_std).to(model.feat_mean.dtype)


def set_features(model: HybridSurrogate, prep: Prepared) -> None:
    """Fill ``prep.z`` with ``model.features`` of every transition (after
    :func:`fit_normalization`, for a set it did not see): a batch then runs the network only
    (per batch this was ~7 ms of the ASV fine-tune's ~90 ms on this 2-core CPU)."""
    with torch.no_grad():
        prep.z = torch.cat(
            [
                model.features(
                    prep.x[i : i + PASS_ROWS], prep.a[i : i + PASS_ROWS], prep.f[i : i + PASS_ROWS]
                ).to(model.feat_mean.dtype)
                for i in range(0, prep.x.shape[0], PASS_ROWS)
            ]
        )


def _equilibrium_batch(model: HybridSurrogate, n: int, g: torch.Generator) -> tuple[Tensor, ...]:
    """Level, at rest, thrusters at the stabilize trim, calm water; truth residual is ~0."""
    from models.dynamics.macros import macro_set

    veh = model.vehicle
    ms = macro_set(veh.name)
    S = veh.state_dim
    x = torch.zeros(n, S, dtype=F64)
    if veh.name == "auv":
        x[:, 0:3] = torch.randn(n, 3, generator=g, dtype=F64) * 10
        x[:, 5] = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
    else:
        x[:, 0:2] = torch.randn(n, 2, generator=g, dtype=F64) * 10
        x[:, 2] = (torch.rand(n, generator=g, dtype=F64) * 2 - 1) * math.pi
    a = ms.commands(F64)[ms.index("stabilize")].expand(n, -1)
    with torch.no_grad():
        x[:, veh.thrust_idx] = veh.double().thrust_command(a)
    x[:, veh.soc_idx] = 0.8
    return x, a, torch.zeros(n, FORCING_DIM, dtype=F64)


def composite_loss(
    model: HybridSurrogate,
    x: Tensor,
    a: Tensor,
    z: Tensor,
    x_next: Tensor,
    target: Tensor,
    w: LossWeights,
    eq: tuple[Tensor, Tensor, Tensor],
    state_scale: Tensor,
) -> tuple[Tensor, dict[str, float]]:
    """Per-batch composite loss (without the rollout term; see :func:`rollout_loss`).

    Shapes: ``x, x_next, target`` ``(B, S)`` float64; ``a`` ``(B, A)``; ``z`` ``(B, in_dim)``
    the network's inputs (:func:`set_features`). ``eq``: equilibrium states, commands and
    their network inputs.
    """
    veh = model.vehicle
    res_std = model.res_std.to(F64)
    r_hat = model.residual_from_features(z, x, a)  # (B, S) physical, float64
    l1 = (((r_hat - target) / res_std) ** 2).mean()
    xp = x_next - target  # physics step (target = x_next - xp, angles wrapped)
    x_hat = model.project(xp + r_hat, x)
    d = state_difference(veh, x_hat, x_next) / res_std
    l2 = (d**2).mean()
    ang = list(veh.angle_idx)
    sa = (torch.sin(x_hat[:, ang]) - torch.sin(x_next[:, ang])) ** 2 + (
        torch.cos(x_hat[:, ang]) - torch.cos(x_next[:, ang])
    ) ** 2
    l3 = (sa / res_std[ang] ** 2).mean()
    xe, ae, ze = eq
    l_eq = ((model.residual_from_features(ze, xe, ae) / res_std) ** 2).mean()
    l_res = ((r_hat / state_scale) ** 2).mean()
    total = w.one_step * l1 + w.absolute * l2 + w.angle * l3 + w.equilibrium * l_eq
    total = total + w.residual * l_res
    parts = {
        "one_step": l1.item(),
        "absolute": l2.item(),
        "angle": l3.item(),
        "equilibrium": l_eq.item(),
        "residual": l_res.item(),
    }
    return total, parts


def _windows(
    data: TransitionData, n: int, length: int, g: torch.Generator
) -> tuple[Tensor, Tensor, Tensor]:
    """``n`` random ``length``-step windows of ``data``'s trajectories: truth states
    ``(n, length + 1, S)``, commands ``(n, length, A)`` and forcing ``(n, F)``."""
    N, T = data.actions.shape[:2]
    traj = torch.randint(0, N, (n,), generator=g)
    start = torch.randint(0, T - length + 1, (n,), generator=g)
    steps = start[:, None] + torch.arange(length)[None]
    states = data.states[traj[:, None], torch.cat((steps, steps[:, -1:] + 1), 1)]
    return states, data.actions[traj[:, None], steps], data.forcing[traj]


def rollout_loss(
    model: HybridSurrogate,
    data: TransitionData,
    n: int,
    length: int,
    g: torch.Generator,
) -> Tensor:
    """Mean normalized squared state error along ``length``-step rollouts from ``n`` truth
    windows: step ``k``'s error over ``res_std x (k + 1)``, each step against its own horizon."""
    states, acts, forcing = _windows(data, n, length, g)
    res_std = model.res_std.to(F64)
    x = states[:, 0]
    loss = x.new_zeros(())
    for k in range(length):
        x = model.step(x, acts[:, k], forcing)
        err = state_difference(model.vehicle, x, states[:, k + 1]) / (res_std * (k + 1))
        loss = loss + (err**2).mean()
    return loss / length


LR_SCHEDULES = ("constant", "cosine")
LR_FLOOR = 0.02  # the cosine schedule's final lr, as a share of cfg.lr


def lr_factor(schedule: str, progress: float) -> float:
    """Learning-rate multiplier at ``progress`` (0 at the start, 1 at the end of the budget).

    A time-budgeted fine-tune ends wherever the clock stops it; with a constant rate it stops
    mid-descent, with the cosine one it has annealed by then."""
    if schedule == "constant":
        return 1.0
    if schedule == "cosine":
        p = min(max(progress, 0.0), 1.0)
        return LR_FLOOR + (1.0 - LR_FLOOR) * 0.5 * (1.0 + math.cos(math.pi * p))
    raise ValueError(f"unknown lr schedule {schedule!r}; known: {', '.join(LR_SCHEDULES)}")


def train(
    model: HybridSurrogate,
    train_data: TransitionData,
    val_data: TransitionData,
    cfg: TrainConfig,
    progress: bool = True,
) -> TrainResult:
    """Train ``model.net`` in place; returns the history. Restores the best validation weights."""
    torch.manual_seed(cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    # physics in float64 throughout training (the residual is ~1e-6 m; float32 would hide it)
    tr = prepare(model, train_data)
    va = prepare(model, val_data)
    fit_normalization(model, tr)  # also tr.z
    set_features(model, va)
    state_scale = tr.x.std(0).clamp(min=1e-3)
    xe, ae, fe = _equilibrium_batch(model, cfg.eq_batch, g)
    with torch.no_grad():
        eq = (xe, ae, model.features(xe, ae, fe).to(model.feat_mean.dtype))
    lr_factor(cfg.lr_schedule, 0.0)  # an unknown schedule fails before any work
    opt = torch.optim.Adam(model.net.parameters(), lr=cfg.lr)
    M = tr.x.shape[0]
    n_batches = math.ceil(M / cfg.batch)
    best, best_state, best_epoch, bad = math.inf, None, 0, 0
    history: list[dict[str, float]] = []
    t0 = time.monotonic()
    stopped = "max_epochs"

    def out_of_time() -> bool:
        return (time.monotonic() - t0) / 60.0 > cfg.max_minutes

    def progress_now(epoch: int, b: int) -> float:  # share of the budget used, 0..1
        by_time = (time.monotonic() - t0) / 60.0 / cfg.max_minutes
        return max(by_time, ((epoch - 1) * n_batches + b) / (cfg.max_epochs * n_batches))

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.max_epochs, desc=f"train {model.vehicle.name}", unit="epoch")
    for epoch in range(1, cfg.max_epochs + 1):
        model.train()
        perm = torch.randperm(M, generator=g)
        sums: dict[str, float] = {}
        done = 0  # batches of this epoch (the time budget may end it early)
        for b in range(n_batches):
            if out_of_time():
                break
            idx = perm[b * cfg.batch : (b + 1) * cfg.batch]
            loss, parts = composite_loss(
                model,
                tr.x[idx],
                tr.a[idx],
                tr.z[idx],
                tr.x_next[idx],
                tr.target[idx],
                cfg.weights,
                eq,
                state_scale,
            )
            if cfg.weights.rollout > 0 and b % cfg.rollout_every == 0:
                lr_ = rollout_loss(model, train_data, cfg.rollout_batch, cfg.rollout_len, g)
                loss = loss + cfg.weights.rollout * lr_
                parts["rollout"] = lr_.item()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.lr_schedule != "constant":
                for group in opt.param_groups:
                    group["lr"] = cfg.lr * lr_factor(cfg.lr_schedule, progress_now(epoch, b))
            opt.step()
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            done += 1
        if done == 0:  # the budget ran out at the start of an epoch: nothing new to score
            stopped = "time_budget"
            break
        model.eval()
        with torch.no_grad():
            val = _validation_one_step(model, va)
        rec = {
            "epoch": epoch,
            "val_one_step": val,
            **{k: v / done for k, v in sums.items() if "rollout" not in k},
        }
        if "rollout" in sums:
            rec["rollout"] = sums["rollout"] / math.ceil(done / cfg.rollout_every)
        history.append(rec)
        if val < best - 1e-6:
            best, best_epoch, bad = val, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.net.state_dict().items()}
        else:
            bad += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(val=f"{val:.4f}", best=f"{best:.4f}@{best_epoch}")
        if bad >= cfg.patience:
            stopped = "early_stopping"
            break
        if done < n_batches or out_of_time():
            stopped = "time_budget"
            break
    if bar is not None:
        bar.close()
    if best_state is not None:
        model.net.load_state_dict(best_state)
    model.vehicle.float()
    model.eval()
    final = dict(history[best_epoch - 1]) if history else {}
    return TrainResult(len(history), best_epoch, stopped, final, history, time.monotonic() - t0)


def _validation_one_step(model: HybridSurrogate, va: Prepared) -> float:
    res_std = model.res_std.to(F64)
    tot, n = 0.0, 0
    for i in range(0, va.x.shape[0], 16384):
        sl = slice(i, i + 16384)
        r = model.residual_from_features(va.z[sl], va.x[sl], va.a[sl])
        tot += (((r - va.target[sl]) / res_std) ** 2).sum().item()
        n += r.numel()
    return tot / n
