"""Hybrid world model: ``s' = s + delta_physics(s, a) + delta_residual(s, a)``.

``delta_physics`` is one RK4 step of the analytical simulator at the planning step ``dt``;
``delta_residual`` is an MLP ([512, 512, 256, 128], GELU, LayerNorm, dropout 0.05) that predicts
the *normalized* gap between that coarse step and the fine truth simulator, on top of an
analytical correction of the coarse step (below). Whatever the network
says, the result is projected back onto the physical invariants: angles wrapped to [-pi, pi),
thrusts inside the T200 limits, state of charge non-increasing.

Residual inputs are translation invariant: the state without its world position, angles as
sin/cos, the command, the forcing's current and wind (NED) and, with
``SurrogateConfig.stage_inputs``, the differences of the coarse RK4 step's stage derivatives,
``dt (k2 - k1), dt (k3 - k2), dt (k4 - k3)``. Those say how far the dynamics bend within one
step, which is what the coarse step gets wrong; the physics step computes them anyway (ASV
model cards, same data, without -> with them: validation one-step loss 0.194 -> 0.082, 60 s
RMSE 0.0067 -> 0.0037 m; README "Surrogate validation"). The planning step is fixed per
checkpoint (recorded in the model card), so ``dt`` is not an input.

With ``SurrogateConfig.sea_state_inputs`` the network also reads the forcing's sea state, in the
hull's frame (:func:`sea_features`): the hi-fi waves move the boat in ways their mean conditions
predict on average. The fine-tune's one-step targets alone make little of them (ASV 60 s hi-fi
RMSE 1.93 m, against 2.05 m for the shipped model, which reads no sea state); with the
long-rollout term (``train.TrainConfig.long_rollout_len``, 200 steps) 1.58 m at weight 1 and
1.40 m at weight 3, the default, but that model plans worse (README "Transfer").
Until 2026-12-22 these inputs were the raw ``(Hs n, Hs e, Tp)``, where a calm sea read Tp = 0,
which no fine-tune world has; every feature now vanishes in a calm sea.

With ``SurrogateConfig.richardson`` the residual has two parts: an analytical Richardson
correction, ``16/15 (two RK4 half steps - the coarse step)`` (:meth:`HybridSurrogate.correction`),
and the network, which learns what is left (its training target is truth minus
:meth:`HybridSurrogate.base_step`). Against the analytical truth (RK4 at 0.01 s) the coarse step's
error is RK4 truncation error, which the extrapolation predicts almost exactly (AUV, 60k
transitions: one-step normalized error 0.0007, against 0.029 for the best network trained on the
whole gap; that network's errors, integrated over 60 s, lost to the physics step). Against the
hi-fi simulator the network carries the unmodelled dynamics. The correction costs two more RK4
steps per step. It is part of the residual: the physics-only baseline stays the one coarse step,
and validation reports the correction without the network as its own row.

The network output is multiplied by a transient gate ``g = tanh(|f_target - f| / GATE_N)``:
the coarse step's error comes from the thruster lag (time constant ~ dt), and it vanishes once
the thrusts have converged. Without the gate a trained network's tiny bias at steady state acts
as a phantom force, integrated twice over a rollout (measured: 0.14 m instead of 0.007 m
position error at 60 s for the AUV). A hi-fi fine-tune turns the gate off
(``SurrogateConfig.gated``): the hi-fi simulator's extra drag, thrust curve and wave drift act
in steady state, where the gate would close (measured, ASV, 60 s hi-fi RMSE: 3.17 m with the
gate, 2.13 m without, same data and budget).

Compiled rollouts (:meth:`HybridSurrogate.scan_rollout`) run :meth:`step_components`, the same
step on a tuple of ``(B,)`` components (``models.dynamics.componentwise``), under one ``scan``:
inductor makes it one C++ loop around one vectorized kernel per step. A rollout that needs a
gradient through its inputs runs :meth:`compiled_step` once per step instead.
"""

from __future__ import annotations

import copy
import types
from dataclasses import dataclass, replace

import torch
from torch import Tensor, nn
from torch._higher_order_ops.scan import scan

from models.dynamics import componentwise as cw
from models.dynamics.environment import FORCING_DIM, PHYSICS_FORCING_DIM
from models.dynamics.frames import wrap_angle
from models.dynamics.integrate import rk4_stages, rk4_step
from models.dynamics.vehicle import Vehicle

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
# rollout_shared, compiled: a candidate joins the simulated batch at the start of the segment
# its own commands start in, and segments are at least JOIN_TICKS long: a planner's passes have
# hundreds of distinct first ticks (every step end, every delta), and one compiled scan call per
# tick would cost more than the few extra ticks a candidate is simulated for from its parent's
# state (same commands, same result).
JOIN_TICKS = 32
# Inductor options of the compiled scan. ``max_fusion_size``: inductor fuses at most 64 nodes
# into one kernel by default, which cut the AUV step (~2000 element-wise ops) into 13 loops over
# the batch, each recomputing what it needs (31 sines and 31 cosines per tick, 12 of each
# distinct); one loop instead: 0.158 -> 0.125 ms per step at batch 512 (ASV unchanged, 0.045).
SCAN_OPTIONS = {"cpp_wrapper": True, "max_fusion_size": 4096}
# The sea-state inputs (SurrogateConfig.sea_state_inputs), see :func:`sea_features`.
SEA_FEATURES = 6
# The hull-frame forcing inputs (SurrogateConfig.hull_forcing_inputs), see :func:`hull_features`.
HULL_FEATURES = 4
# The forcing entries they turn (``environment`` module docstring): current n, e; wind n, e.
HULL_FORCING_IDX = (0, 1, 3, 4)
TP_REF_S = 5.5  # s, the middle of the fine-tune's peak periods (4-7 s)
# The fitted mean wave drift (``SurrogateConfig.wave_drift``, :func:`wave_drift_features`): the
# body accelerations it adds, by state name, and its feature count.
WAVE_DRIFT_STATES = ("u", "v", "r")
WAVE_DRIFT_FEATURES = 10
# ... the current and wind terms it may add (``SurrogateConfig.drift_forcing``) ...
DRIFT_FORCING_FEATURES = 4
# ... the waves' sway damping terms (``SurrogateConfig.drift_sway``) ...
DRIFT_SWAY_FEATURES = 6
# ... and the steep-sea terms (``SurrogateConfig.drift_steep``): hinges in the wave steepness
# 2 pi Hs / (g Tp^2) starting at these knots (README, "The steep-sea drift terms"), in units of
# STEEP_UNIT, each times the encounter angle's harmonics [1, cos b, sin b, cos 2b, sin 2b].
STEEP_KNOTS = (0.01, 0.02)
STEEP_UNIT = 0.01
DRIFT_STEEP_FEATURES = 5 * len(STEEP_KNOTS)
GRAVITY = 9.81  # m/s^2, for the deep-water wavelength g Tp^2 / (2 pi)


def hull_features(
    psi: Tensor, cur_n: Tensor, cur_e: Tensor, wind_n: Tensor, wind_e: Tensor
) -> list[Tensor]:
    """The network's HULL_FEATURES inputs, each shaped like ``psi`` (broadcast): the forcing's
    horizontal current and wind (NED, m/s) turned into the hull's frame by the heading ``psi``
    (rad), ``[current forward, current starboard, wind forward, wind starboard]``. The raw NED
    inputs leave the network to learn that rotation, a product of inputs; these give it the
    quantities the hull's drift depends on."""
    psi, cur_n, cur_e, wind_n, wind_e = torch.broadcast_tensors(psi, cur_n, cur_e, wind_n, wind_e)
    c, s = torch.cos(psi), torch.sin(psi)
    return [*_to_hull(c, s, cur_n, cur_e), *_to_hull(c, s, wind_n, wind_e)]


def _to_hull(c: Tensor, s: Tensor, north: Tensor, east: Tensor) -> tuple[Tensor, Tensor]:
    """A horizontal NED vector turned into the hull's frame, ``c, s`` the cosine and sine of the
    heading: ``(forward, starboard)``, in the vector's units."""
    return north * c + east * s, -north * s + east * c


def sea_features(psi: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> list[Tensor]:
    """The network's SEA_FEATURES sea-state inputs, each shaped like ``psi`` (broadcast), from
    the heading ``psi`` (rad) and the forcing's sea vector (Hs along the waves' heading, NED, m;
    Tp, s).

    In the hull's frame, where the waves act: with ``(h_f, h_s)`` the Hs vector forward and to
    starboard, ``[h_f, h_s, h_f^2 - h_s^2, 2 h_f h_s, Hs^2, Hs (Tp - TP_REF_S)]`` (m, m^2, m s):
    the first and second harmonics of the encounter angle (the mean wave load of a 60 s run has
    both, README "Transfer"), its isotropic Hs^2 part and the period. All vanish in a calm sea,
    whatever Tp reads, so calm water is the limit of the training's small seas, not an input it
    never saw (the raw ``(Hs n, Hs e, Tp)`` read Tp = 0 there)."""
    psi, hs_n, hs_e, tp = torch.broadcast_tensors(psi, hs_n, hs_e, tp)
    h_f, h_s = _to_hull(torch.cos(psi), torch.sin(psi), hs_n, hs_e)
    hs2 = hs_n * hs_n + hs_e * hs_e
    return [
        h_f,
        h_s,
        h_f * h_f - h_s * h_s,
        2.0 * h_f * h_s,
        hs2,
        torch.sqrt(hs2) * (tp - TP_REF_S),
    ]


def wave_drift_features(psi: Tensor, u: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> Tensor:
    """The WAVE_DRIFT_FEATURES inputs of the fitted mean wave drift, ``(..., 10)`` (broadcast),
    from the heading ``psi`` (rad), the surge speed ``u`` (m/s) and the forcing's sea vector.

    With :func:`sea_features`' Hs vector ``(h_f, h_s)`` in the hull's frame:
    ``q = [Hs^2, Hs h_f, Hs h_s, h_f^2 - h_s^2, 2 h_f h_s]`` (m^2) and ``q u``. A mean
    second-order wave load grows with the amplitude squared and has a first and a second
    harmonic in the encounter angle (Faltinsen 1990, *Sea loads on ships and offshore
    structures*, ch. 5); the ``q u`` half lets it change with speed (added resistance). All
    vanish in a calm sea."""
    q = _wave_harmonics(psi, hs_n, hs_e, tp)
    return torch.cat((q, q * u.unsqueeze(-1)), -1)


def drift_sway_features(psi: Tensor, v: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> Tensor:
    """The DRIFT_SWAY_FEATURES inputs of the fitted drift (``SurrogateConfig.drift_sway``),
    ``(..., 6)`` (broadcast): the sway speed through the water ``v`` (m/s; the drift passes the
    hull's sway less the current's, as the drag acts on the relative velocity) times
    ``Hs [1, cos b, sin b, cos 2b, sin 2b]`` and ``Hs^2`` (m, m^2), ``b`` the waves' encounter
    angle (from :func:`sea_features`' Hs vector in the hull's frame; the angle terms are 0 in a
    calm sea).

    In beam seas the hi-fi hull drifts sideways more slowly under the same wind (README, "The
    waves' sway damping"): the wave-driven sway oscillation raises the quadratic sway drag's
    effective linear damping, in proportion to the oscillation's amplitude, i.e. to Hs (a
    describing-function argument; Hs^2 takes the curvature), with the encounter angle's
    harmonics. The ``q u`` half of :func:`wave_drift_features` (surge speed only) cannot give
    it. All vanish in a calm sea and when the hull drifts with the current."""
    hs, ang = _encounter_harmonics(psi, hs_n, hs_e, tp)
    q = torch.cat((hs.unsqueeze(-1) * ang, (hs * hs).unsqueeze(-1)), -1)
    return q * v.unsqueeze(-1)


def _encounter_harmonics(
    psi: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor
) -> tuple[Tensor, Tensor]:
    """Hs ``(...)`` (m) and the waves' encounter angle harmonics ``[1, cos b, sin b, cos 2b,
    sin 2b]`` ``(..., 5)``, from :func:`sea_features`' Hs vector in the hull's frame; the angle
    terms are 0 in a calm sea."""
    h_f, h_s, c2, s2, hs2, _ = sea_features(psi, hs_n, hs_e, tp)
    hs = torch.sqrt(hs2)
    inv = 1.0 / hs.clamp(min=1e-9)  # h_f, h_s, c2 and s2 are 0 where Hs is
    ang = torch.stack(
        (torch.ones_like(hs), h_f * inv, h_s * inv, c2 * inv * inv, s2 * inv * inv), -1
    )
    return hs, ang


def drift_steep_features(psi: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> Tensor:
    """The DRIFT_STEEP_FEATURES inputs of the fitted drift (``SurrogateConfig.drift_steep``),
    ``(..., 10)`` (broadcast): for each of :data:`STEEP_KNOTS`, ``max(0, S - knot) /
    STEEP_UNIT`` times ``[1, cos b, sin b, cos 2b, sin 2b]``, where ``S = 2 pi Hs / (g Tp^2)``
    is the wave steepness (Hs over the peak wavelength) and ``b`` the waves' encounter angle
    (from :func:`sea_features`' Hs vector in the hull's frame).

    The hi-fi hull's mean response to the waves is a threshold in the steepness, not a power
    of Hs: in beam seas of Hs 0.8 m it loses 0.105 m/s of its 0.58 m/s forward speed at Tp 4 s,
    0.010 at Tp 5.5 s and 0.003 at Tp 7 s, and at Tp 4 s the loss grows about linearly from
    Hs 0.33 m (README, "The steep-sea drift terms"). The wave features (Hs^2 and its
    harmonics) do not read Tp; these hinges do. All vanish in a calm sea and in seas less
    steep than the first knot."""
    hs, ang = _encounter_harmonics(psi, hs_n, hs_e, tp)
    steep = 2.0 * torch.pi * hs / (GRAVITY * tp.clamp(min=1.0) ** 2)  # Tp is 0 in a calm sea
    return torch.cat(
        [ang * ((steep - k).clamp(min=0.0) / STEEP_UNIT).unsqueeze(-1) for k in STEEP_KNOTS], -1
    )


def _wave_harmonics(psi: Tensor, hs_n: Tensor, hs_e: Tensor, tp: Tensor) -> Tensor:
    """:func:`wave_drift_features`' ``q = [Hs^2, Hs h_f, Hs h_s, h_f^2 - h_s^2, 2 h_f h_s]``,
    ``(..., 5)`` (m^2)."""
    h_f, h_s, c2, s2, hs2, _ = sea_features(psi, hs_n, hs_e, tp)
    hs = torch.sqrt(hs2)
    return torch.stack((hs2, hs * h_f, hs * h_s, c2, s2), -1)


def drift_forcing_features(
    psi: Tensor, cur_n: Tensor, cur_e: Tensor, wind_n: Tensor, wind_e: Tensor
) -> Tensor:
    """The DRIFT_FORCING_FEATURES current and wind inputs of the fitted drift
    (``SurrogateConfig.drift_forcing``), ``(..., 4)`` (broadcast): with :func:`hull_features`'
    current ``(c_f, c_s)`` and wind ``(w_f, w_s)`` in the hull's frame (m/s),
    ``[c_f, c_s, |w| w_f, |w| w_s]`` (m/s, m^2/s^2). The current acts through the relative
    velocity (Fossen 2021 eq. 6.88; linear near the hull's own speed), the wind load grows with
    its speed squared (``0.5 rho_a V^2 C A``, Fossen 2021 section 10.1). All vanish in still air
    and water."""
    c_f, c_s, w_f, w_s = hull_features(psi, cur_n, cur_e, wind_n, wind_e)
    w = torch.sqrt(w_f * w_f + w_s * w_s)
    return torch.stack((c_f, c_s, w * w_f, w * w_s), -1)


@dataclass(frozen=True)
class SurrogateConfig:
    """What a checkpoint must match to be loaded (also stored in the model card)."""

    platform: str
    dt: float = PLAN_DT
    hidden: tuple[int, ...] = HIDDEN
    dropout: float = DROPOUT
    # Transient gate on the residual (see the module docstring). True for a checkpoint trained
    # against the analytical truth, whose coarse-step error is transient; False for a hi-fi
    # fine-tune, whose unmodelled dynamics (drag, thrust curve, wave drift) act in steady state.
    gated: bool = True
    # RK4 stage differences as residual inputs (module docstring). False for the checkpoints
    # trained before them (their config has no such key).
    stage_inputs: bool = True
    # Richardson correction of the coarse step inside the residual (module docstring). False
    # for the checkpoints trained before it (their config has no such key).
    richardson: bool = True
    # The forcing's sea state (Hs along the waves' heading, Tp) as residual inputs, after the
    # stage differences. The analytical model has no waves, so only a hi-fi fine-tune has use
    # for them (README, "Transfer"); False for the checkpoints trained before them.
    sea_state_inputs: bool = False
    # The current and wind in the hull's frame (:func:`hull_features`) as residual inputs, after
    # the sea state; False for the checkpoints trained before them.
    hull_forcing_inputs: bool = False
    # A fitted mean wave drift after the network: ``drift_w`` (3, WAVE_DRIFT_FEATURES) maps
    # :func:`wave_drift_features` to surge, sway and yaw accelerations added to every step
    # (``models.training.wave_drift`` fits it); False for the checkpoints before it.
    wave_drift: bool = False
    # With ``wave_drift``: the drift also reads :func:`drift_forcing_features` (the current and
    # wind in the hull's frame), ``drift_w`` (3, WAVE_DRIFT_FEATURES + DRIFT_FORCING_FEATURES).
    drift_forcing: bool = False
    # With ``wave_drift``: the drift also reads :func:`drift_sway_features` (the waves' sway
    # damping), DRIFT_SWAY_FEATURES more columns of ``drift_w``, last.
    drift_sway: bool = False
    # With ``wave_drift``: the drift also reads :func:`drift_steep_features` (hinges in the wave
    # steepness), DRIFT_STEEP_FEATURES more columns of ``drift_w``, last.
    drift_steep: bool = False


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


class HybridSurrogate(nn.Module):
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
        if config.sea_state_inputs:
            self.in_dim += SEA_FEATURES
        if config.hull_forcing_inputs:
            self.in_dim += HULL_FEATURES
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
            self.surge_idx, self.sway_idx = idx[0], idx[1]  # the features' speeds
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
        if self.config.sea_state_inputs:
            sea = forcing[..., PHYSICS_FORCING_DIM:FORCING_DIM].unbind(-1)
            parts.append(torch.stack(sea_features(x[..., self.vehicle.yaw_idx], *sea), -1))
        if self.config.hull_forcing_inputs:
            cur_wind = forcing[..., list(HULL_FORCING_IDX)].unbind(-1)
            parts.append(torch.stack(hull_features(x[..., self.vehicle.yaw_idx], *cur_wind), -1))
        return (torch.cat(parts, -1) - self.feat_mean) / self.feat_std

    def check_forcing(self, forcing: Tensor) -> None:
        """Raise ``ValueError`` unless ``forcing`` ``(..., F)`` has what this model reads: the
        first PHYSICS_FORCING_DIM entries, and the sea state with ``config.sea_state_inputs``."""
        need = FORCING_DIM if self.config.sea_state_inputs else PHYSICS_FORCING_DIM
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

    def drift_features(self, psi: Tensor, u: Tensor, v: Tensor, f: tuple[Tensor, ...]) -> Tensor:
        """The fitted drift's inputs ``(..., F)``, ``F = drift_w.shape[1]``: from the heading,
        surge and sway speeds ``(...)`` and the forcing's FORCING_DIM components (broadcast),
        :func:`wave_drift_features`, then (``config.drift_forcing``)
        :func:`drift_forcing_features`, then (``config.drift_sway``) :func:`drift_sway_features`,
        then (``config.drift_steep``) :func:`drift_steep_features` (the order of
        :func:`drift_columns`)."""
        sea = f[PHYSICS_FORCING_DIM:FORCING_DIM]
        parts = [wave_drift_features(psi, u, *sea)]
        if self.config.drift_forcing:
            parts.append(drift_forcing_features(psi, *(f[i] for i in HULL_FORCING_IDX)))
        if self.config.drift_sway:  # the drag acts on the sway speed through the water
            c_s = _to_hull(torch.cos(psi), torch.sin(psi), f[0], f[1])[1]
            parts.append(drift_sway_features(psi, v - c_s, *sea))
        if self.config.drift_steep:
            parts.append(drift_steep_features(psi, *sea))
        return torch.cat(parts, -1) if len(parts) > 1 else parts[0]

    def wave_drift_step(self, psi: Tensor, u: Tensor, v: Tensor, f: tuple[Tensor, ...]) -> Tensor:
        """The fitted drift's velocity change over one step, ``(..., 3)`` (m/s, m/s, rad/s on
        :data:`WAVE_DRIFT_STATES`): ``dt drift_w`` times :meth:`drift_features`."""
        phi = self.drift_features(psi, u, v, f)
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
                x[..., self.vehicle.yaw_idx],
                x[..., self.surge_idx],
                x[..., self.sway_idx],
                forcing.unbind(-1),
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
        if self.config.sea_state_inputs:
            parts += sea_features(x[v.yaw_idx], *f[PHYSICS_FORCING_DIM:FORCING_DIM])
        if self.config.hull_forcing_inputs:
            parts += hull_features(x[v.yaw_idx], *(f[i] for i in HULL_FORCING_IDX))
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
            dv = self.wave_drift_step(x[v.yaw_idx], x[self.surge_idx], x[self.sway_idx], f)
            res = res.index_add(-1, self.drift_idx, dv.to(res.dtype))
        xn = cw.finish(v, [xi + ri for xi, ri in zip(xp, res.unbind(-1), strict=True)], x)
        lo, hi = v.thrust_limits()
        th = range(v.state_dim)[self.thrust_idx]
        return tuple(xi.clamp(lo, hi) if i in th else xi for i, xi in enumerate(xn))

    def scan_rollout_fn(
        self, use_residual: bool, keep: tuple[int, ...] | None = None, compiled: bool = True
    ):
        """``run(x (S, B), acts (A, T, B), f (FORCING_DIM, B)) -> (x_T (S, B), ys (K, T, B))``:
        the last state and the ``keep`` components (default all ``S``) after each of ``T``
        ticks, one ``scan`` over :meth:`step_components`. Compiled (cached per
        ``(use_residual, keep)``), ``scan`` becomes one C++ loop around one vectorized kernel
        per step: no Python between steps. Inference only (no autograd through it)."""
        idx = tuple(range(self.vehicle.state_dim)) if keep is None else tuple(keep)

        def run(x: Tensor, acts: Tensor, f: Tensor) -> tuple[Tensor, Tensor]:
            # clones: scan's inputs must not alias each other (rows of one tensor would)
            fc = tuple(t.clone() for t in f.unbind(0))

            def body(carry: cw.Comps, a: cw.Comps) -> tuple[cw.Comps, cw.Comps]:
                xn = self.step_components(carry, a, fc, use_residual)
                return xn, tuple(xn[i].clone() for i in idx)  # ys must not alias the carry

            last, ys = scan(
                body,
                tuple(t.clone() for t in x.unbind(0)),
                tuple(t.clone() for t in acts.unbind(0)),
            )
            return torch.stack(last), torch.stack(ys)

        def loop(x: Tensor, acts: Tensor, f: Tensor) -> tuple[Tensor, Tensor]:
            """``run`` as a Python loop over the same step (eager ``scan`` re-traces its body
            through dynamo on every call: minutes for a test)."""
            carry, ys, fc = tuple(x.unbind(0)), [], tuple(f.unbind(0))
            for t in range(acts.shape[1]):
                carry = self.step_components(carry, tuple(acts[:, t].unbind(0)), fc, use_residual)
                ys.append(torch.stack([carry[i] for i in idx]))
            return torch.stack(carry), torch.stack(ys, 1)

        if not compiled:
            return loop
        cache = self.__dict__.setdefault("_scan_fns", {})
        if (use_residual, idx) not in cache:
            torch._dynamo.config.specialize_float = True  # see compiled_step
            # inductor lowers scan to a while_loop that reads its loop index as a scalar
            torch._dynamo.config.capture_scalar_outputs = True
            # Dynamo keeps its compiled graphs per code object and checks a call against every
            # graph's guards in turn; ``run`` of another model or variant fails them only after
            # ~1 ms (measured: an ASV 10-step call 0.51 ms alone, 1.54 ms once two AUV graphs
            # existed). A renamed copy of the code gives each variant its own cache.
            code = run.__code__.replace(co_name=f"scan_rollout_{self.vehicle.name}_{len(cache)}")
            fresh = types.FunctionType(code, run.__globals__, code.co_name, None, run.__closure__)
            cache[use_residual, idx] = torch.compile(fresh, dynamic=True, options=SCAN_OPTIONS)
        return cache[use_residual, idx]

    def can_scan(self, *inputs: Tensor) -> bool:
        """The compiled scan serves this call: the vehicle has a component form, and no
        gradient is asked for through the inputs."""
        if not self.vehicle.components_match_deriv:
            return False
        return not (torch.is_grad_enabled() and any(t.requires_grad for t in inputs))

    def scan_rollout(
        self,
        x0: Tensor,
        actions: Tensor,
        forcing: Tensor,
        use_residual: bool = True,
        compiled: bool = True,
        keep: tuple[int, ...] | None = None,
        components: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """:meth:`rollout` through :meth:`scan_rollout_fn` (no gradient): returns the last
        state ``(B, S)`` and the ``keep`` components ``(B, T + 1, K)`` (default all), or
        ``(K, T + 1, B)`` with ``components`` (the scan's own layout: no copy)."""
        B, T, _ = actions.shape
        cols = list(range(x0.shape[-1])) if keep is None else list(keep)
        if T == 0:
            traj = x0[:, None, cols]
            return x0, traj.permute(2, 1, 0) if components else traj
        if B == 1:  # dynamo specializes size-1 dims: pad to two rows
            f2 = forcing.expand(2, -1) if forcing.dim() == 2 else forcing
            last, traj = self.scan_rollout(
                x0.expand(2, -1),
                actions.expand(2, -1, -1),
                f2,
                use_residual,
                compiled,
                keep,
                components,
            )
            return last[:1], traj[..., :1] if components else traj[:1]
        self.check_forcing(forcing)
        x = x0.T.contiguous()
        f = forcing.expand(B, forcing.shape[-1]).T.to(x.dtype).contiguous()
        acts = actions.permute(2, 1, 0).to(x.dtype).contiguous()  # (A, T, B)
        with torch.no_grad():
            last, ys = self.scan_rollout_fn(use_residual, keep, compiled)(x, acts, f)
        traj = torch.cat((x[cols, None], ys), 1)  # (K, T + 1, B)
        return last.T, traj if components else traj.permute(2, 1, 0)

    def compiled_step(self):
        """``step`` under ``torch.compile`` (dynamic batch), built once per model. The first call
        compiles (tens of seconds on a 2-core CPU; inductor caches it on disk), later calls run
        the fused kernel: ~10x fewer seconds per step than eager at planning batch sizes."""
        if getattr(self, "_compiled", None) is None:
            # Python floats (vehicle parameters, dt) become graph constants instead of lifted
            # scalar inputs re-wrapped every call, and the C++ wrapper replaces inductor's Python
            # call glue: together ~3-4x less per-step overhead at planning batch sizes (the step
            # itself is one fused kernel; see frames.matvec).
            torch._dynamo.config.specialize_float = True
            self._compiled = torch.compile(self.step, dynamic=True, options={"cpp_wrapper": True})
        return self._compiled

    def rollout(
        self,
        x0: Tensor,
        actions: Tensor,
        forcing: Tensor,
        use_residual: bool = True,
        compiled: bool = False,
        keep: tuple[int, ...] | None = None,
        components: bool = False,
    ) -> Tensor:
        """Batched open-loop rollout.

        Args:
            x0: ``(B, S)``; actions: ``(B, T, A)``, each held ``dt`` s; forcing:
                ``(FORCING_DIM,)`` or ``(B, FORCING_DIM)``. keep: the state components to
                return (default all). components: component-major output (below).
        Returns:
            ``(B, T + 1, S)`` (or ``K = len(keep)`` components) including ``x0``; with
            ``components``, ``(K, T + 1, B)`` (for reductions over time, vectorized across the
            batch). ``compiled``: :meth:`scan_rollout` where :meth:`can_scan`, else one
            :meth:`compiled_step` call per step.
        """
        if compiled and self.can_scan(x0, actions, forcing):
            return self.scan_rollout(
                x0, actions, forcing, use_residual, keep=keep, components=components
            )[1]
        if compiled:
            traj = self._compiled_rollout(x0, actions, forcing, use_residual)
        else:
            x = x0
            out = [x0]
            for t in range(actions.shape[1]):
                x = self.step(x, actions[:, t], forcing, use_residual)
                out.append(x)
            traj = torch.stack(out, 1)
        return _select(traj, keep, components)

    def _compiled_rollout(
        self, x0: Tensor, actions: Tensor, forcing: Tensor, use_residual: bool
    ) -> Tensor:
        """The compiled step sees one layout only (contiguous, batch >= 2, time-major actions),
        so one dynamic-batch graph serves every call instead of recompiling per shape."""
        B = x0.shape[0]
        if B == 1:  # dynamo specializes size-1 dims: pad to two rows, drop the copy after
            return self._compiled_rollout(
                x0.expand(2, -1), actions.expand(2, -1, -1), forcing, use_residual
            )[:1]
        step = self.compiled_step()
        x = x0.contiguous()
        acts = actions.transpose(0, 1).contiguous()  # (T, B, A)
        if forcing.dim() == 2:
            forcing = forcing.contiguous()
        out = [x]
        for t in range(acts.shape[0]):
            # clone: a view's storage offset would be specialized (t = 0, 1) and recompile
            x = step(x, acts[t].clone(), forcing, use_residual)
            out.append(x)
        return torch.stack(out, 1)

    def rollout_shared(
        self,
        x0: Tensor,
        actions: Tensor,
        forcing: Tensor,
        base: Tensor,
        use_residual: bool = True,
        compiled: bool = False,
        keep: tuple[int, ...] | None = None,
        components: bool = False,
    ) -> Tensor:
        """:meth:`rollout` of candidates that share command prefixes, each tick's prefix
        simulated once: candidate ``b`` takes the states of candidate ``base[b]`` up to the first
        tick where their commands differ, and is simulated from there on.

        A planner's perturbations change one step's duration, so a candidate's commands equal
        its parent's until that step ends (the optimizer's passes simulate 40-58 % of their
        candidate-steps this way, measured over the ten benchmark missions). The
        result equals :meth:`rollout` (a test checks it); only the work differs. For scoring:
        the gradient of a shared tick flows to the parent, not to the candidate.

        Args:
            x0: ``(B, S)``; actions: ``(B, T, A)``; forcing: ``(FORCING_DIM,)`` or
                ``(B, FORCING_DIM)``. base: ``(B,)`` long, ``base[b]`` a root (``base[r] == r``)
                with the same ``x0`` and forcing as ``b``; roots are simulated from tick 0.
                keep: the state components to return (default all). components: as in
                :meth:`rollout`.
        Returns:
            ``(B, T + 1, S)`` (or ``len(keep)`` components) including ``x0``; ``(K, T + 1, B)``
            with ``components``.
        """
        B, T, _ = actions.shape
        rows = torch.arange(B)
        if not bool((base[base] == base).all()):
            raise ValueError("rollout_shared: every base must be a root (base[base] == base)")
        differs = (actions != actions[base]).any(-1)  # (B, T)
        start = torch.where(differs.any(1), differs.to(torch.int8).argmax(1), T)
        start = torch.where(base == rows, 0, start)  # (B,) first tick simulated
        order = torch.argsort(start, stable=True)  # roots first, then by first own tick
        pos = torch.empty_like(order)
        pos[order] = rows  # position of each candidate in the sorted batch
        s_start, s_base = start[order], pos[base[order]]
        if compiled and self.can_scan(x0, actions, forcing):
            return self._scan_shared(
                x0,
                actions,
                forcing,
                order,
                pos,
                s_start,
                s_base,
                use_residual,
                keep=keep,
                components=components,
            )
        active = torch.searchsorted(s_start, torch.arange(T + 1), right=True).tolist()  # n_t
        step = self.compiled_step() if compiled else self.step
        acts = actions[order].transpose(0, 1).contiguous()  # (T, B, A)
        per_row = forcing.dim() == 2
        f_all = forcing[order].contiguous() if per_row else forcing
        x = x0[order[: active[0]]].contiguous()
        states = [x]  # states[t]: (n_t, S) at tick t, the first n_t sorted rows
        for t in range(T):
            n = active[t]
            if n > x.shape[0]:  # candidates whose own commands start now: the parent's state
                x = torch.cat((x, x[s_base[x.shape[0] : n]]))
                states[t] = x
            f = f_all[:n] if per_row else f_all
            a = acts[t, :n].clone()  # clone: a view's storage offset would be specialized
            if compiled and n == 1:  # dynamo specializes size-1 dims: pad to two rows
                f2 = f.expand(2, -1).contiguous() if per_row else f
                x = step(
                    x.expand(2, -1).contiguous(), a.expand(2, -1).contiguous(), f2, use_residual
                )[:1]
            else:
                x = step(x, a, f, use_residual)
            states.append(x)
        # Candidate b at tick t: its own row once it has one, else its parent's (same states).
        sizes = torch.tensor([len(s) for s in states])
        offset = (sizes.cumsum(0) - sizes)[:, None]  # (T + 1, 1)
        own = rows[None, :] < sizes[:, None]  # (T + 1, B) over sorted rows
        idx = offset + torch.where(own, rows[None, :], s_base[None, :])
        flat = torch.cat(states)  # (sum n_t, S)
        traj = flat[idx[:, pos]].transpose(0, 1)  # (B, T + 1, S) in the caller's order
        return _select(traj, keep, components)

    def _scan_shared(
        self,
        x0: Tensor,
        actions: Tensor,
        forcing: Tensor,
        order: Tensor,
        pos: Tensor,
        s_start: Tensor,
        s_base: Tensor,
        use_residual: bool,
        compiled: bool = True,
        keep: tuple[int, ...] | None = None,
        components: bool = False,
    ) -> Tensor:
        """:meth:`rollout_shared` as a few :meth:`scan_rollout` segments: the sorted batch
        (``order``, ``pos``; first own tick ``s_start`` and parent row ``s_base`` per sorted
        row) grows at segment starts only, at least :data:`JOIN_TICKS` apart; a candidate
        joins at the last segment start at or before its own first tick, from its parent's
        state there. Same result as the per-tick path (up to float rounding). Works in the
        scan's component-major layout ``(K, T + 1, B)`` throughout."""
        B, T, _ = actions.shape
        ticks = sorted({int(t) for t in s_start.tolist() if t < T})  # starts 0: the roots
        seg = [0]
        for t in ticks[1:]:
            if t - seg[-1] >= JOIN_TICKS:
                seg.append(t)
        acts = actions[order]
        f_all = forcing[order] if forcing.dim() == 2 else forcing
        # rows whose own commands start before the next segment: n_at[k] (start < seg[k + 1])
        n_at = torch.searchsorted(s_start, torch.tensor([*seg[1:], T])).tolist()
        out = x0.new_empty(x0.shape[-1] if keep is None else len(keep), T + 1, B)
        x = x0[order[: n_at[0]]]
        for k, (t, n) in enumerate(zip(seg, n_at, strict=True)):
            t_end = seg[k + 1] if k + 1 < len(seg) else T
            if n > x.shape[0]:  # joiners start from their parent's state at tick t
                x = torch.cat((x, x[s_base[x.shape[0] : n]]))
            f = f_all[:n] if f_all.dim() == 2 else f_all
            x_end, traj = self.scan_rollout(
                x, acts[:n, t:t_end], f, use_residual, compiled, keep, components=True
            )
            out[:, t : t_end + 1, :n] = traj
            x = x_end
        # Up to its first own tick a candidate's states are its parent's.
        tick = torch.arange(T + 1)
        rows = torch.arange(B)
        idx = torch.where(tick[:, None] <= s_start, s_base, rows)[:, pos]  # (T + 1, B)
        traj = out.gather(2, idx.expand(out.shape[0], -1, -1))  # (K, T + 1, B), caller's order
        return traj if components else traj.permute(2, 1, 0)


def with_sea_state_inputs(model: HybridSurrogate) -> HybridSurrogate:
    """A copy of ``model`` that also reads the forcing's sea state
    (``SurrogateConfig.sea_state_inputs``): the first layer gains SEA_FEATURES input columns with
    zero weights, so the copy predicts exactly what ``model`` does until it is trained (a
    fine-tune starts from the shipped network, not from scratch)."""
    if model.config.hull_forcing_inputs and not model.config.sea_state_inputs:
        raise ValueError("add the sea-state inputs before the hull-frame ones (input order)")
    return _with_inputs(model, "sea_state_inputs", SEA_FEATURES)


def with_hull_forcing_inputs(model: HybridSurrogate) -> HybridSurrogate:
    """A copy of ``model`` that also reads the hull-frame current and wind
    (``SurrogateConfig.hull_forcing_inputs``), zero-weighted like :func:`with_sea_state_inputs`."""
    return _with_inputs(model, "hull_forcing_inputs", HULL_FEATURES)


def drift_columns(config: SurrogateConfig) -> list[tuple[str, int]]:
    """The fitted drift's feature groups in ``drift_w``'s column order, ``(name, count)``:
    ``wave`` (:func:`wave_drift_features`), then ``forcing`` (``config.drift_forcing``),
    ``sway`` (``config.drift_sway``) and ``steep`` (``config.drift_steep``) where the config has
    them; empty without ``wave_drift``."""
    if not config.wave_drift:
        return []
    groups = [
        ("wave", WAVE_DRIFT_FEATURES, True),
        ("forcing", DRIFT_FORCING_FEATURES, config.drift_forcing),
        ("sway", DRIFT_SWAY_FEATURES, config.drift_sway),
        ("steep", DRIFT_STEEP_FEATURES, config.drift_steep),
    ]
    return [(name, n) for name, n, on in groups if on]


def with_wave_drift(
    model: HybridSurrogate, forcing: bool = False, sway: bool = False, steep: bool = False
) -> HybridSurrogate:
    """A copy of ``model`` with the fitted mean wave drift (``SurrogateConfig.wave_drift``; with
    ``forcing``, also ``drift_forcing``; with ``sway``, also ``drift_sway``; with ``steep``, also
    ``drift_steep``; a model that has those terms keeps them). Coefficients ``model`` lacks
    start at zero and those it has are kept, so the copy predicts what ``model`` does until the
    drift is (re)fitted."""
    cfg = model.config
    new_cfg = replace(
        cfg,
        wave_drift=True,
        drift_forcing=forcing or cfg.drift_forcing,
        drift_sway=sway or cfg.drift_sway,
        drift_steep=steep or cfg.drift_steep,
    )
    if new_cfg == cfg:
        return copy.deepcopy(model)
    out = HybridSurrogate(copy.deepcopy(model.vehicle), new_cfg)
    out = out.to(model.feat_mean.dtype)
    w = out.drift_w.clone()
    old = _column_starts(cfg)  # each fitted group to its new columns (none without a drift)
    for name, (start, n) in _column_starts(new_cfg).items():
        if name in old:
            w[:, start : start + n] = model.drift_w[:, old[name][0] : old[name][0] + n]
    out.load_state_dict({**model.state_dict(), "drift_w": w})
    out.residual_enabled, out.max_step_s = model.residual_enabled, model.max_step_s
    return out.train(model.training)


def _column_starts(config: SurrogateConfig) -> dict[str, tuple[int, int]]:
    """:func:`drift_columns` as ``{name: (first column, count)}``."""
    out, start = {}, 0
    for name, n in drift_columns(config):
        out[name] = (start, n)
        start += n
    return out


def _with_inputs(model: HybridSurrogate, flag: str, n: int) -> HybridSurrogate:
    """A copy of ``model`` with config ``flag`` on and ``n`` zero-weight input columns last."""
    if getattr(model.config, flag):
        return copy.deepcopy(model)
    out = HybridSurrogate(copy.deepcopy(model.vehicle), replace(model.config, **{flag: True}))
    out = out.to(model.feat_mean.dtype)  # load_state_dict would cast to float32
    sd = model.state_dict()
    w = sd["net.body.0.weight"]  # (hidden, in_dim): the new inputs are the last columns
    sd["net.body.0.weight"] = torch.cat((w, w.new_zeros(w.shape[0], n)), 1)
    sd["feat_mean"] = torch.cat((sd["feat_mean"], sd["feat_mean"].new_zeros(n)))
    sd["feat_std"] = torch.cat((sd["feat_std"], sd["feat_std"].new_ones(n)))
    out.load_state_dict(sd)
    out.residual_enabled, out.max_step_s = model.residual_enabled, model.max_step_s
    return out.train(model.training)


def _select(traj: Tensor, keep: tuple[int, ...] | None, components: bool) -> Tensor:
    """The ``keep`` components of ``traj`` ``(B, T + 1, S)``: ``(B, T + 1, K)``, or the
    component-major view ``(K, T + 1, B)`` with ``components``."""
    traj = traj if keep is None else traj[..., list(keep)]
    return traj.permute(2, 1, 0) if components else traj


def state_difference(vehicle: Vehicle, x_to: Tensor, x_from: Tensor) -> Tensor:
    """``x_to - x_from`` with angle components wrapped to [-pi, pi), ``(..., S)``."""
    d = x_to - x_from
    if vehicle.angle_idx:
        idx = list(vehicle.angle_idx)
        d[..., idx] = wrap_angle(d[..., idx])
    return d
