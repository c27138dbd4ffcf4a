"""Property tests for the Fossen algebra (hypothesis) and a finite-difference check of tzyx."""

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models.dynamics.frames import (
    coriolis,
    coriolis_times,
    restoring,
    rzyx,
    smtrx,
    tzyx,
    wrap_angle,
)

F64 = torch.float64
angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch = st.floats(-1.3, 1.3, allow_nan=False)  # away from the zyx singularity at +-pi/2
vec = st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=3)


@given(angle, pitch, angle)
def test_rzyx_is_a_rotation(phi: float, theta: float, psi: float) -> None:
    R = rzyx(*(torch.tensor(v, dtype=F64) for v in (phi, theta, psi)))
    assert torch.allclose(R @ R.T, torch.eye(3, dtype=F64), atol=1e-12)
    assert abs(torch.linalg.det(R).item() - 1.0) < 1e-12


@given(angle, pitch, angle, vec)
@settings(max_examples=60)
def test_tzyx_is_the_euler_rate_map(phi: float, theta: float, psi: float, w: list[float]) -> None:
    """R_dot = R S(omega) for body rates omega; Theta_dot = T omega must reproduce it."""
    Theta = torch.tensor([phi, theta, psi], dtype=F64)
    omega = torch.tensor(w, dtype=F64)
    Theta_dot = tzyx(Theta[0], Theta[1]) @ omega
    h = 1e-6
    Rp = rzyx(*(Theta + h * Theta_dot))
    Rm = rzyx(*(Theta - h * Theta_dot))
    R_dot_fd = (Rp - Rm) / (2 * h)
    R = rzyx(*Theta)
    assert torch.allclose(R_dot_fd, R @ smtrx(omega), atol=1e-6 * (1 + omega.abs().max().item()))


@given(vec, vec)
def test_smtrx_is_the_cross_product(a: list[float], b: list[float]) -> None:
    ta, tb = torch.tensor(a, dtype=F64), torch.tensor(b, dtype=F64)
    assert torch.allclose(smtrx(ta) @ tb, torch.linalg.cross(ta, tb), atol=1e-12)
    assert torch.allclose(smtrx(ta), -smtrx(ta).T)


def _spd(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(n, n, generator=g, dtype=F64)
    return A @ A.T + n * torch.eye(n, dtype=F64)


@given(st.integers(0, 10_000), st.sampled_from([3, 6]))
def test_coriolis_does_no_work(seed: int, n: int) -> None:
    M = _spd(n, seed)
    nu = torch.randn(n, generator=torch.Generator().manual_seed(seed + 1), dtype=F64)
    C = coriolis(M, nu)
    assert abs((nu @ C @ nu).item()) < 1e-9 * (1 + nu.norm().item() ** 3 * M.norm().item())
    assert torch.allclose(C, -C.T, atol=1e-12)
    assert torch.allclose(coriolis_times(M, nu), C @ nu, atol=1e-10)


def test_coriolis_rigid_body_3dof_matches_fossen() -> None:
    """C_RB(nu) nu for diag(m, m, Iz) is [-m v r, m u r, 0] (Fossen eq. 6.99)."""
    m, Iz = 16.0, 4.1
    M = torch.diag(torch.tensor([m, m, Iz], dtype=F64))
    u, v, r = 0.7, -0.2, 0.3
    Cnu = coriolis(M, torch.tensor([u, v, r], dtype=F64)) @ torch.tensor([u, v, r], dtype=F64)
    assert torch.allclose(Cnu, torch.tensor([-m * v * r, m * u * r, 0.0], dtype=F64))


def test_coriolis_batched_leading_dims() -> None:
    M = _spd(6, 3)
    nu = torch.randn(4, 5, 6, dtype=F64)
    C = coriolis(M, nu)
    assert C.shape == (4, 5, 6, 6)
    assert torch.allclose(C[2, 3], coriolis(M, nu[2, 3]))


@given(angle, pitch)
def test_restoring_neutral_sphere_and_righting_moment(phi: float, theta: float) -> None:
    """W = B with CG = CB: no restoring; CB above CG: the moment opposes roll and pitch."""
    z = torch.zeros(3, dtype=F64)
    tp, tt = torch.tensor(phi, dtype=F64), torch.tensor(theta, dtype=F64)
    assert torch.allclose(restoring(100.0, 100.0, tp, tt, z, z), torch.zeros(6, dtype=F64))
    rb = torch.tensor([0.0, 0.0, -0.01], dtype=F64)
    g = restoring(100.0, 100.0, tp, tt, z, rb)
    # g is on the left-hand side, so a positive K opposes positive roll.
    assert g[3].item() * phi >= -1e-12
    assert g[4].item() * theta >= -1e-12


def test_restoring_matches_fossen_gvect_formula() -> None:
    W, B = 132.57, 131.59
    phi, theta = torch.tensor(0.1, dtype=F64), torch.tensor(-0.2, dtype=F64)
    rg = torch.tensor([0.01, -0.02, 0.03], dtype=F64)
    rb = torch.tensor([0.0, 0.01, -0.01], dtype=F64)
    g = restoring(W, B, phi, theta, rg, rb)
    sth, cth, sphi, cphi = (math.sin(-0.2), math.cos(-0.2), math.sin(0.1), math.cos(0.1))
    expected = [
        (W - B) * sth,
        -(W - B) * cth * sphi,
        -(W - B) * cth * cphi,
        -(-0.02 * W - 0.01 * B) * cth * cphi + (0.03 * W + 0.01 * B) * cth * sphi,
        (0.03 * W + 0.01 * B) * sth + (0.01 * W) * cth * cphi,
        -(0.01 * W) * cth * sphi - (-0.02 * W - 0.01 * B) * sth,
    ]
    assert torch.allclose(g, torch.tensor(expected, dtype=F64), atol=1e-12)


@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_range(x: float) -> None:
    w = wrap_angle(torch.tensor(x, dtype=F64)).item()
    assert -math.pi <= w < math.pi
    assert abs(math.sin(w) - math.sin(x)) < 1e-9 and abs(math.cos(w) - math.cos(x)) < 1e-9
