"""``wmplan perf``: rollout throughput of the surrogate and the machine's matmul peak, measured
in the same run, so achieved GFLOP/s can be read against what this CPU can do."""

from __future__ import annotations

import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from models.surrogate import HybridSurrogate


def matmul_peak_gflops(n: int = 1024, repeats: int = 20) -> float:
    """float32 GEMM throughput, GFLOP/s (best of ``repeats``)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * n**3 / best / 1e9


def step_flops(model: HybridSurrogate, batch: int) -> int:
    """FLOPs torch counts for one surrogate step at ``batch`` (matmuls; elementwise uncounted)."""
    x = model.vehicle.rest_state(
        torch.zeros(batch, len(model.vehicle.pos_idx) + len(model.ang_idx))
    )
    a = torch.zeros(batch, model.vehicle.action_dim)
    f = torch.zeros(5)
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        model.step(x, a, f)
    return fc.get_total_flops()


def rollout_throughput(
    model: HybridSurrogate,
    batch: int,
    steps: int = 100,
    compiled: bool = False,
    repeats: int = 3,
    residual: bool = True,
) -> dict:
    """Forward (no-grad) rollout speed at one batch size, with or without the residual MLP."""
    enabled = model.residual_enabled
    model.residual_enabled = residual
    try:
        return _throughput(model, batch, steps, compiled, repeats) | {"residual": residual}
    finally:
        model.residual_enabled = enabled


def _throughput(
    model: HybridSurrogate, batch: int, steps: int, compiled: bool, repeats: int
) -> dict:
    veh = model.vehicle
    n_pose = len(veh.pos_idx) + len(model.ang_idx)
    x0 = veh.rest_state(torch.zeros(batch, n_pose))
    g = torch.Generator().manual_seed(0)
    acts = torch.rand(batch, steps, veh.action_dim, generator=g) * 0.6 - 0.3
    f = torch.zeros(5)
    with torch.no_grad():
        model.rollout(x0, acts[:, :2], f, compiled=compiled)  # warm-up / compile
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            model.rollout(x0, acts, f, compiled=compiled)
            best = min(best, time.perf_counter() - t0)
    flops = step_flops(model, batch) * steps
    return {
        "batch": batch,
        "steps": steps,
        "compiled": compiled,
        "rollouts": model.rollout_mode(compiled),
        "seconds": best,
        "candidate_steps_per_s": batch * steps / best,
        "ms_per_step": 1e3 * best / steps,
        "gflops": flops / best / 1e9,
    }


def rollout_report(
    model: HybridSurrogate,
    batches=(1, 16, 128, 512),
    compiled: bool = False,
    threads: int | None = None,
) -> dict:
    if threads:
        torch.set_num_threads(threads)
    peak = matmul_peak_gflops()
    rows = [
        rollout_throughput(model, b, compiled=compiled, residual=res)
        for res in (True, False)
        for b in batches
    ]
    for r in rows:
        r["fraction_of_peak"] = r["gflops"] / peak
    return {
        "platform": model.vehicle.name,
        "rollouts": model.rollout_mode(compiled),
        "threads": torch.get_num_threads(),
        "matmul_peak_gflops": peak,
        "rollout": rows,
    }
