"""Process-wide glibc ``malloc`` settings for the planner's large, short-lived tensors.

A planning pass allocates and frees tensors of 10-100 MB every round (tick commands
``(B, T, A)``, trajectories ``(K, T + 1, B)``, the cost's ``(T, B)`` terms). By default glibc
serves allocations above its mmap threshold with a fresh ``mmap`` and gives them back on free,
so such a tensor is page-faulted in again, 4 KiB at a time. Raised mmap and trim thresholds keep
freed memory in the heap for the next round. Measured on this 2-core CPU (2026-12-18): a loop
allocating and filling a 54 MB tensor, 21.8 ms and 13,300 minor faults per pass by default,
11.6 ms and 8,000 with the thresholds raised (glibc still hands part of it back); the ten
benchmark missions compiled, runs in the order kept / default / kept: plan p50 0.91 / 1.04 /
0.98 s, AUV obstacle_field 3.8 / 4.8 / 4.4 s, every J unchanged. The price is resident memory:
up to :data:`KEEP_BYTES` of freed memory stays with the process. The same knobs are glibc's
``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` environment variables (``mallopt(3)``).
"""

from __future__ import annotations

import ctypes
import logging
import sys

log = logging.getLogger("wmplan")

# mallopt(3) parameter numbers, glibc <malloc.h>
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
KEEP_BYTES = 1 << 30  # 1 GiB: above the largest tensor a benchmark plan allocates


def keep_freed_memory(limit_bytes: int = KEEP_BYTES) -> bool:
    """Let glibc serve allocations below ``limit_bytes`` from the heap and keep up to
    ``limit_bytes`` of freed memory there. Returns whether it applied (False off Linux/glibc,
    logged); call once, at process start, before the first plan."""
    if not sys.platform.startswith("linux"):
        log.info("malloc thresholds left as they are: not Linux (%s)", sys.platform)
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError) as exc:
        log.info("malloc thresholds left as they are: no glibc mallopt (%s)", exc)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    ok = mallopt(M_MMAP_THRESHOLD, limit_bytes) == 1 and mallopt(M_TRIM_THRESHOLD, limit_bytes) == 1
    if not ok:
        log.info("malloc thresholds left as they are: mallopt refused %d bytes", limit_bytes)
    return ok
