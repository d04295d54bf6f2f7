"""CPU and memory of this process and of the whole machine, from psutil.

psutil is the one source present on every platform of the paper's table (Jetson Orin AGX,
Jetson Xavier, x86): the CPU and memory bars of the paper's Fig. platform_perf(b) come from
here on all three (paper §V, "Platform Computational Performance").
"""

from __future__ import annotations

import psutil

MIB = 2**20


class HostSource:
    """psutil readings: process/system CPU %, process RSS (MiB) and system memory %.

    CPU percentages are averages over the interval since the previous ``read`` (psutil's
    ``interval=None`` mode), so the sampler's priming read returns meaningless zeros.
    Only this process is measured, not child processes.
    """

    name = "psutil"
    quantities = (
        "process_cpu_percent",
        "system_cpu_percent",
        "process_rss_mb",
        "system_mem_percent",
    )

    def __init__(self, pid: int | None = None) -> None:
        self._process = psutil.Process(pid)

    def read(self, now: float) -> dict[str, float]:
        """Current values; ``now`` (monotonic seconds) is unused, psutil keeps its own clock."""
        with self._process.oneshot():
            process_cpu = self._process.cpu_percent(interval=None)
            rss = self._process.memory_info().rss
        return {
            "process_cpu_percent": process_cpu,
            "system_cpu_percent": psutil.cpu_percent(interval=None),
            "process_rss_mb": rss / MIB,
            "system_mem_percent": psutil.virtual_memory().percent,
        }

    def close(self) -> None:
        """Nothing to release."""
