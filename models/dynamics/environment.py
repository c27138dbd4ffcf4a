"""Environment block: ambient current, wind and sea state, and their tensor form for the dynamics.

The dynamics take a ``forcing`` tensor of shape ``(..., FORCING_DIM)`` so candidates in one batch
can see different currents (trial perturbations) at no extra cost:
``[current_n, current_e, current_d, wind_n, wind_e]`` -- velocities in m/s, NED, the direction the
water / air moves *toward*. Sea state (Hs, Tp) does not enter the analytical model (it feeds the
replan guard and the hi-fi simulator's wave forcing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

FORCING_DIM = 5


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

    def wind_ned(self) -> tuple[float, float]:
        """Air velocity (toward), NED north/east components, m/s."""
        ang = math.radians(self.wind_from_deg)
        return (-self.wind_speed * math.cos(ang), -self.wind_speed * math.sin(ang))

    def forcing(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
    ) -> Tensor:
        """Forcing vector, shape ``(FORCING_DIM,)``; broadcasts against any batch."""
        wn, we = self.wind_ned()
        return torch.tensor([*self.current_ned, wn, we], dtype=dtype, device=device)


def calm(dtype: torch.dtype = torch.float32, device: torch.device | str | None = None) -> Tensor:
    """Zero forcing, shape ``(FORCING_DIM,)``."""
    return torch.zeros(FORCING_DIM, dtype=dtype, device=device)
