"""Frames and Fossen algebra, batched in torch.

Conventions (Fossen 2021, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.):
NED world frame, body frame x-forward / y-starboard / z-down, zyx Euler angles
(phi roll, theta pitch, psi yaw) in rad, SI units. Every function accepts arbitrary leading batch
dimensions ``...`` and keeps dtype and device of its inputs.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "smtrx",
    "rzyx",
    "tzyx",
    "coriolis",
    "coriolis_times",
    "restoring",
    "wrap_angle",
]


def wrap_angle(x: Tensor) -> Tensor:
    """Wrap angles to [-pi, pi).

    Args:
        x: angles, shape ``(...)``, rad.
    Returns:
        same shape, rad, in [-pi, pi).
    """
    return torch.remainder(x + math.pi, 2.0 * math.pi) - math.pi


def smtrx(a: Tensor) -> Tensor:
    """Skew-symmetric matrix S(a) with S(a) b = a x b.

    Args:
        a: vectors, shape ``(..., 3)``.
    Returns:
        matrices, shape ``(..., 3, 3)``.
    """
    a1, a2, a3 = a.unbind(-1)
    z = torch.zeros_like(a1)
    return torch.stack(
        (
            torch.stack((z, -a3, a2), -1),
            torch.stack((a3, z, -a1), -1),
            torch.stack((-a2, a1, z), -1),
        ),
        -2,
    )


def rzyx(phi: Tensor, theta: Tensor, psi: Tensor) -> Tensor:
    """Rotation matrix body -> NED, R = Rz(psi) Ry(theta) Rx(phi) (Fossen eq. 2.18).

    Args:
        phi, theta, psi: Euler angles, shape ``(...)`` (broadcastable), rad.
    Returns:
        shape ``(..., 3, 3)``; ``p_dot_ned = R @ v_body``.
    """
    phi, theta, psi = torch.broadcast_tensors(phi, theta, psi)
    return torch.stack([torch.stack(row, -1) for row in rzyx_entries(phi, theta, psi)], -2)


def rzyx_entries(phi: Tensor, theta: Tensor, psi: Tensor) -> tuple[tuple[Tensor, ...], ...]:
    """The nine entries of :func:`rzyx`, row by row, each of the angles' broadcast shape (the
    component-wise dynamics use them as they are)."""
    cphi, sphi = torch.cos(phi), torch.sin(phi)
    cth, sth = torch.cos(theta), torch.sin(theta)
    cpsi, spsi = torch.cos(psi), torch.sin(psi)
    return (
        (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        (-sth, cth * sphi, cth * cphi),
    )


def tzyx(phi: Tensor, theta: Tensor) -> Tensor:
    """Euler-rate map T: [phi_dot, theta_dot, psi_dot] = T @ [p, q, r] (Fossen eq. 2.28).

    Singular at theta = +-pi/2 (the zyx representation's gimbal lock); callers keep |theta| well
    below that (the BlueROV2 is passively stable in pitch).

    Args:
        phi, theta: roll and pitch, shape ``(...)``, rad.
    Returns:
        shape ``(..., 3, 3)``.
    """
    phi, theta = torch.broadcast_tensors(phi, theta)
    cphi, sphi = torch.cos(phi), torch.sin(phi)
    cth, tth = torch.cos(theta), torch.tan(theta)
    one, z = torch.ones_like(phi), torch.zeros_like(phi)
    return torch.stack(
        (
            torch.stack((one, sphi * tth, cphi * tth), -1),
            torch.stack((z, cphi, -sphi), -1),
            torch.stack((z, sphi / cth, cphi / cth), -1),
        ),
        -2,
    )


def _sym(M: Tensor) -> Tensor:
    return 0.5 * (M + M.transpose(-1, -2))


def coriolis(M: Tensor, nu: Tensor) -> Tensor:
    """Coriolis-centripetal matrix C(nu) from a mass matrix (Fossen Thm 3.2 / eq. 6.43).

    The mass matrix is symmetrized first, so C is skew-symmetric and ``nu^T C(nu) nu = 0``.
    Linear in M, so ``coriolis(M_RB + M_A, nu) = C_RB + C_A``.

    Args:
        M: ``(..., 6, 6)`` with nu ``(..., 6)`` = [u, v, w, p, q, r], or ``(..., 3, 3)`` with nu
           ``(..., 3)`` = [u, v, r] (3-DOF surge-sway-yaw).
    Returns:
        C, shape ``(..., n, n)``.
    """
    M = _sym(M)
    n = nu.shape[-1]
    if n == 6:
        nu1, nu2 = nu[..., :3], nu[..., 3:]
        a1 = (M[..., :3, :3] @ nu1.unsqueeze(-1) + M[..., :3, 3:] @ nu2.unsqueeze(-1)).squeeze(-1)
        a2 = (M[..., 3:, :3] @ nu1.unsqueeze(-1) + M[..., 3:, 3:] @ nu2.unsqueeze(-1)).squeeze(-1)
        S1, S2 = smtrx(a1), smtrx(a2)
        top = torch.cat((torch.zeros_like(S1), -S1), -1)
        bottom = torch.cat((-S1, -S2), -1)
        return torch.cat((top, bottom), -2)
    if n == 3:
        u, v, r = nu.unbind(-1)
        c13 = -M[..., 1, 1] * v - M[..., 1, 2] * r
        c23 = M[..., 0, 0] * u
        z = torch.zeros_like(u * c13)
        c13, c23 = c13 + z, c23 + z
        return torch.stack(
            (
                torch.stack((z, z, c13), -1),
                torch.stack((z, z, c23), -1),
                torch.stack((-c13, -c23, z), -1),
            ),
            -2,
        )
    raise ValueError(f"coriolis: nu must have length 6 or 3, got {n}")


def matvec(A: Tensor, x: Tensor) -> Tensor:
    """``A @ x`` for a small constant matrix ``A`` ``(m, n)`` and a batch ``x`` ``(..., n)``:
    ``(..., m)``. Written as a broadcast product and sum so ``torch.compile`` fuses it with
    the surrounding pointwise code; a matmul is an opaque library call per RK4 stage."""
    return (x.unsqueeze(-2) * A).sum(-1)


def coriolis_times(M: Tensor, nu: Tensor) -> Tensor:
    """C(nu) @ nu without building C (the rollout hot path).

    Same result as ``(coriolis(M, nu) @ nu[..., None])[..., 0]`` with fewer ops.

    Args:
        M: ``(n, n)`` constant mass matrix, n in {3, 6}.
        nu: ``(..., n)`` body velocity.
    Returns:
        ``(..., n)`` generalized force (N, N m).
    """
    M = _sym(M)
    n = nu.shape[-1]
    if n == 6:
        a = matvec(M, nu)  # (..., 6): [a1, a2] = M nu
        nu1, nu2, a1, a2 = nu[..., :3], nu[..., 3:], a[..., :3], a[..., 3:]
        # [-S(a1) nu2, -S(a1) nu1 - S(a2) nu2] = [nu2 x a1, nu1 x a1 + nu2 x a2]
        f = torch.linalg.cross(nu2, a1, dim=-1)
        m = torch.linalg.cross(nu1, a1, dim=-1) + torch.linalg.cross(nu2, a2, dim=-1)
        return torch.cat((f, m), -1)
    if n == 3:
        u, v, r = nu.unbind(-1)
        c13 = -M[1, 1] * v - M[1, 2] * r
        c23 = M[0, 0] * u
        return torch.stack((c13 * r, c23 * r, -c13 * u - c23 * v), -1)
    raise ValueError(f"coriolis_times: nu must have length 6 or 3, got {n}")


def restoring(
    W: Tensor | float,
    B: Tensor | float,
    phi: Tensor,
    theta: Tensor,
    r_g: Tensor,
    r_b: Tensor,
) -> Tensor:
    """Restoring forces and moments g(eta) about the body origin (Fossen eq. 4.6).

    Note the argument order (phi before theta); Fossen's ``gvect`` takes theta first.

    Args:
        W: weight m g, N. B: buoyancy rho g V, N. (scalars or ``(...)``)
        phi, theta: roll and pitch, ``(...)``, rad.
        r_g, r_b: centres of gravity and buoyancy in the body frame, ``(..., 3)``, m.
    Returns:
        ``(..., 6)`` = [X, Y, Z, K, M, N] with the sign of Fossen's left-hand side
        (``M nu_dot + ... + g(eta) = tau``).
    """
    phi = torch.as_tensor(phi)
    theta = torch.as_tensor(theta, dtype=phi.dtype, device=phi.device)
    W = torch.as_tensor(W, dtype=phi.dtype, device=phi.device)
    B = torch.as_tensor(B, dtype=phi.dtype, device=phi.device)
    r_g = torch.as_tensor(r_g, dtype=phi.dtype, device=phi.device)
    r_b = torch.as_tensor(r_b, dtype=phi.dtype, device=phi.device)
    out = restoring_components(W, B, phi, theta, r_g.unbind(-1), r_b.unbind(-1))
    return torch.stack(torch.broadcast_tensors(*out), -1)


def restoring_components(W, B, phi: Tensor, theta: Tensor, r_g, r_b) -> tuple[Tensor, ...]:
    """The six entries of :func:`restoring`; ``W``, ``B`` and the components of ``r_g``, ``r_b``
    may be floats or tensors (the component-wise dynamics pass floats)."""
    sth, cth = torch.sin(theta), torch.cos(theta)
    sphi, cphi = torch.sin(phi), torch.cos(phi)
    xg, yg, zg = r_g
    xb, yb, zb = r_b
    WmB = W - B
    return (
        WmB * sth,
        -WmB * cth * sphi,
        -WmB * cth * cphi,
        -(yg * W - yb * B) * cth * cphi + (zg * W - zb * B) * cth * sphi,
        (zg * W - zb * B) * sth + (xg * W - xb * B) * cth * cphi,
        -(xg * W - xb * B) * cth * sphi - (yg * W - yb * B) * sth,
    )
