"""The paper's plan cost ``J = d_goal + 0.1 L_path + 100 sum_t phi_coll(p_t)`` and its smooth
obstacle field ``phi(p) = sum_o prod_k sigmoid(alpha (h_k - |p_k - c_k|))`` (alpha = 10)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

ALPHA = 10.0  # 1/m, boundary sharpness of the sigmoid box field
W_PATH = 0.1
W_COLL = 100.0


def collision_field(p: Tensor, centers: Tensor, halves: Tensor, alpha: float = ALPHA) -> Tensor:
    """Smooth obstacle membership, summed over boxes.

    Args:
        p: ``(..., D)`` positions, m (D = 3 for the AUV: x, y, z; 2 for the ASV).
        centers, halves: ``(O, D)`` box centres and half extents, m.
    Returns:
        ``(...)``; about 1 inside a box, 0 far outside, 0.5 on a face.
    """
    return collision_field_components(p.movedim(-1, 0), centers, halves, alpha)


def collision_field_components(
    p: Tensor, centers: Tensor, halves: Tensor, alpha: float = ALPHA
) -> Tensor:
    """:func:`collision_field` of component-major positions ``p`` ``(D, ...)``: returns
    ``(...)``. The planner's layout: each axis is a contiguous block, so a compiled kernel
    vectorizes across candidates (6x faster than ``(..., D)`` at 543 x 810 ASV positions)."""
    if centers.shape[0] == 0:
        return p.new_zeros(p.shape[1:])
    shape = (-1,) + (1,) * (p.dim() - 1)  # (O, 1, ...) against p[k] (...)
    inside = None
    for k in range(p.shape[0]):
        d = halves[:, k].reshape(shape) - (p[k] - centers[:, k].reshape(shape)).abs()
        s = torch.sigmoid(alpha * d)  # (O, ...)
        inside = s if inside is None else inside * s
    return inside.sum(0)


@dataclass
class CostTerms:
    """Per-candidate cost terms, each ``(B,)``."""

    J: Tensor
    d_goal: Tensor
    path: Tensor
    coll: Tensor
    final_pos: Tensor  # (B, D)


def plan_cost(d_goal: Tensor, path: Tensor, coll: Tensor, final_pos: Tensor) -> CostTerms:
    """Combine the terms with the paper's weights."""
    return CostTerms(d_goal + W_PATH * path + W_COLL * coll, d_goal, path, coll, final_pos)
