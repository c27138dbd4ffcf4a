"""AOT step kernels: the same rollouts as the eager step, loaded from the cache by a fresh model,
used only where they compute exactly the step asked for, and a failed build leaves eager steps."""

from __future__ import annotations

import warnings

import pytest
import torch

from models.dynamics import macro_set
from models.dynamics.macros import _CALM
from models.surrogate import kernels
from models.surrogate.checkpoint import load


def _load(variant: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load("asv", variant)


def _inputs(model, B: int, T: int):
    g = torch.Generator().manual_seed(B)
    veh = model.vehicle
    x0 = veh.rest_state(torch.randn(B, 3, generator=g))
    x0[:, 3:6] = 0.3 * torch.randn(B, 3, generator=g)  # moving: surge, sway, yaw rate
    cmds = macro_set("asv").commands(x0.dtype)
    acts = cmds[torch.randint(len(cmds), (B, T), generator=g)]
    forcing = torch.tensor([0.2, -0.1, 0.0, 1.0, 2.0, 0.3, 0.1, 4.0], dtype=x0.dtype)
    return x0, acts, forcing


@pytest.mark.parametrize("variant", ["", "hifi"])  # the analytical step, the hybrid one
def test_a_cached_kernel_rolls_out_what_the_eager_step_does(kernel_cache, variant: str) -> None:
    model = _load(variant)
    assert kernels.prepare(model, kernel_cache) == "loaded" and model.kernel is not None
    assert model.kernel.residual == model.residual_enabled == (variant == "hifi")
    for B in (1, 5, 40):
        x0, acts, f = _inputs(model, B, 60)
        with torch.no_grad():
            fast = model.rollout(x0, acts, f)
            base = torch.zeros(B, dtype=torch.long)  # every row shares row 0's prefix
            shared = model.rollout_shared(x0[:1].expand(B, -1), acts, f, base)
        kernel = model.__dict__.pop("_kernel")
        with torch.no_grad():
            eager = model.rollout(x0, acts, f)
            eager_shared = model.rollout_shared(x0[:1].expand(B, -1), acts, f, base)
        model.attach_kernel(kernel)
        assert torch.allclose(fast, eager, rtol=1e-5, atol=1e-4), (B, (fast - eager).abs().max())
        assert torch.allclose(shared, eager_shared, rtol=1e-5, atol=1e-4)


def test_the_kernel_serves_only_the_step_it_was_built_for(kernel_cache) -> None:
    model = _load("hifi")
    kernels.prepare(model, kernel_cache)
    x0, acts, f = _inputs(model, 4, 3)
    assert model.plain_step(True, x0, acts, f) != model.step  # no gradient: the kernel
    assert model.plain_step(False, x0, acts, f) == model.step  # the analytical step asked for
    assert model.plain_step(True, x0.double(), acts, f) == model.step  # another dtype
    assert model.plain_step(True, x0, acts, f[:5]) == model.step  # forcing it does not read
    wanted = acts.clone().requires_grad_(True)  # a gradient asked for: eager, with a tape
    assert model.plain_step(True, x0, wanted, f) == model.step
    assert model.rollout(x0, wanted, f).requires_grad


def test_the_kernel_and_the_calm_table_are_found_by_a_fresh_process_s_model(
    kernel_cache,
) -> None:
    """The cache names what a kernel was built from: a model of other weights misses it."""
    model = _load("hifi")
    with torch.no_grad():
        model.net.head.bias += 1e-3
    assert kernels.prepare(model, kernel_cache, build_missing=False) == "missing"
    assert model.kernel is None
    assert list(kernel_cache.glob("asv-calm-*.pt"))
    table = _CALM.pop("asv")
    assert kernels.prepare(_load(""), kernel_cache) == "loaded"
    assert torch.equal(_CALM["asv"], table)  # seeded from the disk, not simulated again


def test_a_failed_build_leaves_eager_steps_and_says_why(tmp_path) -> None:
    blocked = tmp_path / "cache"
    blocked.write_text("a file where the cache directory should be")
    model = _load("")
    what = kernels.prepare(model, blocked)
    assert what.startswith("failed: ") and model.kernel is None
