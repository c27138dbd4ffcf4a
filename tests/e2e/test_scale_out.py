"""Scale-out on one PostgreSQL: one API, two ``wmplan worker`` processes, workers SIGKILLed
mid-plan and restarted; every plan finishes exactly once (``app.soak.scale_out``; the full
figures come from ``wmplan soak``)."""

from __future__ import annotations

from pathlib import Path

from app.soak.scale_out import scale_out


def test_killed_workers_lose_no_plan_and_run_none_twice(tmp_path: Path) -> None:
    out = scale_out(tmp_path, missions=8, kills=2, workers=2, seed=3, measure_throughput=False)
    k = out["killed"]
    print(f"scale-out: {k}")
    assert k["kills"] == 2 and k["plans_hit"] >= 1
    assert k["succeeded"] == 8 and k["lost"] == 0 and k["failed"] == 0
    assert k["attempts_not_kills_plus_one"] == {}
