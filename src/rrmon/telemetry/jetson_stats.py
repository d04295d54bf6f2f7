"""Jetson telemetry from jtop (jetson-stats), used when it is installed and its service runs.

The paper's Jetson Xavier platform measures power as jtop's ``Power TOT`` (paper Table I,
"Power Monitor"; §V, "Platform Computational Performance"). jtop's ``stats`` dictionary
gives ``GPU`` (iGPU load, %) and ``Power TOT`` (total board power, mW).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

log = logging.getLogger(__name__)


def values_from_jtop_stats(stats: Mapping[str, Any]) -> dict[str, float]:
    """iGPU load (%) and total power (W) from a jtop ``stats`` dict; missing keys are skipped."""
    values: dict[str, float] = {}
    gpu = stats.get("GPU")
    if isinstance(gpu, int | float):
        values["gpu_util_percent"] = float(gpu)
    power_mw = stats.get("Power TOT")
    if isinstance(power_mw, int | float):
        values["power_w"] = power_mw / 1000
    return values


class JtopSource:
    """Reads a started ``jtop.jtop`` client; Jetson memory is unified, so no ``gpu_mem_mb``."""

    name = "jtop[Power TOT]"
    quantities = ("gpu_util_percent", "power_w")

    def __init__(self, client: Any) -> None:
        self._client = client

    def read(self, now: float) -> dict[str, float]:
        """The client's latest values; ``now`` is unused, the jtop service keeps its own rate."""
        if not self._client.ok():
            return {}
        return values_from_jtop_stats(self._client.stats)

    def close(self) -> None:
        """Disconnect from the jtop service."""
        self._client.close()


def open_jtop(interval_s: float) -> JtopSource | None:
    """A connected ``JtopSource`` if jetson-stats is importable and its service answers."""
    try:
        from jtop import jtop
    except ImportError:
        return None
    client = jtop(interval=interval_s)
    try:
        client.start()
    # jtop raises its own JtopException (service down, no permission) and others on old boards.
    except Exception as exc:
        log.info("jtop is installed but could not start: %s", exc)
        return None
    return JtopSource(client)
