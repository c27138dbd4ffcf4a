"""Macro-actions: the vocabulary shared by simulators, surrogate data, prompts and planners.

A macro is a *constant* thruster command held for the step's duration. Each is defined by the body
wrench it asks for; the command is that wrench allocated onto the thrusters with the forward
model (pseudo-inverse of the AUV allocation matrix; the Blueboat's two-thruster wrench solved
exactly), then converted to normalized T200 commands. The AUV adds a trim heave force to every
macro so it does not sink (it is 0.98 N heavy in water, bluerov2.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import torch
from torch import Tensor

from models.dynamics.blueboat import Blueboat, BlueboatParams
from models.dynamics.bluerov2 import BlueROV2Heavy, BlueROV2Params
from models.dynamics.environment import calm
from models.dynamics.thrusters import t200_command

PLATFORMS = ("auv", "asv")


@dataclass(frozen=True)
class Macro:
    """One macro-action.

    Attributes:
        name: vocabulary word used in prompts and plans.
        description: what it applies, for prompts and docs.
        wrench: requested body wrench ``[X, Y, Z, K, M, N]`` (AUV) or ``[X, Y, N]`` (ASV), N / N m.
        command: normalized thruster commands in [-1, 1], one per thruster.
    """

    name: str
    description: str
    wrench: tuple[float, ...]
    command: tuple[float, ...]


@dataclass(frozen=True)
class MacroSet:
    platform: str
    macros: tuple[Macro, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.macros)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(
                f"unknown macro {name!r} for {self.platform}; known: {', '.join(self.names)}"
            ) from None

    def commands(self, dtype: torch.dtype = torch.float32, device=None) -> Tensor:
        """``(n_macros, action_dim)`` command table; row i is macro i's constant command."""
        return torch.tensor([m.command for m in self.macros], dtype=dtype, device=device)

    def __contains__(self, name: object) -> bool:
        return name in self.names


# AUV wrench magnitudes: 40 N surge/sway gives ~0.49 / 0.43 m/s, 30 N heave ~0.32 m/s and
# 1.2 N m yaw ~0.45 rad/s (against the autopilot's rate loop) with the von Benzon damping:
# moderate inspection speeds, well inside the T200 limits, leaving authority for disturbances.
_AUV_SPEC = (
    (
        "stabilize",
        "hold: trim thrust only (cancels the net weight), no motion demand",
        (0, 0, 0, 0, 0, 0),
    ),
    ("move_forward", "surge ahead, 40 N (about 0.49 m/s steady)", (40, 0, 0, 0, 0, 0)),
    ("move_backward", "surge astern, 40 N (about 0.49 m/s steady)", (-40, 0, 0, 0, 0, 0)),
    ("sway_left", "strafe to port, 40 N (about 0.43 m/s steady)", (0, -40, 0, 0, 0, 0)),
    ("sway_right", "strafe to starboard, 40 N (about 0.43 m/s steady)", (0, 40, 0, 0, 0, 0)),
    ("ascend", "rise, 30 N upward (about 0.33 m/s steady)", (0, 0, -30, 0, 0, 0)),
    ("descend", "dive, 30 N downward (about 0.33 m/s steady)", (0, 0, 30, 0, 0, 0)),
    (
        "turn_left",
        "yaw to port (counter-clockwise from above), 1.2 N m (about 0.45 rad/s)",
        (0, 0, 0, 0, 0, -1.2),
    ),
    (
        "turn_right",
        "yaw to starboard (clockwise from above), 1.2 N m (about 0.45 rad/s)",
        (0, 0, 0, 0, 0, 1.2),
    ),
)

# ASV: 20 N surge gives ~0.8 m/s; turns are pivot turns (no surge demand) at the autopilot's set
# rate, 0.35 rad/s for the 14 N m demand (blueboat.py); the published sway-yaw coupling makes
# them sideslip. Every macro without a yaw demand holds the heading the last turn reached.
_ASV_SPEC = (
    (
        "stabilize",
        "no thrust demand: the boat drifts with wind and current, heading held",
        (0, 0, 0),
    ),
    ("move_forward", "both thrusters ahead, 20 N surge, heading held (about 0.8 m/s)", (20, 0, 0)),
    ("move_backward", "both thrusters astern, 12 N, heading held (about 0.48 m/s)", (-12, 0, 0)),
    ("turn_left", "pivot turn to port (counter-clockwise from above), 0.35 rad/s", (0, 0, -14.0)),
    ("turn_right", "pivot turn to starboard (clockwise from above), 0.35 rad/s", (0, 0, 14.0)),
)


def _auv_macros(p: BlueROV2Params) -> MacroSet:
    B = p.allocation_matrix()
    B_pinv = np.linalg.pinv(B)
    trim = np.array([0, 0, -(p.weight - p.buoyancy), 0, 0, 0])
    out = []
    for name, desc, wrench in _AUV_SPEC:
        f = B_pinv @ (np.asarray(wrench, dtype=float) + trim)
        cmd = t200_command(torch.tensor(f, dtype=torch.float64), p.f_fwd, p.f_rev)
        out.append(Macro(name, desc, tuple(float(w) for w in wrench), tuple(cmd.tolist())))
    return MacroSet("auv", tuple(out))


def _asv_macros(p: BlueboatParams) -> MacroSet:
    out = []
    for name, desc, (X, _, N) in _ASV_SPEC:
        # Invert [X, N] = [T_p + c T_s, 0.5 B (T_p - c T_s)] (the forward model, bug fix 4).
        tp = 0.5 * (X + N / (0.5 * p.beam))
        ts = 0.5 * (X - N / (0.5 * p.beam)) / p.c
        out.append(Macro(name, desc, (float(X), 0.0, float(N)), (tp / p.t_max, ts / p.t_max)))
    return MacroSet("asv", tuple(out))


@cache
def macro_set(platform: str) -> MacroSet:
    """The macro vocabulary of ``auv`` (nine, with sway/heave) or ``asv`` (five, no sway)."""
    if platform == "auv":
        return _auv_macros(BlueROV2Params())
    if platform == "asv":
        return _asv_macros(BlueboatParams())
    raise KeyError(f"unknown platform {platform!r}; known: {', '.join(PLATFORMS)}")


def make_vehicle(platform: str) -> BlueROV2Heavy | Blueboat:
    """The analytical simulator of a platform (float32)."""
    if platform == "auv":
        return BlueROV2Heavy()
    if platform == "asv":
        return Blueboat()
    raise KeyError(f"unknown platform {platform!r}; known: {', '.join(PLATFORMS)}")


# A calm-water response from rest counts as steady once extrapolating the last chunk's start
# rate over the chunk misses its end by less than this (m or rad). Both platforms settle in
# 20-35 s (the slowest mode: the BlueROV2's sway); 60 s used to be simulated, for nothing.
STEADY_TOL = 1e-8
STEADY_CHUNK_S = 5.0
STEADY_MAX_S = 60.0


def _displacements(platform: str, traj: Tensor) -> Tensor:
    """Per macro, the displacement :func:`response_table` tabulates: ``traj (n_macros, T + 1, S)``
    -> ``(n_macros, T)``, positive along the macro's own axis (m or rad, unwrapped)."""
    psi = traj[..., make_vehicle(platform).yaw_idx]
    rows = []
    for i, m in enumerate(macro_set(platform).macros):
        p = traj[i]
        if m.name.startswith("turn"):
            d = torch.cumsum(torch.remainder(psi[i].diff() + torch.pi, 2 * torch.pi) - torch.pi, 0)
        elif m.name in ("ascend", "descend"):
            d = p[1:, 2] - p[0, 2]
        elif m.name.startswith("sway"):
            d = p[1:, 1] - p[0, 1]
        else:
            d = p[1:, 0] - p[0, 0]
        rows.append(d.abs())
    return torch.stack(rows)


_CALM: dict[str, Tensor] = {}


def calm_response(platform: str) -> Tensor:
    """Each macro held from rest in calm water (truth simulator, float64, sampled every
    ``CONTROL_DT``) until it is steady (:data:`STEADY_TOL`; at most :data:`STEADY_MAX_S`):
    ``(n_macros, T + 1, S)``, in :func:`macro_set` order. Simulated once per process (about
    5 s), unless :func:`seed_calm_response` gave it from a disk cache first."""
    if platform not in _CALM:
        _CALM[platform] = _simulate_calm_response(platform)
    return _CALM[platform]


def seed_calm_response(platform: str, table: Tensor) -> None:
    """Use ``table`` (what :func:`calm_response` computed in an earlier process of the same
    code) instead of simulating it again."""
    _CALM[platform] = table


def _simulate_calm_response(platform: str) -> Tensor:
    """:func:`calm_response`, simulated in :data:`STEADY_CHUNK_S` chunks, each from the last
    one's final state (the same RK4 steps as one long run)."""
    from models.dynamics.integrate import CONTROL_DT, simulate_truth

    veh = make_vehicle(platform).double()
    cmds = macro_set(platform).commands(torch.float64)
    n = cmds.shape[0]
    x = veh.rest_state(torch.zeros(n, 6 if platform == "auv" else 3, dtype=torch.float64))
    k = round(STEADY_CHUNK_S / CONTROL_DT)
    parts = [x[:, None]]
    for _ in range(round(STEADY_MAX_S / STEADY_CHUNK_S)):
        chunk = simulate_truth(veh, x, cmds[:, None, :].expand(n, k, -1), calm(torch.float64))
        parts.append(chunk[:, 1:])
        x = chunk[:, -1]
        d = _displacements(platform, torch.cat(parts, 1))
        if d.shape[1] > k + 1:
            start, rate = d[:, -1 - k], d[:, -1 - k] - d[:, -2 - k]
            if (start + k * rate - d[:, -1]).abs().max() < STEADY_TOL:
                break
    return torch.cat(parts, 1)


@cache
def response_table(platform: str) -> dict[str, tuple[float, ...]]:
    """Displacement each macro produces from rest in calm water (truth simulator, sampled every
    ``CONTROL_DT`` until steady, :func:`calm_response`): ``{macro: (0, d1, d2, ...)}``, where d is
    the body-frame surge (forward / backward), sway (sway_*), depth change (ascend / descend) or
    heading change (turn_*) in m or rad, as a positive number. Used to turn a distance or angle
    into a nominal duration with the start-up transient (thruster lag, inertia) included; past
    the table the rate is steady."""
    d = _displacements(platform, calm_response(platform))
    return {m.name: (0.0, *d[i].tolist()) for i, m in enumerate(macro_set(platform).macros)}


def nominal_duration(platform: str, macro: str, amount: float) -> float:
    """Seconds for ``macro`` started from rest to cover ``amount`` (m or rad, see
    :func:`response_table`); beyond the table, extrapolated at the final rate."""
    from models.dynamics.integrate import CONTROL_DT

    tab = response_table(platform)[macro]
    for k in range(1, len(tab)):
        if tab[k] >= amount:
            frac = (amount - tab[k - 1]) / max(tab[k] - tab[k - 1], 1e-12)
            return (k - 1 + frac) * CONTROL_DT
    rate = (tab[-1] - tab[-2]) / CONTROL_DT
    return (len(tab) - 1) * CONTROL_DT + (amount - tab[-1]) / max(rate, 1e-9)


def steady_rates(platform: str) -> dict[str, tuple[float, ...]]:
    """Steady body velocities each macro reaches from rest in calm water (truth simulator,
    :func:`calm_response`): the macros' nominal speeds (checked by the tests; the planner's
    nominal durations use :func:`response_table`, which includes the start-up transient).
    Returns ``{macro: body velocity once steady}`` (``nu``, m/s and rad/s).
    """
    final = calm_response(platform)[:, -1, slice(3, 6) if platform == "asv" else slice(6, 12)]
    return {m.name: tuple(final[i].tolist()) for i, m in enumerate(macro_set(platform).macros)}
