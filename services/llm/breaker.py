"""A circuit breaker for the LLM: after repeated failures, stop asking for a while.

While the LLM is down every plan would otherwise wait out its full deadline before falling
back to the geometric skeletons. Closed (ask) -> ``failures`` failures in a row -> open (skip)
for ``cooldown_s`` -> half-open: one call is let through; its success closes the breaker, its
failure opens it again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class CircuitBreaker:
    def __init__(
        self,
        failures: int = 3,
        cooldown_s: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if failures < 1 or cooldown_s <= 0:
            raise ValueError("failures must be >= 1 and cooldown_s > 0")
        self.threshold, self.cooldown_s, self.clock = failures, cooldown_s, clock
        self._failures = 0
        self._open_until: float | None = None
        self._trial = False  # a half-open trial call is in flight
        self._lock = threading.Lock()

    def allow(self) -> bool:
        """May a call go out now? (Half-open: the first caller gets the one trial.)"""
        with self._lock:
            if self._open_until is None:
                return True
            if self.clock() < self._open_until or self._trial:
                return False
            self._trial = True
            return True

    def record(self, ok: bool) -> None:
        with self._lock:
            self._trial = False
            if ok:
                self._failures, self._open_until = 0, None
                return
            self._failures += 1
            if self._failures >= self.threshold:
                self._open_until = self.clock() + self.cooldown_s

    def abandon(self) -> None:
        """The caller gave up on its call before any verdict (e.g. a cancelled plan)."""
        with self._lock:
            self._trial = False

    def status(self) -> dict:
        """``state`` (closed, open, half_open), consecutive ``failures``, and for an open
        breaker ``retry_in_s``."""
        with self._lock:
            if self._open_until is None:
                return {"state": "closed", "failures": self._failures}
            left = self._open_until - self.clock()
            if left > 0:
                return {"state": "open", "failures": self._failures, "retry_in_s": round(left, 1)}
            return {"state": "half_open", "failures": self._failures}
