"""The replan batcher: concurrent submissions share solves, each thread gets its own answer, a
problem that breaks a batch fails alone, and problems of different models never share one."""

from __future__ import annotations

import threading
import time

import pytest

from app.replan_batcher import ReplanBatcher


class Recorder:
    """A solve that answers each problem with itself doubled, slowly (so submissions pile up),
    and raises for the problem ``bad``."""

    def __init__(self, bad: object = None) -> None:
        self.calls: list[tuple[object, list, bool]] = []
        self.bad = bad

    def __call__(self, model, problems, compiled):
        self.calls.append((model, list(problems), compiled))
        time.sleep(0.05)
        if self.bad in problems:
            raise RuntimeError("broken problem")
        return [2 * p for p in problems]


def _submit_all(b: ReplanBatcher, jobs: list[tuple[object, int]]) -> dict[int, object]:
    out: dict[int, object] = {}

    def go(model, p) -> None:
        try:
            out[p] = b.submit(model, lambda: p, compiled=False)
        except RuntimeError as exc:
            out[p] = exc

    threads = [threading.Thread(target=go, args=j) for j in jobs]
    for t in threads:
        t.start()
        time.sleep(0.002)
    for t in threads:
        t.join(10)
    return out


def test_concurrent_replans_share_solves_and_each_gets_its_own_answer() -> None:
    rec = Recorder()
    b = ReplanBatcher(solve=rec)
    out = _submit_all(b, [("asv", p) for p in range(12)])
    assert out == {p: 2 * p for p in range(12)}
    assert len(rec.calls) < 12 and max(b.batches) > 1  # later arrivals waited for one solve
    assert sorted(p for _, ps, _ in rec.calls for p in ps) == list(range(12))  # each solved once
    assert b.submit("asv", lambda: 7, compiled=False) == 14 and b.batches[-1] == 1  # alone: at once


def test_a_problem_that_breaks_the_batch_fails_alone() -> None:
    rec = Recorder(bad=3)
    out = _submit_all(ReplanBatcher(solve=rec), [("asv", p) for p in range(6)])
    assert isinstance(out.pop(3), RuntimeError)
    assert out == {p: 2 * p for p in range(6) if p != 3}


def test_problems_of_different_models_never_share_a_solve() -> None:
    rec = Recorder()
    out = _submit_all(ReplanBatcher(solve=rec), [("asv" if p % 2 else "auv", p) for p in range(8)])
    assert out == {p: 2 * p for p in range(8)}
    for model, problems, _ in rec.calls:
        assert {p % 2 for p in problems} == {1 if model == "asv" else 0}


def test_a_problem_that_cannot_be_built_fails_alone() -> None:
    rec = Recorder()
    b = ReplanBatcher(solve=rec)
    out: dict[int, object] = {}

    def build(p: int) -> int:
        if p == 2:
            raise ValueError("no state")
        return p

    def go(p: int) -> None:
        try:
            out[p] = b.submit("asv", lambda: build(p), compiled=False)
        except ValueError as exc:
            out[p] = exc

    threads = [threading.Thread(target=go, args=(p,)) for p in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert isinstance(out.pop(2), ValueError)
    assert out == {p: 2 * p for p in range(5) if p != 2}
    assert 2 not in [p for _, ps, _ in rec.calls for p in ps]


def test_problems_are_built_and_solved_under_the_compute_lock() -> None:
    lock = threading.Lock()
    seen = []
    b = ReplanBatcher(lock=lock, solve=lambda m, ps, c: seen.append(lock.locked()) or ps)
    assert b.submit("asv", lambda: seen.append(lock.locked()) or 1, compiled=True) == 1
    assert seen == [True, True]
    with pytest.raises(TypeError):
        ReplanBatcher(solve=lambda m, ps, c: None).submit("asv", lambda: 1, compiled=False)
