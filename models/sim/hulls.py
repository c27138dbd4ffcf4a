"""A seeded family of hulls unlike the model: the hi-fi stand-in with its thrusters, lag and
damping perturbed, the way one real boat or ROV differs from another and from its datasheet.

Each parameter is the stand-in's own value times a factor drawn uniformly from its range in
:data:`FACTORS`; every thruster also gets its own gain (a worn propeller, a different ESC
calibration: the Blueboat's two then pull unequally, so forward legs curve until the heading
hold catches them). Ranges are assumptions of the spread between units, not measurements.
"""

from __future__ import annotations

import random
from dataclasses import replace

from models.sim.hifi import ASV_HIFI, AUV_HIFI, HifiParams

FACTORS = {
    "fwd_gain": (0.80, 1.05),  # thrust at full forward command
    "rev_gain": (0.80, 1.05),
    "damping_scale": (0.85, 1.30),  # hull drag (fouling, payload, trim)
    "tau_a": (0.70, 1.50),  # thruster spin-up
}
THRUSTER_GAIN = (0.90, 1.10)
N_THRUSTERS = {"asv": 2, "auv": 8}


def perturbed_hull(platform: str, seed: int) -> HifiParams:
    """Hull ``seed`` of the family for ``platform`` (reproducible)."""
    base = {"asv": ASV_HIFI, "auv": AUV_HIFI}[platform]
    rng = random.Random(f"hull-{platform}-{seed}")
    scaled = {k: getattr(base, k) * rng.uniform(*r) for k, r in FACTORS.items()}
    gains = tuple(round(rng.uniform(*THRUSTER_GAIN), 4) for _ in range(N_THRUSTERS[platform]))
    return replace(base, **scaled, thruster_gains=gains)
