"""``suite_scripted_s``: C1, C3, C4, C5, C2 and the PID on every condition of ``envelope-v0``.

The wall time of :func:`experiments.evaluate.time_suite_scripted` (64 conditions x 6 controllers,
10 s episodes, compiled batch rollouts on two threads, kernels compiled beforehand), with the process
CPU time beside it (both threads; the steadier figure when other work shares the cores) and the
wall time of C1 and the PID alone (``suite_c1_pid_s``). The tiny budget times the first 2 conditions.
"""

from __future__ import annotations

from typing import Any

from experiments.bench.common import FULL, Budget


def bench_suite(budget: Budget = FULL) -> dict[str, Any]:
    from agents.suite_evaluation import time_suite_scripted

    limit = budget.suite_conditions
    full = time_suite_scripted(limit=limit)
    pair = time_suite_scripted(controllers=("C1", "PID"), limit=limit)
    return {"suite_scripted_s": full["suite_scripted_s"],
            "suite_scripted_cpu_s": full["suite_scripted_cpu_s"],
            "suite_c1_pid_s": pair["suite_scripted_s"], "suite_c1_pid_cpu_s": pair["suite_scripted_cpu_s"],
            "suite_scripted_detail": {k: full[k] for k in ("suite", "controllers", "conditions", "workers",
                                                             "load_average")}}

