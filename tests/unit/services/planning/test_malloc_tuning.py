"""The planner's malloc settings: freed round-sized tensors are reused instead of being
page-faulted in again (counted in minor page faults, in a fresh interpreter each)."""

import subprocess
import sys

import pytest

PROBE = """
import resource, sys, torch
from services.planning.malloc_tuning import keep_freed_memory
applied = keep_freed_memory() if sys.argv[1] == "keep" else False
def one_round():
    y = torch.empty(13_600_000)  # 54 MB: an AUV phase-2 round's tick commands (B, T, A)
    y.fill_(1.0)
one_round()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    one_round()
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> tuple[bool, int]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True
    ).stdout.split()
    return out[0] == "True", int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_freed_round_sized_tensors_are_reused() -> None:
    """By default glibc maps every such tensor afresh (13,282 faults per round here, all its
    pages); with the thresholds raised 8,000-10,600 (it still returns part of the heap)."""
    applied, kept = _faults("keep")
    _, fresh = _faults("default")
    assert applied
    assert fresh > 10 * 10_000  # ten rounds of 13,300 pages of 4 KiB
    assert kept < 0.9 * fresh
