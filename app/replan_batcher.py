"""Concurrent replans of one API process, solved together.

A replan is a few batched rollouts whose cost is per-op overhead, not arithmetic: sixteen
vessels' candidates in one rollout cost little more than one vessel's. So the request threads
do not each compute: they queue their problem, and whichever finds no solve running becomes
the leader, takes every queued problem of the same model (up to ``max_batch``), solves them as
one :func:`services.planning.replan.replan_many`, hands each thread its own decision and lets
the next leader go. A lone vessel waits for nothing (no gathering window: a request that finds
the solver idle is solved at once); under load, the requests that arrive during a solve form
the next batch.

Each request hands over how to build its problem (``prepare``), not the problem: the leader
builds every problem of its batch under the compute lock, just before the solve. Building one
rolls out the model too (the current fit of :mod:`services.planning.adaptation`), and a thread
that took the lock for that itself would wait for the running solve first and for its own batch
after (a profile of 16 vessels at 2 Hz found request threads waiting on the lock in the fit as
long as in the batcher).

A problem whose ``prepare`` raises fails alone; a solve that raises is retried one problem at a
time, so a problem that breaks the batch fails alone and the others still get their answers.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from services.planning.replan import ReplanDecision, ReplanProblem, replan_many

Solve = Callable[[Any, list[ReplanProblem], bool], list[ReplanDecision]]


@dataclass
class _Item:
    model: Any
    compiled: bool
    prepare: Callable[[], ReplanProblem]
    done: bool = False
    result: ReplanDecision | None = None
    error: BaseException | None = None


@dataclass
class ReplanBatcher:
    """``submit`` blocks until its problem is solved. ``lock`` is held around every solve (the
    process's compute lock, which the current fit's rollouts share); ``solve`` is the batched
    replan (tests pass a recording one)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    max_batch: int = 32
    solve: Solve = field(
        default=lambda model, problems, compiled: replan_many(model, problems, compiled=compiled)
    )
    batches: list[int] = field(default_factory=list)  # sizes of the last solves (metrics, tests)
    _cv: threading.Condition = field(default_factory=threading.Condition)
    _pending: list[_Item] = field(default_factory=list)
    _busy: bool = False

    def submit(
        self, model: Any, prepare: Callable[[], ReplanProblem], compiled: bool
    ) -> ReplanDecision:
        """The decision for the problem ``prepare()`` builds (in the leader's thread, under the
        lock); raises what ``prepare`` or the solve raised for it."""
        item = _Item(model, compiled, prepare)
        with self._cv:
            self._pending.append(item)
            while not item.done:
                if self._busy:
                    self._cv.wait()
                    continue
                self._busy = True
                batch = self._take()
                self._cv.release()
                try:
                    self._run(batch)
                finally:
                    self._cv.acquire()
                    self._busy = False
                    self._cv.notify_all()
        if item.error is not None:
            raise item.error
        return item.result

    def _take(self) -> list[_Item]:
        """The oldest queued problem and every other queued one it can share a rollout with."""
        first = self._pending[0]
        batch = [
            it for it in self._pending if it.model is first.model and it.compiled == first.compiled
        ][: self.max_batch]
        taken = {id(it) for it in batch}
        self._pending = [it for it in self._pending if id(it) not in taken]
        return batch

    def _run(self, batch: list[_Item]) -> None:
        model, compiled = batch[0].model, batch[0].compiled
        try:
            with self.lock:
                ready = []
                for it in batch:
                    try:
                        ready.append((it, it.prepare()))
                    except Exception as exc:
                        it.error = exc
                self.batches = [*self.batches[-99:], len(ready)]
                try:
                    results = self.solve(model, [p for _, p in ready], compiled) if ready else []
                    for (it, _), r in zip(ready, results, strict=True):
                        it.result = r
                except Exception:
                    for it, p in ready:  # alone, each problem gets its own answer or its error
                        try:
                            it.result = self.solve(model, [p], compiled)[0]
                        except Exception as exc:
                            it.error = exc
        finally:  # even when interrupted: no thread waits for an item nobody will solve
            for it in batch:
                if it.result is None and it.error is None:
                    it.error = RuntimeError("the replan was interrupted")
                it.done = True
