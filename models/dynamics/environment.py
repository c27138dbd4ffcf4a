"""Environment block: ambient current, wind and sea state, and their tensor form for the dynamics.

The dynamics take a ``forcing`` tensor of shape ``(..., FORCING_DIM)`` so candidates in one batch
can see different currents (trial perturbations) at no extra cost:
``[current_n, current_e, current_d, wind_n, wind_e, sea_n, sea_e, sea_tp]``. The first
PHYSICS_FORCING_DIM are velocities in m/s, NED, the direction the water / air moves *toward*: all
the analytical model reads. The sea state follows: significant wave height Hs (m) times the unit
vector the waves travel toward (a wind sea, travelling with the wind, as the hi-fi simulator's
waves do), and the peak period Tp (s; 0 in a calm sea). The analytical model has no waves; the
sea state feeds the replan guard, the hi-fi simulator's wave forcing and a surrogate
with a fitted mean drift (``SurrogateConfig.wave_drift``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor

PHYSICS_FORCING_DIM = 5  # current (3) and wind (2): what the analytical vehicles read
SEA_DIM = 3  # Hs along the waves' heading (2) and Tp
FORCING_DIM = PHYSICS_FORCING_DIM + SEA_DIM


@dataclass(frozen=True)
class Environment:
    """Ambient conditions for one mission (SI units).

    Attributes:
        current_ned: water velocity, NED, m/s (toward).
        wind_speed: wind speed at the vessel, m/s.
        wind_from_deg: meteorological direction the wind comes *from*, deg clockwise from north.
        wave_hs: significant wave height, m.
        wave_tp: peak wave period, s.
    """

    current_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_speed: float = 0.0
    wind_from_deg: float = 0.0
    wave_hs: float = 0.0
    wave_tp: float = 0.0

    def downwind(self) -> tuple[float, float]:
        """Unit vector (north, east) of the direction the wind blows toward."""
        ang = math.radians(self.wind_from_deg)
        return (-math.cos(ang), -math.sin(ang))

    def with_current_error(self, scale: float, rot_rad: float) -> Environment:
        """This environment with the current's speed times ``scale`` and its horizontal
        direction turned by ``rot_rad`` (counter-clockwise in the north-east plane): a current
        forecast that is off by that much. The vertical component is kept."""
        cn, ce, cd = self.current_ned
        c, s = math.cos(rot_rad), math.sin(rot_rad)
        return replace(self, current_ned=(scale * (c * cn - s * ce), scale * (s * cn + c * ce), cd))

    def wind_ned(self) -> tuple[float, float]:
        """Air velocity (toward), NED north/east components, m/s."""
        n, e = self.downwind()
        return (self.wind_speed * n, self.wind_speed * e)

    def forcing(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
    ) -> Tensor:
        """Forcing vector, shape ``(FORCING_DIM,)``; broadcasts against any batch."""
        wn, we = self.wind_ned()
        return torch.tensor(
            [*self.current_ned, wn, we, *self.sea_vector()], dtype=dtype, device=device
        )

    def sea_vector(self) -> tuple[float, float, float]:
        """``(Hs cos chi, Hs sin chi, Tp)``: Hs (m) along the waves' heading chi, the direction
        the wind blows toward, and Tp (s); zeros in a calm sea."""
        if self.wave_hs <= 0.0:
            return (0.0, 0.0, 0.0)
        n, e = self.downwind()
        return (self.wave_hs * n, self.wave_hs * e, self.wave_tp)


def calm(dtype: torch.dtype = torch.float32, device: torch.device | str | None = None) -> Tensor:
    """Zero forcing, shape ``(FORCING_DIM,)``."""
    return torch.zeros(FORCING_DIM, dtype=dtype, device=device)
