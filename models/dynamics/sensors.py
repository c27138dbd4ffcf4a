"""Navigation sensor models with seeded noise: what a vessel reports back for a replan.

The measured state has the vehicle's state layout; components no sensor observes with noise
(thrusts from the ESC telemetry, state of charge from the battery monitor) pass through unchanged.
Noise is zero-mean Gaussian with the standard deviations below; pass a ``torch.Generator`` for
reproducible draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from models.dynamics.frames import wrap_angle


@dataclass(frozen=True)
class SensorModel:
    """Per-state-component noise std (same units as the state); 0 = passed through exactly."""

    name: str
    sigma: tuple[float, ...]
    angle_idx: tuple[int, ...]

    def measure(self, x: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Noisy measurement of ``x`` ``(..., S)``; angles re-wrapped to [-pi, pi)."""
        sig = torch.tensor(self.sigma, dtype=x.dtype, device=x.device)
        noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        y = x + sig * noise
        if self.angle_idx:
            idx = list(self.angle_idx)
            y[..., idx] = wrap_angle(y[..., idx])
        return y


# ASV: GNSS position and speed over ground, compass heading, gyro yaw rate. Assumed values for a
# low-cost SBAS-corrected receiver fused with an IMU (not measured on a Blueboat):
# 0.25 m position, 0.05 m/s velocity, 0.01 rad heading, 0.005 rad/s rate. The heading-hold error
# is the autopilot's own state (its held heading minus its heading estimate): no noise of its own.
GPS_COMPASS = SensorModel(
    name="gps",
    sigma=(0.25, 0.25, 0.01, 0.05, 0.05, 0.005, 0.0, 0.0, 0.0, 0.0),
    angle_idx=(2,),
)

# AUV: DVL-aided dead reckoning for x/y (0.1 m), Bar30 depth (0.01 m; 2 mm resolution, Blue
# Robotics), AHRS attitude 0.005 rad, DVL velocity 0.01 m/s (Water Linked A50 class), gyro
# rates 0.002 rad/s. Assumed values, not calibrated.
DVL_NAV = SensorModel(
    name="dvl",
    sigma=(0.1, 0.1, 0.01, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01, 0.002, 0.002, 0.002) + (0.0,) * 9,
    angle_idx=(3, 4, 5),
)


def sensor_for(platform: str) -> SensorModel:
    """The navigation sensor a platform reports with (``asv`` -> GPS, ``auv`` -> DVL)."""
    return {"asv": GPS_COMPASS, "auv": DVL_NAV}[platform]
