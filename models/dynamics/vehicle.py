"""The interface every simulator implements, so integrators, surrogate and planner stay generic."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from models.dynamics.frames import wrap_angle


class Vehicle(nn.Module):
    """A vehicle's continuous-time model ``x_dot = f(x, a, forcing)``.

    Subclasses set the class attributes and implement :meth:`deriv` and :meth:`thrust_command`.
    Constants live in buffers so ``.to(dtype)`` / ``.to(device)`` move the whole model.

    Attributes:
        name: platform name (``auv`` / ``asv``).
        state_names: one name per state component; ``state_dim = len(state_names)``.
        action_dim: number of thruster commands (normalized, [-1, 1]).
        angle_idx: state indices that are angles (wrapped to [-pi, pi) after each step).
        pos_idx: state indices of the world position used by cost functions.
        yaw_idx: index of the heading psi (not the last angle: the ASV's last is its
            heading-hold error).
        thrust_idx: slice of the actual (lagged) thrusts, N.
        soc_idx: index of the battery state of charge in [0, 1].
    """

    name: str
    state_names: tuple[str, ...]
    action_dim: int
    angle_idx: tuple[int, ...]
    pos_idx: tuple[int, ...]
    yaw_idx: int
    thrust_idx: slice
    soc_idx: int
    tau_a: float

    def __init__(self) -> None:
        super().__init__()
        mask = torch.zeros(self.state_dim, dtype=torch.bool)
        mask[list(self.angle_idx)] = True
        # Not in the state dict: derived from the class's layout, not a parameter.
        self.register_buffer("angle_mask", mask, persistent=False)

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    def deriv(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        """State derivative.

        Args:
            x: ``(..., state_dim)`` state. a: ``(..., action_dim)`` commands in [-1, 1].
            forcing: ``(..., FORCING_DIM)`` environment (see ``environment.py``).
        Returns:
            ``(..., state_dim)`` time derivative (SI units per second).
        """
        raise NotImplementedError

    #: True when :meth:`deriv_components` is the same model as :meth:`deriv` (a subclass that
    #: changes ``deriv`` must set it False); the compiled rollout needs it.
    components_match_deriv: bool = False

    def deriv_components(
        self, x: tuple[Tensor, ...], a: tuple[Tensor, ...], f: tuple[Tensor, ...]
    ) -> tuple[Tensor, ...]:
        """:meth:`deriv` on components (``models.dynamics.componentwise``): ``x`` S tensors,
        ``a`` A commands, ``f`` FORCING_DIM forcing components, all of one broadcast shape;
        returns S derivatives."""
        raise NotImplementedError

    def thrust_target_components(
        self, x: tuple[Tensor, ...], a: tuple[Tensor, ...]
    ) -> tuple[Tensor, ...]:
        """:meth:`thrust_target` on components: one tensor per thruster, N."""
        raise NotImplementedError

    def thrust_command(self, a: Tensor) -> Tensor:
        """Commanded (saturated) thrust per thruster, N, ``(..., n_thrusters)``."""
        raise NotImplementedError

    def thrust_target(self, x: Tensor, a: Tensor) -> Tensor:
        """Thrust the lag converges to in state ``x`` under command ``a`` (including autopilot
        loops), N ``(..., n_thrusters)``."""
        raise NotImplementedError

    def thrust_limits(self) -> tuple[float, float]:
        """Reverse and forward thrust limits of each thruster, N (reverse is negative)."""
        raise NotImplementedError

    def finish_step(self, x_next: Tensor, x_prev: Tensor) -> Tensor:
        """Enforce the invariants after an integration step: wrap angles, SoC in [0, soc_prev].

        Few ops on purpose (this runs once per rollout step): one masked wrap, one clamp.
        """
        out = torch.where(self.angle_mask, wrap_angle(x_next), x_next)
        soc = torch.minimum(out[..., self.soc_idx], x_prev[..., self.soc_idx]).clamp(min=0.0)
        return torch.cat(
            (out[..., : self.soc_idx], soc.unsqueeze(-1), out[..., self.soc_idx + 1 :]), -1
        )

    def rest_state(self, pose: Tensor, soc: float = 1.0) -> Tensor:
        """State at rest at ``pose`` (``(..., n_pose)``, the leading pose entries of the state)."""
        x = torch.zeros(*pose.shape[:-1], self.state_dim, dtype=pose.dtype, device=pose.device)
        x[..., : pose.shape[-1]] = pose
        x[..., self.soc_idx] = soc
        return x

    def position(self, x: Tensor) -> Tensor:
        """World position, ``(..., len(pos_idx))``, m."""
        return x[..., list(self.pos_idx)]
