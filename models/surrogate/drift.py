"""Adding the fitted mean drift's terms to a trained hybrid model."""

from __future__ import annotations

import copy
from dataclasses import replace

from models.surrogate.config import SurrogateConfig, drift_columns
from models.surrogate.model import HybridSurrogate


def with_wave_drift(model: HybridSurrogate, forcing: bool = False) -> HybridSurrogate:
    """A copy of ``model`` with the fitted mean wave drift (``SurrogateConfig.wave_drift``; with
    ``forcing``, also ``drift_forcing``; a model that has those terms keeps them). Coefficients
    ``model`` lacks start at zero and those it has are kept, so the copy predicts what ``model``
    does until the drift is (re)fitted."""
    cfg = model.config
    new_cfg = replace(cfg, wave_drift=True, drift_forcing=forcing or cfg.drift_forcing)
    if new_cfg == cfg:
        return copy.deepcopy(model)
    out = HybridSurrogate(copy.deepcopy(model.vehicle), new_cfg)
    out = out.to(model.feat_mean.dtype)  # load_state_dict would cast to float32
    w = out.drift_w.clone()
    old = _column_starts(cfg)  # each fitted group to its new columns (none without a drift)
    for name, (start, n) in _column_starts(new_cfg).items():
        if name in old:
            w[:, start : start + n] = model.drift_w[:, old[name][0] : old[name][0] + n]
    out.load_state_dict({**model.state_dict(), "drift_w": w})
    out.residual_enabled, out.max_step_s = model.residual_enabled, model.max_step_s
    return out.train(model.training)


def _column_starts(config: SurrogateConfig) -> dict[str, tuple[int, int]]:
    """``drift_columns`` as ``{name: (first column, count)}``."""
    out, start = {}, 0
    for name, n in drift_columns(config):
        out[name] = (start, n)
        start += n
    return out
