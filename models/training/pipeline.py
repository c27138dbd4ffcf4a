"""``wmplan train``: generate data, train, validate, write checkpoint + model card."""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import torch

from models.dynamics.macros import make_vehicle
from models.surrogate import HybridSurrogate, SurrogateConfig
from models.surrogate.checkpoint import checkpoint_path, code_version, save
from models.training.data import TransitionData, cut_runs, generate, simulate_macro_runs
from models.training.train import LossWeights, TrainConfig, train

DEFAULT_TRANSITIONS = {"auv": 500_000, "asv": 200_000}
# Wall-clock budget of the analytical training per platform, min (the issue allows ~45): the
# shipped cards were trained with these. Both anneal the lr (cosine from the paper's 1e-3): in a
# time-budgeted run the constant rate stops mid-descent (lab notebook, "Surrogate validation").
TRAIN_MINUTES = {"auv": 40.0, "asv": 24.0}
TRAIN_LR_SCHEDULE = "cosine"
# Share of the fine-tune data from 60 s macro runs (generate_macro_runs) per platform, chosen by
# hi-fi planning (lab notebook, "Transfer"). AUV: 1.11 m with them, 1.56 m without (physics-only
# 3.52 m). ASV, on the current recipe (cosine lr, batched rollout term, no correction): 60 s RMSE
# 1.86 m without them, 1.77 m with them, and hi-fi grad_mpc 0.49 -> 0.37 m (N = 10). (On the
# first, gated recipe they did not help the RMSE and its optimizer gave up on avoid_tower.)
MACRO_RUN_FRACTION = {"auv": 0.4, "asv": 0.4}
# Length of one fine-tune macro run (s): a mission's length, long enough for the steady states
# (weathervaning, wave drift) the short trajectories never reach; cut into 10 s windows.
MACRO_RUN_S = 60.0
RUN_SEED_OFFSET = 7919  # keeps the runs' stream apart from generate()'s and the validation's


def split(
    data: TransitionData, runs: TransitionData | None, seed: int
) -> tuple[TransitionData, TransitionData]:
    """Training and validation trajectories (1 in 10 validates) of ``data`` and the macro
    ``runs`` (whole, or None) cut into 10 s windows, split together."""
    both = data if runs is None else TransitionData.concat([data, cut_runs(runs)])
    return both.split(0.1, torch.Generator().manual_seed(seed + 1))


def _fit(
    model: HybridSurrogate,
    n: int,
    seed: int,
    cfg: TrainConfig,
    progress: bool,
    hifi: bool,
    run_fraction: float = 0.0,
) -> dict:
    """Generate ``n`` transitions (truth or hi-fi simulator; of them ``run_fraction`` from
    long hi-fi macro runs), train ``model``'s residual network on them, and return the model
    card's common fields."""
    platform = model.vehicle.name
    sim = "hifi" if hifi else "truth"
    t0 = time.monotonic()
    print(
        f"[wmplan train] {platform}: generating {n} {sim} transitions (seed {seed})",
        file=sys.stderr,
        flush=True,
    )
    n_runs = round(n * run_fraction)
    data = generate(make_vehicle(platform), n - n_runs, seed=seed, progress=progress, hifi=hifi)
    runs = None
    if n_runs:
        runs = simulate_macro_runs(
            platform,
            n_runs,
            seed=seed + RUN_SEED_OFFSET,
            dt=model.dt,
            run_s=MACRO_RUN_S,
        )
    tr, va = split(data, runs, seed)
    gen_s = time.monotonic() - t0
    result = train(model, tr, va, cfg, progress=progress)
    return {
        "platform": platform,
        "variant": "hifi" if hifi else "analytical",
        "dt_s": model.dt,
        "hidden": list(model.config.hidden),
        "gated": model.config.gated,
        "stage_inputs": model.config.stage_inputs,
        "richardson": model.config.richardson,
        "in_dim": model.in_dim,
        "state_dim": model.vehicle.state_dim,
        "data": {
            "simulator": sim,
            "transitions": tr.n_transitions + va.n_transitions,
            "trajectories": tr.states.shape[0] + va.states.shape[0],
            "horizon_steps": tr.actions.shape[1],
            "seed": seed,
            "val_fraction": 0.1,
            "macro_run_fraction": run_fraction,
        },
        "train": {
            "epochs": result.epochs,
            "best_epoch": result.best_epoch,
            "stopped": result.stopped,
            "wall_s": round(result.wall_s, 1),
            "data_gen_s": round(gen_s, 1),
            "config": asdict(cfg),
        },
        "final_losses": result.final_losses,
        "code_version": code_version(),
    }


def train_config(platform: str, seed: int = 0, **overrides) -> TrainConfig:
    """The analytical training's :class:`TrainConfig`: :data:`TRAIN_MINUTES` and
    :data:`TRAIN_LR_SCHEDULE`, unless ``overrides`` (TrainConfig fields) say otherwise."""
    base = {"max_minutes": TRAIN_MINUTES[platform], "lr_schedule": TRAIN_LR_SCHEDULE}
    return TrainConfig(seed=seed, **{**base, **overrides})


def run_training(
    platform: str,
    n_transitions: int | None = None,
    seed: int = 0,
    cfg: TrainConfig | None = None,
    out: Path | None = None,
    validate: bool = True,
    progress: bool = True,
) -> dict:
    """Train the surrogate of ``platform`` and write ``out`` (default: the shipped checkpoint).

    Returns the model card (also written next to the checkpoint).
    """
    cfg = cfg or train_config(platform, seed)
    n = n_transitions or DEFAULT_TRANSITIONS[platform]
    model = HybridSurrogate(make_vehicle(platform), SurrogateConfig(platform))
    card = _fit(model, n, seed, cfg, progress, hifi=False)
    if validate:
        from models.validation.analytical import validate_surrogate

        card["validation"] = validate_surrogate(model, seed=1000)
    path = out or checkpoint_path(platform)
    save(model, path, card)
    print(f"[wmplan train] wrote {path} and {path.with_suffix('.json')}", file=sys.stderr)
    return card


HIFI_TRANSITIONS = 250_000
FINETUNE_MINUTES = 15.0
# The fine-tune's lr schedule per platform, chosen like MACRO_RUN_FRACTION by hi-fi planning.
# With the paper's constant 1e-3 both were still improving when the clock stopped them; annealed
# (cosine over the 15 min), the AUV's 60 s hi-fi RMSE fell 1.11 -> 0.74 m and the ASV's 2.13 ->
# 1.86 m, and their plans improved.
FINETUNE_LR_SCHEDULE = {"auv": "cosine", "asv": "cosine"}


# The fine-tune's rollout term: 256 windows every 32nd batch instead of the analytical
# training's 32 every 8th. The 50 serial steps cost about the same at either batch (per-op
# overhead: ASV 1.65 vs 1.94 s forward and backward with the correction), and at 32 / 8 they were
# ~85 % of a fine-tune batch; the weight 2.0 keeps the paper's w4 = 0.5 per batch on average.
FINETUNE_ROLLOUT = {"rollout_batch": 256, "rollout_every": 32}
FINETUNE_ROLLOUT_WEIGHT = 2.0
# Equilibrium states in the fine-tune's w_eq term (the analytical training keeps 256): the term
# only pins the residual at rest, and a network pass over 256 rows was ~20 ms of a ~60 ms batch
# (ASV, this CPU; 64 rows: ~49 ms).
FINETUNE_EQ_BATCH = 64


def finetune_config(platform: str, seed: int = 0, **overrides) -> TrainConfig:
    """The fine-tune's :class:`TrainConfig`: :data:`FINETUNE_MINUTES`, the platform's
    :data:`FINETUNE_LR_SCHEDULE`, :data:`FINETUNE_ROLLOUT` and :data:`FINETUNE_EQ_BATCH`,
    unless ``overrides`` (TrainConfig fields) say otherwise."""
    base = {
        "max_minutes": FINETUNE_MINUTES,
        "lr_schedule": FINETUNE_LR_SCHEDULE[platform],
        "weights": LossWeights(rollout=FINETUNE_ROLLOUT_WEIGHT),
        "eq_batch": FINETUNE_EQ_BATCH,
        **FINETUNE_ROLLOUT,
    }
    return TrainConfig(seed=seed, **{**base, **overrides})


# The fitted mean drift the fine-tune's last stage adds, per platform: None (no drift), or
# whether it has the current and wind terms besides the wave terms (``SurrogateConfig``). ASV:
# each term lowered the 60 s hi-fi RMSE (shipped card: 1.00 m after the network alone, 0.90 m
# with both); the AUV's network alone meets its target.
DRIFT_TERMS: dict[str, bool | None] = {"auv": None, "asv": True}


def run_finetune(
    platform: str,
    n_transitions: int | None = None,
    seed: int = 0,
    cfg: TrainConfig | None = None,
    out: Path | None = None,
    progress: bool = True,
    run_fraction: float | None = None,
    gated: bool = False,
) -> dict:
    """Fine-tune the shipped surrogate's residual network on hi-fi transitions (the analytical
    step is not trainable: only the MLP learns), then fit the platform's mean drift
    (:data:`DRIFT_TERMS`), and write the ``{platform}-hifi`` checkpoint.

    ``run_fraction``: share of the data from 60 s macro runs (None: the platform's
    :data:`MACRO_RUN_FRACTION`). ``gated``: keep the residual's transient gate (False by default:
    the hi-fi gap acts in steady state, see ``models.surrogate``). The card's ``validation`` is
    the open-loop table against the hi-fi simulator (so the loader's "does the residual help"
    rule judges it there); ``before_finetune`` is the shipped model on the same trajectories,
    ``before_drift`` the network alone."""
    from models.surrogate.checkpoint import load
    from models.validation.hifi import validate_hifi

    cfg = cfg or finetune_config(platform, seed)
    n = n_transitions or HIFI_TRANSITIONS
    model = load(platform)
    before = validate_hifi(model)
    model.residual_enabled = True
    # Without the Richardson correction: against the hi-fi simulator its millimetres are noise
    # beside a metre-scale gap, and it triples the physics per step of the rollout term.
    model.config = replace(model.config, gated=gated, richardson=False)
    if run_fraction is None:
        run_fraction = MACRO_RUN_FRACTION[platform]
    card = _fit(model, n, seed, cfg, progress, hifi=True, run_fraction=run_fraction)
    card.update(
        base="the shipped analytical checkpoint",
        before_finetune=before,
        validation=validate_hifi(model),
    )
    if DRIFT_TERMS[platform] is not None:
        from models.training.wave_drift import DRIFT_RUNS, DRIFT_SEED, fit_wave_drift

        model, report = fit_wave_drift(
            model, DRIFT_RUNS, DRIFT_SEED, forcing=DRIFT_TERMS[platform], progress=progress
        )
        model = model.float()  # the loader's dtype
        card.update(before_drift=card["validation"], wave_drift=report)
        card["validation"] = validate_hifi(model)
    path = out or checkpoint_path(platform, "hifi")
    save(model, path, card)
    print(f"[wmplan train] wrote {path} and {path.with_suffix('.json')}", file=sys.stderr)
    return card


def run_fit_drift(
    platform: str,
    runs: int | None = None,
    seed: int | None = None,
    src: Path | None = None,
    out: Path | None = None,
    progress: bool = True,
    iterations: int = 2,
) -> dict:
    """The fine-tune's last stage alone: refit the mean drift (:data:`DRIFT_TERMS`) of the
    ``{platform}-hifi`` checkpoint (or ``src``), ``iterations`` Gauss-Newton steps from the drift
    it has, and write it to ``out`` (default: the hi-fi checkpoint). The card keeps everything
    it had, moves its ``validation`` to ``before_drift`` and gains ``wave_drift`` (the fit's
    report) and the new ``validation`` on the same trajectories."""
    from models.surrogate.checkpoint import load, read_card
    from models.training.wave_drift import DRIFT_RUNS, DRIFT_SEED, fit_wave_drift
    from models.validation.hifi import validate_hifi

    if DRIFT_TERMS[platform] is None:
        raise ValueError(f"the {platform} recipe fits no drift (pipeline.DRIFT_TERMS)")
    path = src or checkpoint_path(platform, "hifi")
    model = load(platform, "hifi", path=path)
    card = read_card(path)
    fitted, report = fit_wave_drift(
        model,
        runs=runs or DRIFT_RUNS,
        seed=DRIFT_SEED if seed is None else seed,
        iterations=iterations,
        progress=progress,
        forcing=DRIFT_TERMS[platform],
    )
    card.update(
        before_drift=card.get("validation"),
        wave_drift=report,
        validation=validate_hifi(fitted),
        code_version=code_version(),
    )
    dest = out or checkpoint_path(platform, "hifi")
    save(fitted.float(), dest, card)  # float32 like the other checkpoints (the loader's dtype)
    print(f"[wmplan fit-drift] wrote {dest} and {dest.with_suffix('.json')}", file=sys.stderr)
    return card
