"""The hybrid model's shape and constants: what a checkpoint must match to be loaded."""

from __future__ import annotations

from dataclasses import dataclass

from models.surrogate.features import DRIFT_FORCING_FEATURES, WAVE_DRIFT_FEATURES

HIDDEN = (512, 512, 256, 128)
DROPOUT = 0.05
PLAN_DT = 0.1  # s, default planning step
# The network's normalized output is clipped to +-RES_CLIP training standard deviations: far
# outside the data the residual cannot run away (training residuals stay within about 5).
RES_CLIP = 20.0
GATE_N = 0.5  # N: thrust mismatch at which the residual gate reaches tanh(1)
# RK4 is 4th order: one step of h errs by ~C h^5, two steps of h/2 by ~C h^5 / 16, so
# truth - coarse ~ 16/15 (two half steps - coarse) (Richardson extrapolation; Hairer, Norsett and
# Wanner, "Solving Ordinary Differential Equations I", 2nd ed., Sec. II.4).
RICHARDSON = 16.0 / 15.0


@dataclass(frozen=True)
class SurrogateConfig:
    """What a checkpoint must match to be loaded (also stored in the model card)."""

    platform: str
    dt: float = PLAN_DT
    hidden: tuple[int, ...] = HIDDEN
    dropout: float = DROPOUT
    # Transient gate on the residual (``models.surrogate`` docstring). True for a checkpoint
    # trained against the analytical truth, whose coarse-step error is transient; False for a
    # hi-fi fine-tune, whose unmodelled dynamics (drag, thrust curve, wave drift) act in steady
    # state.
    gated: bool = True
    # RK4 stage differences as residual inputs. False only for a checkpoint trained without.
    stage_inputs: bool = True
    # Richardson correction of the coarse step inside the residual. False for a hi-fi
    # fine-tune, whose network learns the whole gap.
    richardson: bool = True
    # A fitted mean wave drift after the network: ``drift_w`` (3, WAVE_DRIFT_FEATURES) maps
    # ``features.wave_drift_features`` to surge, sway and yaw accelerations added to every step
    # (``models.training.wave_drift`` fits it).
    wave_drift: bool = False
    # With ``wave_drift``: the drift also reads ``features.drift_forcing_features`` (the current
    # and wind in the hull's frame), DRIFT_FORCING_FEATURES more columns of ``drift_w``, last.
    drift_forcing: bool = False


def drift_columns(config: SurrogateConfig) -> list[tuple[str, int]]:
    """The fitted drift's feature groups in ``drift_w``'s column order, ``(name, count)``:
    ``wave``, then ``forcing`` with ``config.drift_forcing``; empty without ``wave_drift``."""
    if not config.wave_drift:
        return []
    groups = [("wave", WAVE_DRIFT_FEATURES)]
    if config.drift_forcing:
        groups.append(("forcing", DRIFT_FORCING_FEATURES))
    return groups
