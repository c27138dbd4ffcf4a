"""``wmplan soak``: the service tried as an attacker, a flaky network and a crashing host
would, on loopback; the figures of ``docs/reliability.md``.

``cluster`` starts real processes (``wmplan serve``, ``wmplan worker``) on a fresh data
directory; ``scale_out`` kills workers mid-plan and counts what finishes; ``attacks``,
``faults`` and ``load`` are the other sections of the report (``report`` writes it).
"""
