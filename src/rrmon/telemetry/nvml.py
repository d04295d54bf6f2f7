"""NVIDIA GPU utilisation, memory and board power from NVML (``pynvml``, nvidia-ml-py).

NVML is what ``nvidia-smi`` reads: the GPU half of the paper's x86 "nvidia-smi + RAPL"
power monitor (paper Table I; §V, "Platform Computational Performance"). With several GPUs,
utilisation is the mean over devices and memory and power are summed.
"""

from __future__ import annotations

import pynvml

MIB = 2**20


class NvmlSource:
    """GPU load (%), used device memory (MiB) and board power (W) over all NVML devices."""

    name = "nvml"

    def __init__(self, handles: list[object], power: bool) -> None:
        self._handles = handles
        self._power = power
        self.quantities: tuple[str, ...] = ("gpu_util_percent", "gpu_mem_mb") + (
            ("power_w",) if power else ()
        )

    def read(self, now: float) -> dict[str, float]:
        """Instantaneous readings; a device error leaves this sample's cells empty."""
        try:
            util = [pynvml.nvmlDeviceGetUtilizationRates(h).gpu for h in self._handles]
            mem = [pynvml.nvmlDeviceGetMemoryInfo(h).used for h in self._handles]
            values = {"gpu_util_percent": sum(util) / len(util), "gpu_mem_mb": sum(mem) / MIB}
            if self._power:
                mw = [pynvml.nvmlDeviceGetPowerUsage(h) for h in self._handles]
                values["power_w"] = sum(mw) / 1000
        except pynvml.NVMLError:
            return {}
        return values

    def close(self) -> None:
        """Release NVML."""
        pynvml.nvmlShutdown()


def open_nvml() -> NvmlSource | None:
    """An ``NvmlSource`` over every NVIDIA GPU, or ``None`` without a driver or a GPU."""
    try:
        pynvml.nvmlInit()
    except pynvml.NVMLError:
        return None
    try:
        count = pynvml.nvmlDeviceGetCount()
        handles = [pynvml.nvmlDeviceGetHandleByIndex(i) for i in range(count)]
    except pynvml.NVMLError:
        handles = []
    if not handles:
        pynvml.nvmlShutdown()
        return None
    try:
        for h in handles:
            pynvml.nvmlDeviceGetPowerUsage(h)
        power = True
    except pynvml.NVMLError:
        power = False
    return NvmlSource(handles, power)
