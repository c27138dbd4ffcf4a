"""Hybrid world model: ``s' = s + delta_physics(s, a) + delta_residual(s, a)``.

``delta_physics`` is one RK4 step of the analytical simulator at the planning step ``dt``;
``delta_residual`` is an MLP ([512, 512, 256, 128], GELU, LayerNorm, dropout 0.05) that predicts
the *normalized* gap between that coarse step and the fine truth simulator, on top of an
analytical correction of the coarse step (below). Whatever the network says, the result is
projected back onto the physical invariants: angles wrapped to [-pi, pi), thrusts inside the
T200 limits, state of charge non-increasing.

Residual inputs are translation invariant: the state without its world position, angles as
sin/cos, the command, the forcing's current and wind (NED) and, with
``SurrogateConfig.stage_inputs``, the differences of the coarse RK4 step's stage derivatives,
``dt (k2 - k1), dt (k3 - k2), dt (k4 - k3)``. Those say how far the dynamics bend within one
step, which is what the coarse step gets wrong; the physics step computes them anyway. The
planning step is fixed per checkpoint (recorded in the model card), so ``dt`` is not an input.

With ``SurrogateConfig.richardson`` the residual has two parts: an analytical Richardson
correction, ``16/15 (two RK4 half steps - the coarse step)`` (:meth:`HybridSurrogate.correction`),
and the network, which learns what is left (its training target is truth minus
:meth:`HybridSurrogate.base_step`). Against the analytical truth (RK4 at 0.01 s) the coarse
step's error is RK4 truncation error, which the extrapolation predicts almost exactly; against
the hi-fi simulator the network carries the unmodelled dynamics. The correction costs two more
RK4 steps per step. The physics-only baseline stays the one coarse step.

The network output is multiplied by a transient gate ``g = tanh(|f_target - f| / GATE_N)``:
the coarse step's error comes from the thruster lag (time constant ~ dt), and it vanishes once
the thrusts have converged. Without the gate a trained network's tiny bias at steady state acts
as a phantom force, integrated twice over a rollout. A hi-fi fine-tune turns the gate off
(``SurrogateConfig.gated``): the hi-fi simulator's extra drag, thrust curve and wave drift act
in steady state, where the gate would close.

With ``SurrogateConfig.wave_drift`` a fitted linear mean drift (``features``) adds surge, sway
and yaw accelerations after the network.

:meth:`HybridSurrogate.step` works on ``(..., S)`` tensors (eager, autograd);
:meth:`HybridSurrogate.step_components` is the same step on a tuple of ``(B,)`` components
(``models.dynamics.componentwise``), which the compiled ``scan`` rollouts (``rollout``) run as
one C++ loop around one vectorized kernel per step. A test holds the two to the same numbers.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

import models.dynamics.componentwise as cw
from models.dynamics.environment import FORCING_DIM, PHYSICS_FORCING_DIM
from models.dynamics.frames import wrap_angle
from models.dynamics.integrate import rk4_stages, rk4_step
from models.dynamics.vehicle import Vehicle
from models.surrogate.config import (
    GATE_N,
    RES_CLIP,
    RICHARDSON,
    SurrogateConfig,
    drift_columns,
)
from models.surrogate.features import (
    HULL_FORCING_IDX,
    WAVE_DRIFT_STATES,
    drift_forcing_features,
    wave_drift_features,
)
from models.surrogate.rollout import Rollouts


class ResidualMLP(nn.Module):
    """MLP ``(..., in_dim) -> (..., out_dim)``: Linear-LayerNorm-GELU-Dropout blocks, zero head.

    The zero-initialized head makes an untrained surrogate equal to the physics-only model (plus
    the Richardson correction, with ``SurrogateConfig.richardson``).
    """

    def __init__(self, in_dim: int, out_dim: int, hidden: tuple[int, ...], dropout: float) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        d = in_dim
        for h in hidden:
            layers += [nn.Linear(d, h), nn.LayerNorm(h), nn.GELU(), nn.Dropout(dropout)]
            d = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(d, out_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, z: Tensor) -> Tensor:
        return self.head(self.body(z))


class HybridSurrogate(Rollouts, nn.Module):
    """The hybrid world model of one platform.

    Args:
        vehicle: the analytical simulator (its parameters are frozen buffers).
        config: planning step and network shape.
    """

    def __init__(self, vehicle: Vehicle, config: SurrogateConfig) -> None:
        super().__init__()
        if config.platform != vehicle.name:
            raise ValueError(f"config is for {config.platform!r}, vehicle is {vehicle.name!r}")
        self.vehicle = vehicle
        self.config = config
        self.dt = config.dt
        S = vehicle.state_dim
        pos, ang = set(vehicle.pos_idx), set(vehicle.angle_idx)
        self.plain_idx = [i for i in range(S) if i not in pos and i not in ang]
        self.ang_idx = list(vehicle.angle_idx)
        self.thrust_idx = vehicle.thrust_idx
        self.in_dim = (
            len(self.plain_idx) + 2 * len(self.ang_idx) + vehicle.action_dim + PHYSICS_FORCING_DIM
        )
        if config.stage_inputs:
            self.in_dim += 3 * S
        self.net = ResidualMLP(self.in_dim, S, config.hidden, config.dropout)
        # Normalization, set from training data (identity until then).
        self.register_buffer("feat_mean", torch.zeros(self.in_dim))
        self.register_buffer("feat_std", torch.ones(self.in_dim))
        self.register_buffer("res_mean", torch.zeros(S))
        self.register_buffer("res_std", torch.ones(S))
        # Per-component bounds (S,): thrust limits on the thrust slice, +-inf elsewhere. Not in
        # the state dict: derived from the vehicle, and they follow the model's dtype/device.
        lo, hi = vehicle.thrust_limits()
        lo_s, hi_s = torch.full((S,), -torch.inf), torch.full((S,), torch.inf)
        lo_s[self.thrust_idx], hi_s[self.thrust_idx] = lo, hi
        self.register_buffer("state_lo", lo_s, persistent=False)
        self.register_buffer("state_hi", hi_s, persistent=False)
        if config.wave_drift:
            # (3, F) m/s^2 per feature; (B, 3, F) gives each row its own (the fit's differences)
            n_drift = sum(n for _, n in drift_columns(config))
            self.register_buffer("drift_w", torch.zeros(len(WAVE_DRIFT_STATES), n_drift))
            idx = [vehicle.state_names.index(n) for n in WAVE_DRIFT_STATES]
            self.register_buffer("drift_idx", torch.tensor(idx), persistent=False)
            self.surge_idx = idx[0]  # the features' speed
        # False when the checkpoint's own validation shows the residual does not beat the
        # physics-only step at every horizon (checkpoint_io.load); rollouts then skip the MLP.
        self.residual_enabled = True
        # Longest macro step (s) the checkpoint's validation covers, when it validates on macro
        # sequences (the hi-fi cards' ``validation.step_s``); the planner keeps its durations
        # within it (services.planning.optimizer.ceilings). None: no limit.
        self.max_step_s: float | None = None

    # -- pieces -------------------------------------------------------------------------------
    def features(
        self, x: Tensor, a: Tensor, forcing: Tensor, stages: tuple[Tensor, ...] | None = None
    ) -> Tensor:
        """Normalized residual inputs ``(..., in_dim)`` for state ``(..., S)``, command
        ``(..., A)`` and forcing ``(..., FORCING_DIM)`` (broadcast to the batch). ``stages``:
        the physics step's ``k1..k4`` (``integrate.rk4_stages``), computed here when not given
        and ``config.stage_inputs``."""
        ang = x[..., self.ang_idx]
        self.check_forcing(forcing)
        forcing = forcing.expand(*x.shape[:-1], forcing.shape[-1])
        parts = [
            x[..., self.plain_idx],
            torch.sin(ang),
            torch.cos(ang),
            a,
            forcing[..., :PHYSICS_FORCING_DIM],
        ]
        if self.config.stage_inputs:
            if stages is None:
                stages = rk4_stages(self.vehicle, x, a, forcing, self.dt)[1]
            parts += self._stage_differences(stages)
        return (torch.cat(parts, -1) - self.feat_mean) / self.feat_std

    def check_forcing(self, forcing: Tensor) -> None:
        """Raise ``ValueError`` unless ``forcing`` ``(..., F)`` has what this model reads: the
        first PHYSICS_FORCING_DIM entries, and the sea state with ``config.wave_drift``."""
        need = FORCING_DIM if self.config.wave_drift else PHYSICS_FORCING_DIM
        if forcing.shape[-1] < need:
            raise ValueError(
                f"forcing has {forcing.shape[-1]} entries, this surrogate reads "
                f"{need} (Environment.forcing gives them all)"
            )

    def _stage_differences(self, k: tuple) -> list:
        """``dt (k2 - k1), dt (k3 - k2), dt (k4 - k3)``: tensors or component tuples alike."""
        dt = self.dt
        if isinstance(k[0], Tensor):
            return [dt * (k[i + 1] - k[i]) for i in range(3)]
        return [dt * (q - p) for i in range(3) for p, q in zip(k[i], k[i + 1], strict=True)]

    def physics_step(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        """One RK4 step of the analytical model at ``dt``: ``(..., S)``."""
        return rk4_step(self.vehicle, x, a, forcing, self.dt)

    def correction(self, x: Tensor, a: Tensor, forcing: Tensor, x_coarse: Tensor) -> Tensor:
        """Richardson estimate ``(..., S)`` (state units) of the coarse step's error from ``x``
        to ``x_coarse`` (``physics_step(x, a, forcing)``): :data:`RICHARDSON` times two RK4
        half steps minus the coarse step, angles wrapped."""
        h = 0.5 * self.dt
        v = self.vehicle
        fine = rk4_step(v, rk4_step(v, x, a, forcing, h), a, forcing, h)
        return RICHARDSON * state_difference(v, fine, x_coarse)

    def base_step(
        self, x: Tensor, a: Tensor, forcing: Tensor, x_coarse: Tensor | None = None
    ) -> Tensor:
        """What the network corrects: the coarse step (``x_coarse`` when already computed), plus
        :meth:`correction` with ``config.richardson`` (unprojected), ``(..., S)``."""
        xp = self.physics_step(x, a, forcing) if x_coarse is None else x_coarse
        return xp + self.correction(x, a, forcing, xp) if self.config.richardson else xp

    def residual(
        self, x: Tensor, a: Tensor, forcing: Tensor, stages: tuple[Tensor, ...] | None = None
    ) -> Tensor:
        """The network's physical residual ``(..., S)`` (state units): the de-normalized network
        output, times the transient gate when ``config.gated``; :meth:`step` adds it to
        :meth:`base_step`. ``stages``: as in :meth:`features`."""
        return self.residual_from_features(self.features(x, a, forcing, stages), x, a)

    def residual_from_features(self, z: Tensor, x: Tensor, a: Tensor) -> Tensor:
        """:meth:`residual` from its normalized inputs ``z`` ``(..., in_dim)``
        (:meth:`features` of ``x`` ``(..., S)`` and ``a`` ``(..., A)``, which the gate reads):
        training computes ``z`` once per transition instead of once per batch."""
        out = self.net(z.to(self.feat_mean.dtype))
        out = out.clamp(-RES_CLIP, RES_CLIP).to(x.dtype)
        res = out * self.res_std.to(x.dtype) + self.res_mean.to(x.dtype)
        if not self.config.gated:
            return res
        gap = (self.vehicle.thrust_target(x, a) - x[..., self.thrust_idx]).norm(dim=-1)
        return torch.tanh(gap / GATE_N).unsqueeze(-1) * res

    def drift_features(self, psi: Tensor, u: Tensor, f: tuple[Tensor, ...]) -> Tensor:
        """The fitted drift's inputs ``(..., F)``, ``F = drift_w.shape[1]``, from the heading and
        surge speed ``(...)`` and the forcing's FORCING_DIM components (broadcast):
        ``wave_drift_features``, then ``drift_forcing_features`` with ``config.drift_forcing``
        (the order of ``drift_columns``)."""
        phi = wave_drift_features(psi, u, *f[PHYSICS_FORCING_DIM:FORCING_DIM])
        if not self.config.drift_forcing:
            return phi
        return torch.cat((phi, drift_forcing_features(psi, *(f[i] for i in HULL_FORCING_IDX))), -1)

    def wave_drift_step(self, psi: Tensor, u: Tensor, f: tuple[Tensor, ...]) -> Tensor:
        """The fitted drift's velocity change over one step, ``(..., 3)`` (m/s, m/s, rad/s on
        ``WAVE_DRIFT_STATES``): ``dt drift_w`` times :meth:`drift_features`."""
        phi = self.drift_features(psi, u, f)
        w = self.drift_w.to(phi.dtype)
        return (w @ phi.unsqueeze(-1)).squeeze(-1) * self.dt

    def project(self, x_next: Tensor, x_prev: Tensor) -> Tensor:
        """Physical invariants: wrap angles, saturate thrusts, SoC in [0, soc_prev]."""
        x_next = self.vehicle.finish_step(x_next, x_prev)
        lo, hi = self.state_lo.to(x_next.dtype), self.state_hi.to(x_next.dtype)
        return torch.minimum(torch.maximum(x_next, lo), hi)

    # -- model --------------------------------------------------------------------------------
    def step(self, x: Tensor, a: Tensor, forcing: Tensor, use_residual: bool = True) -> Tensor:
        """Next state ``(..., S)`` after ``dt`` seconds under command ``a``."""
        if not (use_residual and self.residual_enabled):
            return self.physics_step(x, a, forcing)
        xp, stages = rk4_stages(self.vehicle, x, a, forcing, self.dt)
        xp = self.base_step(x, a, forcing, xp) + self.residual(x, a, forcing, stages)
        if self.config.wave_drift:
            dv = self.wave_drift_step(
                x[..., self.vehicle.yaw_idx], x[..., self.surge_idx], forcing.unbind(-1)
            )
            xp = xp.index_add(-1, self.drift_idx, dv.to(xp.dtype))
        return self.project(xp, x)

    def step_components(
        self, x: cw.Comps, a: cw.Comps, f: cw.Comps, use_residual: bool = True
    ) -> cw.Comps:
        """:meth:`step` on components (``models.dynamics.componentwise``): ``x`` S tensors
        ``(B,)``, ``a`` A commands ``(B,)``, ``f`` FORCING_DIM forcing components ``(B,)``;
        returns the S next-state components. Needs ``vehicle.components_match_deriv``."""
        v = self.vehicle
        if not (use_residual and self.residual_enabled):
            return cw.rk4(v, x, a, f, self.dt)
        xp, stages = cw.rk4_stages(v, x, a, f, self.dt)
        if self.config.richardson:
            h = 0.5 * self.dt
            fine = cw.rk4(v, cw.rk4(v, x, a, f, h), a, f, h)
            d = [q - p for p, q in zip(xp, fine, strict=True)]
            d = [wrap_angle(di) if i in v.angle_idx else di for i, di in enumerate(d)]
            xp = tuple(p + RICHARDSON * di for p, di in zip(xp, d, strict=True))
        ang = [x[i] for i in self.ang_idx]
        parts = (
            [x[i] for i in self.plain_idx]
            + [torch.sin(t) for t in ang]
            + [torch.cos(t) for t in ang]
            + list(a)
            + list(f[:PHYSICS_FORCING_DIM])
        )
        if self.config.stage_inputs:
            parts += self._stage_differences(stages)
        z = torch.stack(parts, -1)
        z = (z - self.feat_mean) / self.feat_std
        out = self.net(z.to(self.feat_mean.dtype)).clamp(-RES_CLIP, RES_CLIP).to(x[0].dtype)
        res = out * self.res_std.to(out.dtype) + self.res_mean.to(out.dtype)  # (B, S)
        if self.config.gated:
            thrusts = x[self.thrust_idx]
            gap = sum(
                (t - n) ** 2 for t, n in zip(v.thrust_target_components(x, a), thrusts, strict=True)
            )
            res = torch.tanh(torch.sqrt(gap) / GATE_N).unsqueeze(-1) * res
        if self.config.wave_drift:
            dv = self.wave_drift_step(x[v.yaw_idx], x[self.surge_idx], f)
            res = res.index_add(-1, self.drift_idx, dv.to(res.dtype))
        xn = cw.finish(v, [xi + ri for xi, ri in zip(xp, res.unbind(-1), strict=True)], x)
        lo, hi = v.thrust_limits()
        th = range(v.state_dim)[self.thrust_idx]
        return tuple(xi.clamp(lo, hi) if i in th else xi for i, xi in enumerate(xn))


def state_difference(vehicle: Vehicle, x_to: Tensor, x_from: Tensor) -> Tensor:
    """``x_to - x_from`` with angle components wrapped to [-pi, pi), ``(..., S)``."""
    d = x_to - x_from
    if vehicle.angle_idx:
        idx = list(vehicle.angle_idx)
        d[..., idx] = wrap_angle(d[..., idx])
    return d
