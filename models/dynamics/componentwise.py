"""Component-wise ("structure of arrays") form of the dynamics, for the compiled rollout.

A state is a tuple of ``S`` tensors of shape ``(B,)`` instead of one ``(B, S)`` tensor, and
every constant is a Python float. Written that way, one RK4 step is pure element-wise
arithmetic on contiguous ``(B,)`` vectors, which ``torch.compile`` fuses into a single loop
over the batch that it vectorizes. The ``(B, S)`` form (``Vehicle.deriv``) stacks 3- and
6-vectors at every stage, and inductor then keeps ~100 intermediate ``(B, k)`` buffers and scalar
loops (measured, Blueboat physics-only, 600 steps: 0.43 ms per step at batch 300 as one compiled
step per call, 0.05 ms in this form under one compiled ``scan``).

Each vehicle's ``deriv_components`` is the same model as its ``deriv`` (a test checks them equal
on random states); ``deriv`` stays the readable reference the truth simulator, the checks and
training use.
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import Tensor

from models.dynamics.frames import wrap_angle

Comps = tuple[Tensor, ...]  # S tensors of shape (B,) (or any common broadcast shape)


def lincomb(coeffs: Sequence[float], xs: Sequence[Tensor]) -> Tensor:
    """``sum_j coeffs[j] * xs[j]`` over the non-zero coefficients (a constant matrix row)."""
    terms = [c * x for c, x in zip(coeffs, xs, strict=True) if c != 0.0]
    if not terms:
        return xs[0] * 0.0
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def matvec(A: Sequence[Sequence[float]], xs: Sequence[Tensor]) -> list[Tensor]:
    """``A @ x`` for a constant matrix given as rows of floats and ``x`` as components."""
    return [lincomb(row, xs) for row in A]


def cross(a: Sequence[Tensor], b: Sequence[Tensor]) -> tuple[Tensor, Tensor, Tensor]:
    """``a x b`` of 3-vectors given as components."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def rk4(vehicle, x: Comps, a: Comps, f: Comps, dt: float) -> Comps:
    """One classical RK4 step of ``vehicle.deriv_components`` with the command held, then the
    invariants of ``Vehicle.finish_step`` (angles wrapped, SoC in ``[0, soc_prev]``)."""
    return rk4_stages(vehicle, x, a, f, dt)[0]


def rk4_stages(
    vehicle, x: Comps, a: Comps, f: Comps, dt: float
) -> tuple[Comps, tuple[Comps, Comps, Comps, Comps]]:
    """:func:`rk4` and its four stage derivatives ``k1..k4`` (S components each)."""
    d = vehicle.deriv_components

    def shifted(k: Comps, h: float) -> Comps:
        return tuple(xi + h * ki for xi, ki in zip(x, k, strict=True))

    k1 = d(x, a, f)
    k2 = d(shifted(k1, 0.5 * dt), a, f)
    k3 = d(shifted(k2, 0.5 * dt), a, f)
    k4 = d(shifted(k3, dt), a, f)
    h = dt / 6.0
    out = [
        xi + h * (p + 2.0 * q + 2.0 * r + s)
        for xi, p, q, r, s in zip(x, k1, k2, k3, k4, strict=True)
    ]
    return finish(vehicle, out, x), (k1, k2, k3, k4)


def finish(vehicle, x_next: Sequence[Tensor], x_prev: Comps) -> Comps:
    """``Vehicle.finish_step`` in components: wrap the angles, SoC in ``[0, soc_prev]``."""
    out = list(x_next)
    for i in vehicle.angle_idx:
        out[i] = wrap_angle(out[i])
    s = vehicle.soc_idx
    out[s] = out[s].minimum(x_prev[s]).clamp(min=0.0)
    return tuple(out)
