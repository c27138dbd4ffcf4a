"""Token buckets: a per-key (or per-client-address) request rate with a burst allowance."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict


class TokenBuckets:
    """``rate`` requests per second sustained, ``burst`` at once, per identity.

    ``take(identity)`` returns 0.0 when the request may go ahead, else the seconds until it
    could (the ``Retry-After``). At most ``max_identities`` buckets are kept (least recently
    used dropped first), so a flood of distinct identities cannot grow memory without bound.
    """

    def __init__(self, rate: float, burst: float, max_identities: int = 10_000) -> None:
        if rate <= 0 or burst < 1:
            raise ValueError("rate must be > 0 and burst >= 1")
        self.rate, self.burst, self.max_identities = rate, burst, max_identities
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()
        self._lock = threading.Lock()

    def take(self, identity: str, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        with self._lock:
            tokens, last = self._buckets.pop(identity, (self.burst, now))
            tokens = min(self.burst, tokens + (now - last) * self.rate)
            wait = 0.0
            if tokens >= 1.0:
                tokens -= 1.0
            else:
                wait = (1.0 - tokens) / self.rate
            self._buckets[identity] = (tokens, now)
            while len(self._buckets) > self.max_identities:
                self._buckets.popitem(last=False)
            return wait

    def exhausted(self, identity: str, now: float | None = None) -> bool:
        """Would :meth:`take` refuse ``identity`` now? (Consumes nothing.)"""
        now = time.monotonic() if now is None else now
        with self._lock:
            if identity not in self._buckets:
                return False
            tokens, last = self._buckets[identity]
            return tokens + (now - last) * self.rate < 1.0
