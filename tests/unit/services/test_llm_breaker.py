"""The LLM circuit breaker: opens after N failures, lets one trial through after the
cooldown, closes on its success and reopens on its failure."""

from __future__ import annotations

from services.llm.breaker import CircuitBreaker


def test_breaker_opens_half_opens_and_closes() -> None:
    now = [0.0]
    b = CircuitBreaker(failures=2, cooldown_s=10.0, clock=lambda: now[0])
    b.record(False)
    assert b.allow() and b.status()["state"] == "closed"
    b.record(False)
    assert not b.allow() and b.status() == {"state": "open", "failures": 2, "retry_in_s": 10.0}
    now[0] = 10.5
    assert b.status()["state"] == "half_open"
    assert b.allow() and not b.allow()  # one trial at a time
    b.record(False)  # the trial failed: open again for a full cooldown
    assert not b.allow() and b.status()["retry_in_s"] == 10.0
    now[0] = 21.0
    assert b.allow()
    b.abandon()  # a cancelled trial gives no verdict; the next caller may try
    assert b.allow()
    b.record(True)
    assert b.status() == {"state": "closed", "failures": 0} and b.allow()
