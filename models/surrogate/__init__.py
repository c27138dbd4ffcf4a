"""The hybrid world model (analytical Fossen step + learned residual): see ``model``."""

from models.surrogate.config import (
    DROPOUT,
    GATE_N,
    HIDDEN,
    PLAN_DT,
    RES_CLIP,
    RICHARDSON,
    SurrogateConfig,
    drift_columns,
)
from models.surrogate.drift import with_wave_drift
from models.surrogate.features import (
    DRIFT_FORCING_FEATURES,
    HULL_FORCING_IDX,
    WAVE_DRIFT_FEATURES,
    WAVE_DRIFT_STATES,
    drift_forcing_features,
    hull_features,
    wave_drift_features,
)
from models.surrogate.model import HybridSurrogate, ResidualMLP, state_difference
from models.surrogate.rollout import JOIN_TICKS, SCAN_OPTIONS

__all__ = [
    "DRIFT_FORCING_FEATURES",
    "DROPOUT",
    "GATE_N",
    "HIDDEN",
    "HULL_FORCING_IDX",
    "JOIN_TICKS",
    "PLAN_DT",
    "RES_CLIP",
    "RICHARDSON",
    "SCAN_OPTIONS",
    "WAVE_DRIFT_FEATURES",
    "WAVE_DRIFT_STATES",
    "HybridSurrogate",
    "ResidualMLP",
    "SurrogateConfig",
    "drift_columns",
    "drift_forcing_features",
    "hull_features",
    "state_difference",
    "wave_drift_features",
    "with_wave_drift",
]
