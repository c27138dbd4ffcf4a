"""Batched open-loop rollouts of the hybrid model: eager, compiled per step, or one compiled
``scan`` over the component-wise step, and the shared-prefix variant the planner's passes use.

Every path returns the same trajectory (tests hold them to it); only the work differs.
"""

from __future__ import annotations

import types

import torch
from torch import Tensor
from torch._higher_order_ops.scan import scan

import models.dynamics.componentwise as cw

# rollout_shared, compiled: a candidate joins the simulated batch at the start of the segment
# its own commands start in, and segments are at least JOIN_TICKS long: a planner's passes have
# hundreds of distinct first ticks (every step end, every delta), and one compiled scan call per
# tick would cost more than the few extra ticks a candidate is simulated for from its parent's
# state (same commands, same result).
JOIN_TICKS = 32
# Inductor options of the compiled scan. ``max_fusion_size``: inductor fuses at most 64 nodes
# into one kernel by default, which cut the AUV step (~2000 element-wise ops) into 13 loops over
# the batch, each recomputing what it needs; one loop instead (0.158 -> 0.125 ms per step at
# batch 512).
SCAN_OPTIONS = {"cpp_wrapper": True, "max_fusion_size": 4096}


class Rollouts:
    """Rollout methods of ``HybridSurrogate`` (which provides ``vehicle``, ``step``,
    ``step_components`` and ``check_forcing``)."""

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

    def attach_kernel(self, kernel) -> None:
        """Use ``kernel`` (a :class:`models.surrogate.kernels.StepKernel` of this model) for the
        uncompiled rollouts' steps wherever no gradient is asked for."""
        self.__dict__["_kernel"] = kernel

    @property
    def kernel(self):
        """The attached step kernel, or None (eager steps)."""
        return self.__dict__.get("_kernel")

    def rollout_mode(self, compiled: bool) -> str:
        """How uncompiled (``compiled`` False) or compiled rollouts of this model run, as plans
        and reports name it: ``compiled``, ``kernel`` (the step kernel) or ``eager``."""
        return "compiled" if compiled else "kernel" if self.kernel is not None else "eager"

    def plain_step(self, use_residual: bool, *inputs: Tensor):
        """The step an uncompiled rollout of ``inputs`` (x0, actions, forcing) takes: the
        attached kernel when it computes exactly :meth:`step` for them (no gradient, its dtype,
        the forcing it reads), else :meth:`step` itself."""
        k = self.kernel
        x0, _, forcing = inputs
        usable = (
            k is not None
            and k.residual == (use_residual and self.residual_enabled)
            and x0.dtype == k.dtype
            and forcing.shape[-1] >= k.n_forcing
            and not (torch.is_grad_enabled() and any(t.requires_grad for t in inputs))
        )
        if not usable:
            return self.step
        return lambda x, a, f, _use_residual=True: k(x, a, f)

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
            step = self.plain_step(use_residual, x0, actions, forcing)
            x = x0
            out = [x0]
            for t in range(actions.shape[1]):
                x = step(x, actions[:, t], forcing, use_residual)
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
        if compiled:
            step = self.compiled_step()
        else:
            step = self.plain_step(use_residual, x0, actions, forcing)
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


def _select(traj: Tensor, keep: tuple[int, ...] | None, components: bool) -> Tensor:
    """The ``keep`` components of ``traj`` ``(B, T + 1, S)``: ``(B, T + 1, K)``, or the
    component-major view ``(K, T + 1, B)`` with ``components``."""
    traj = traj if keep is None else traj[..., list(keep)]
    return traj.permute(2, 1, 0) if components else traj
