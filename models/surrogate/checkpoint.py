"""Shipped surrogate checkpoints: ``models/checkpoints/{platform}[-hifi].pt`` plus a JSON model
card of the same stem. Loading checks the file against the code; every failure names the file
and the command that fixes it."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import warnings
from pathlib import Path

import torch

from models.dynamics.macros import make_vehicle
from models.surrogate import HybridSurrogate, SurrogateConfig

CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
FORMAT_VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or does not match this code."""


def physics_only_model(platform: str) -> HybridSurrogate:
    """An untrained surrogate that plans with the one coarse RK4 step alone: what :func:`load`
    gives for a card whose residual does not pay, without reading a checkpoint."""
    model = HybridSurrogate(make_vehicle(platform), SurrogateConfig(platform)).eval()
    model.residual_enabled = False
    return model


def checkpoint_path(platform: str, variant: str = "", directory: Path | None = None) -> Path:
    stem = platform + (f"-{variant}" if variant else "")
    return (directory or CHECKPOINT_DIR) / f"{stem}.pt"


def code_version() -> str:
    """Git commit of the working tree (``unknown`` outside a checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def save(model: HybridSurrogate, path: Path, card: dict) -> None:
    """Write ``path`` (weights + config) and ``path.with_suffix('.json')`` (the model card)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    config = {**dataclasses.asdict(model.config), "hidden": list(model.config.hidden)}
    payload = {
        "format": FORMAT_VERSION,
        "config": {**config, "in_dim": model.in_dim, "state_dim": model.vehicle.state_dim},
        "state_dict": {k: v for k, v in model.state_dict().items() if not k.startswith("vehicle.")},
    }
    torch.save(payload, path)
    path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")


def load(platform: str, variant: str = "", path: Path | None = None) -> HybridSurrogate:
    """Load a platform's surrogate (float32, eval mode).

    Raises:
        CheckpointError: missing, corrupt or mismatched file (message names file and fix).
    """
    path = path or checkpoint_path(platform, variant)
    fix = f"run `wmplan train --platform {platform}{' --hifi' if variant == 'hifi' else ''}`"
    if not path.exists():
        raise CheckpointError(f"surrogate checkpoint {path} is missing; {fix} to create it")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"surrogate checkpoint {path} is unreadable ({exc}); {fix}") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"surrogate checkpoint {path} has an unknown format; {fix}")
    c = payload["config"]
    vehicle = make_vehicle(platform)
    names = {f.name for f in dataclasses.fields(SurrogateConfig)}
    if set(c) != names | {"in_dim", "state_dim"}:
        raise CheckpointError(
            f"surrogate checkpoint {path} has config keys {sorted(c)}, this code reads "
            f"{sorted(names | {'in_dim', 'state_dim'})}; {fix}"
        )
    cfg = SurrogateConfig(**{k: tuple(c[k]) if k == "hidden" else c[k] for k in names})
    if c["platform"] != platform or c["state_dim"] != vehicle.state_dim:
        raise CheckpointError(
            f"surrogate checkpoint {path} is for {c['platform']!r} with state_dim "
            f"{c['state_dim']}, expected {platform!r} with {vehicle.state_dim}; {fix}"
        )
    model = HybridSurrogate(vehicle, cfg)
    if c["in_dim"] != model.in_dim:
        raise CheckpointError(
            f"surrogate checkpoint {path} expects {c['in_dim']} inputs, this code builds "
            f"{model.in_dim}; {fix}"
        )
    try:
        missing, unexpected = model.load_state_dict(payload["state_dict"], strict=False)
    except RuntimeError as exc:
        raise CheckpointError(
            f"surrogate checkpoint {path} does not match the network: {exc}; {fix}"
        ) from exc
    missing = [k for k in missing if not k.startswith("vehicle.")]
    if missing or unexpected:
        raise CheckpointError(
            f"surrogate checkpoint {path} does not match the network "
            f"(missing {missing}, unexpected {unexpected}); {fix}"
        )
    card = read_card(path)
    model.max_step_s = validated_max_step(card)
    helps, gain = residual_helps(card), residual_gain_m(card)
    model.residual_enabled = helps and gain >= PLAN_MIN_GAIN_M
    what = "residual (correction and network)" if cfg.richardson else "residual network"
    if not helps:
        warnings.warn(
            f"{path.with_suffix('.json')}: the {what} does not beat the physics-only "
            "step at every validation horizon; planning with the physics-only step",
            stacklevel=2,
        )
    elif not model.residual_enabled:
        warnings.warn(
            f"{path.with_suffix('.json')}: the {what} beats the physics-only step by "
            f"{1000 * gain:.1f} mm at 60 s, less than {1000 * PLAN_MIN_GAIN_M:.0f}"
            " mm; planning with the physics-only step, which costs far less per step",
            stacklevel=2,
        )
    model.eval()
    return model


def read_card(path: Path) -> dict:
    """The model card next to a checkpoint ({} if absent or unreadable)."""
    try:
        return json.loads(path.with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def validated_max_step(card: dict) -> float | None:
    """The longest macro step (s) the card's validation trajectories hold (``validation.step_s``,
    written by the hi-fi validation), or None when the card names no step range."""
    step = (card.get("validation") or {}).get("step_s")
    return float(step[1]) if step else None


# Planning pays for the residual MLP only where it changes what the planner sees: a compiled
# ASV step with it costs ~2.8 ms at batch 512, the physics-only scan step 0.07 ms (lab
# notebook, "Surrogate validation"), and the planner aims at 0.1 m goal distance. Below this
# gain in 60 s position RMSE the loader plans with the physics-only step.
PLAN_MIN_GAIN_M = 0.01


def residual_gain_m(card: dict) -> float:
    """Physics-only minus residual 60 s validation position RMSE, m (inf when the card has no
    validation to judge by)."""
    val = card.get("validation")
    if not val or "60" not in val["rmse"]:
        return float("inf")
    return val["physics_only_rmse"]["60"]["position_m"] - val["rmse"]["60"]["position_m"]


def residual_helps(card: dict) -> bool:
    """True when the card's validation shows lower position RMSE than physics-only at every
    horizon (or when the card has no validation to judge by)."""
    val = card.get("validation")
    if not val:
        return True
    return all(
        val["rmse"][h]["position_m"] < val["physics_only_rmse"][h]["position_m"]
        for h in val["rmse"]
    )
