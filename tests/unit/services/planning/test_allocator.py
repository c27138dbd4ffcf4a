"""The planner's malloc settings: a freed large tensor's memory is reused, not page-faulted in
again (counted in minor page faults, in a fresh interpreter each)."""

import subprocess
import sys

import pytest

PROBE = """
import resource, sys, torch
from services.planning.allocator import keep_freed_memory
applied = keep_freed_memory() if sys.argv[1] == "keep" else False
x = torch.ones(4_000_000)  # 16 MB: above glibc's default (first) mmap threshold
del x
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
y = torch.ones(4_000_000)
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> tuple[bool, int]:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True,
                         check=True).stdout.split()  # fmt: skip
    return out[0] == "True", int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_freed_tensor_memory_is_reused() -> None:
    applied, kept = _faults("keep")
    _, fresh = _faults("default")
    assert applied
    assert fresh > 2_000  # 16 MB / 4 KiB pages: every page faulted in again
    assert kept < 200  # the freed tensor's pages, still mapped
