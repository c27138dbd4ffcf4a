"""Ahead-of-time compiled step kernels: the surrogate's step as one native kernel, built once per
machine and model, loaded by every later process in milliseconds.

An eager step is ~2000 small torch ops (2-4 ms at planning batch sizes, per-op overhead), so an
uncompiled plan takes tens of seconds; ``torch.compile`` fixes that only after minutes of
compiling in each new process. Here the component-major step (``step_components``, one fused
element-wise loop over the batch) is exported with a symbolic batch size (``torch.export``) and
compiled by AOTInductor into a package under a cache directory: 20-40 s once, then 0.02-0.2 ms
per step (ASV / AUV, analytical or hybrid, batch 2-64) from the first plan of every process.

A kernel is valid for exactly what it was traced from, so its file name is a digest of the
weights and buffers, the config, whether the residual is enabled, the source of
``models/dynamics`` and ``models/surrogate``, the dtype, torch's version and the CPU's vector
instruction set. A missing or stale kernel is rebuilt; a build that fails (no C++ compiler, a
read-only cache) leaves the model on eager steps and says why.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import platform as _platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch import Tensor

log = logging.getLogger("wmplan")

MODEL_SOURCE = Path(__file__).resolve().parents[1]  # models/: the code a kernel is traced from
TRACE_BATCH = 64  # the example batch of the export (the kernel takes any batch >= 2)


class _ComponentStep(torch.nn.Module):
    """``(x (S, B), a (A, B), f (FORCING, B)) -> (S, B)``: :meth:`step_components` on stacked
    components, the layout the kernel vectorizes over."""

    def __init__(self, model) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: Tensor, a: Tensor, f: Tensor) -> Tensor:
        m = self.model
        return torch.stack(m.step_components(x.unbind(0), a.unbind(0), f.unbind(0)))


def forcing_dim(model) -> int:
    """Forcing components the model's step reads (the analytical step 5, the hybrid all 8)."""
    from models.dynamics.environment import FORCING_DIM, PHYSICS_FORCING_DIM

    return FORCING_DIM if model.residual_enabled else PHYSICS_FORCING_DIM


@functools.cache
def _source_digest() -> str:
    """The source under ``models/`` (fixed for the life of a process)."""
    h = hashlib.sha256()
    for p in sorted(MODEL_SOURCE.rglob("*.py")):
        h.update(str(p.relative_to(MODEL_SOURCE)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def kernel_digest(model) -> str:
    """What the kernel of ``model`` is compiled from (see the module docstring), 16 hex digits."""
    h = hashlib.sha256()
    for k, v in sorted(model.state_dict().items()):
        if not (model.residual_enabled or k.startswith("vehicle.")):
            continue  # the analytical step reads none of the network's tensors
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    h.update(repr(model.config).encode())
    parts = (
        model.vehicle.name,
        model.residual_enabled,
        model.feat_mean.dtype,
        torch.__version__,
        torch.backends.cpu.get_cpu_capability(),
        _platform.machine(),
        _source_digest(),
    )
    h.update(repr(parts).encode())
    return h.hexdigest()[:16]


def kernel_path(model, cache_dir: Path) -> Path:
    return Path(cache_dir) / f"{model.vehicle.name}-step-{kernel_digest(model)}.pt2"


def build(model, path: Path) -> Path:
    """Export and compile the step kernel of ``model`` into ``path`` (written atomically)."""
    from models.surrogate.rollout import SCAN_OPTIONS

    veh, dtype = model.vehicle, model.feat_mean.dtype
    n_pose = len(veh.pos_idx) + len(model.ang_idx)
    x = veh.rest_state(torch.zeros(TRACE_BATCH, n_pose, dtype=dtype)).T.contiguous()
    a = torch.zeros(veh.action_dim, TRACE_BATCH, dtype=dtype)
    f = torch.zeros(forcing_dim(model), TRACE_BATCH, dtype=dtype)
    batch = torch.export.Dim("batch", min=2, max=1 << 20)
    with torch.no_grad():
        ep = torch.export.export(
            _ComponentStep(model).eval(),
            (x, a, f),
            dynamic_shapes=({1: batch}, {1: batch}, {1: batch}),
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".pt2", dir=path.parent)
    os.close(fd)
    try:
        torch._inductor.aoti_compile_and_package(
            ep,
            package_path=tmp,
            inductor_configs={"max_fusion_size": SCAN_OPTIONS["max_fusion_size"]},
        )
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


class StepKernel:
    """A loaded kernel with :meth:`HybridSurrogate.step`'s contract for the rows layout:
    ``(x (B, S), a (B, A), forcing (F,) or (B, F)) -> (B, S)``, no gradient."""

    def __init__(self, path: Path, dtype: torch.dtype, n_forcing: int, residual: bool) -> None:
        self.path = path
        self.dtype = dtype
        self.n_forcing = n_forcing
        self.residual = residual  # the hybrid step (else the analytical one)
        package = torch._inductor.aoti_load_package(str(path))
        loader = getattr(package, "loader", None)
        # The package's __call__ flattens and unflattens its arguments as pytrees, ~35 us a
        # call against the kernel's 5-20 us; the loader's boxed run takes the flat list as is.
        self._run: Callable = (
            (lambda *xs: loader.boxed_run(list(xs))[0]) if hasattr(loader, "boxed_run") else package
        )

    def components(self, x: Tensor, a: Tensor, f: Tensor) -> Tensor:
        """The component-major step: ``x (S, B)``, ``a (A, B)``, ``f (F, B)``, B >= 2."""
        return self._run(x, a, f)

    def __call__(self, x: Tensor, a: Tensor, forcing: Tensor) -> Tensor:
        B = x.shape[0]
        if B == 1:  # the kernel's batch is >= 2 (an export specializes size 1)
            return self(x.expand(2, -1), a.expand(2, -1), forcing)[:1]
        f = forcing[..., : self.n_forcing]  # the analytical step reads the first five only
        f = f if f.dim() == 2 else f.expand(B, -1)
        out = self._run(x.T.contiguous(), a.T.contiguous(), f.T.contiguous())
        return out.T


def _seed_calm_table(platform: str, cache_dir: Path) -> None:
    """The macros' calm-water response (``macros.calm_response``, ~5 s of truth simulation a
    process) from ``cache_dir``, or simulated and stored there."""
    from models.dynamics.macros import calm_response, seed_calm_response

    path = Path(cache_dir) / f"{platform}-calm-{_source_digest()[:16]}.pt"
    if path.exists():
        seed_calm_response(platform, torch.load(path, weights_only=True))
        return
    table = calm_response(platform)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".pt", dir=path.parent)
    os.close(fd)
    torch.save(table, tmp)
    os.replace(tmp, path)


def prepare(model, cache_dir: Path, build_missing: bool = True) -> str:
    """What a process needs to plan fast from its first request, from ``cache_dir``: the step
    kernel of ``model``, attached (:meth:`HybridSurrogate.attach_kernel`; built there first where
    missing and ``build_missing``), and the platform's calm-water macro table. Returns what
    happened to the kernel (``loaded``, ``built in N s``, ``missing`` or ``failed: reason``);
    never raises."""
    try:
        _seed_calm_table(model.vehicle.name, cache_dir)
        path = kernel_path(model, cache_dir)
        what = "loaded"
        if not path.exists():
            if not build_missing:
                return "missing"
            t0 = time.perf_counter()
            log.info("building the %s step kernel under %s", model.vehicle.name, cache_dir)
            build(model, path)
            what = f"built in {time.perf_counter() - t0:.0f} s"
        kernel = StepKernel(path, model.feat_mean.dtype, forcing_dim(model), model.residual_enabled)
        model.attach_kernel(kernel)
        return what
    except Exception as exc:  # eager steps remain; the caller reports it
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        log.warning("%s step kernel unavailable (%s); eager steps", model.vehicle.name, reason)
        return f"failed: {reason}"
