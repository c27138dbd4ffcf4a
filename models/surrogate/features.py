"""Hand-built inputs of the hybrid model's fitted mean drift (``SurrogateConfig.wave_drift``).

Every function takes component tensors of any broadcastable shape and returns features that
vanish in a calm sea and in still air and water, so calm conditions are the limit of the data,
not an input the fit never saw.
"""

from __future__ import annotations

import torch
from torch import Tensor

# The forcing entries the drift turns into the hull's frame (``models.dynamics.environment``):
# current n, e; wind n, e.
HULL_FORCING_IDX = (0, 1, 3, 4)
# The body accelerations the drift adds, by state name, and its feature counts.
WAVE_DRIFT_STATES = ("u", "v", "r")
WAVE_DRIFT_FEATURES = 10
DRIFT_FORCING_FEATURES = 4


def to_hull(c: Tensor, s: Tensor, north: Tensor, east: Tensor) -> tuple[Tensor, Tensor]:
    """A horizontal NED vector turned into the hull's frame, ``c, s`` the cosine and sine of the
    heading: ``(forward, starboard)``, in the vector's units."""
    return north * c + east * s, -north * s + east * c


def hull_features(
    psi: Tensor, cur_n: Tensor, cur_e: Tensor, wind_n: Tensor, wind_e: Tensor
) -> list[Tensor]:
    """The horizontal current and wind (NED, m/s) in the hull's frame by the heading ``psi``
    (rad): ``[current forward, current starboard, wind forward, wind starboard]``, each shaped
    like the broadcast inputs."""
    psi, cur_n, cur_e, wind_n, wind_e = torch.broadcast_tensors(psi, cur_n, cur_e, wind_n, wind_e)
    c, s = torch.cos(psi), torch.sin(psi)
    return [*to_hull(c, s, cur_n, cur_e), *to_hull(c, s, wind_n, wind_e)]


def wave_harmonics(psi: Tensor, hs_n: Tensor, hs_e: Tensor) -> Tensor:
    """``q = [Hs^2, Hs h_f, Hs h_s, h_f^2 - h_s^2, 2 h_f h_s]`` ``(..., 5)`` (m^2), with
    ``(h_f, h_s)`` the forcing's Hs vector (along the waves' heading, NED, m) in the hull's
    frame: the first and second harmonics of the encounter angle and the isotropic part."""
    psi, hs_n, hs_e = torch.broadcast_tensors(psi, hs_n, hs_e)
    h_f, h_s = to_hull(torch.cos(psi), torch.sin(psi), hs_n, hs_e)
    hs2 = hs_n * hs_n + hs_e * hs_e
    hs = torch.sqrt(hs2)
    return torch.stack((hs2, hs * h_f, hs * h_s, h_f * h_f - h_s * h_s, 2.0 * h_f * h_s), -1)


def wave_drift_features(psi: Tensor, u: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> Tensor:
    """The WAVE_DRIFT_FEATURES inputs ``(..., 10)``: :func:`wave_harmonics` ``q`` and ``q u``,
    from the heading ``psi`` (rad), the surge speed ``u`` (m/s) and the forcing's sea vector
    (``tp`` is part of the forcing's layout; these terms do not read it).

    A mean second-order wave load grows with the amplitude squared and has a first and a second
    harmonic in the encounter angle (Faltinsen 1990, *Sea loads on ships and offshore
    structures*, ch. 5); the ``q u`` half lets it change with speed (added resistance)."""
    del tp
    q = wave_harmonics(psi, hs_n, hs_e)
    return torch.cat((q, q * u.unsqueeze(-1)), -1)


def drift_forcing_features(
    psi: Tensor, cur_n: Tensor, cur_e: Tensor, wind_n: Tensor, wind_e: Tensor
) -> Tensor:
    """The DRIFT_FORCING_FEATURES inputs ``(..., 4)`` (``SurrogateConfig.drift_forcing``): with
    :func:`hull_features`' current ``(c_f, c_s)`` and wind ``(w_f, w_s)`` in the hull's frame,
    ``[c_f, c_s, |w| w_f, |w| w_s]`` (m/s, m^2/s^2). The current acts through the relative
    velocity (Fossen 2021 eq. 6.88; linear near the hull's own speed), the wind load grows with
    its speed squared (``0.5 rho_a V^2 C A``, Fossen 2021 section 10.1)."""
    c_f, c_s, w_f, w_s = hull_features(psi, cur_n, cur_e, wind_n, wind_e)
    w = torch.sqrt(w_f * w_f + w_s * w_s)
    return torch.stack((c_f, c_s, w * w_f, w * w_s), -1)
