"""Which telemetry sources this machine has, chosen as the paper's platform table does.

Paper Table I, "Power Monitor": tegrastats ``VDD_IN`` on the Jetson Orin AGX, jtop ``Power
TOT`` on the Jetson Xavier, nvidia-smi (NVML) + RAPL on the x86 + RTX 4060 Ti. psutil gives
CPU and memory everywhere. On a Jetson, jtop is used when it runs, else tegrastats, and NVML
is not opened (its power would double-count the board total). Every other source is used
only where present; a quantity with no source stays empty.
"""

from __future__ import annotations

from typing import Protocol

from rrmon.telemetry.host import HostSource
from rrmon.telemetry.jetson_stats import open_jtop
from rrmon.telemetry.nvml import open_nvml
from rrmon.telemetry.rapl import open_rapl
from rrmon.telemetry.tegrastats import open_tegrastats


class Source(Protocol):
    """A telemetry source: ``read`` returns the quantities (``record.QUANTITIES``) it has now.

    ``read(now)`` takes the sampler's monotonic clock in seconds so that rate sources (RAPL)
    average over exactly the sampling interval; it returns only the keys it could measure.
    Several sources' ``power_w`` values are summed (RAPL package + DRAM + NVML board power).
    """

    name: str
    quantities: tuple[str, ...]

    def read(self, now: float) -> dict[str, float]: ...

    def close(self) -> None: ...


def open_sources(interval_s: float) -> tuple[list[Source], list[str]]:
    """Open every source present on this machine; also notes on sources found but unusable."""
    sources: list[Source] = [HostSource()]
    jetson = open_jtop(interval_s) or open_tegrastats(interval_s)
    if jetson is not None:
        sources.append(jetson)
    elif (gpu := open_nvml()) is not None:
        sources.append(gpu)
    rapl, notes = open_rapl()
    if rapl is not None:
        sources.append(rapl)
    return sources, notes
