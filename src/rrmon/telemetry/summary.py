"""The telemetry summary for the report: wall time, CPU, GPU, memory, power, energy, stages.

These are the figures the paper reports per platform (paper §V, "Platform Computational
Performance": mean CPU and GPU load, average power, run time). Every figure comes from the
samples; one without any sample says ``"not available"``, never a made-up number.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from statistics import fmean
from typing import Any

from rrmon.telemetry.record import Sample

NOT_AVAILABLE = "not available"
UNLABELLED = "unlabelled"


def _values(samples: Sequence[Sample], column: str) -> list[float]:
    return [v for s in samples if (v := getattr(s, column)) is not None]


def _mean(values: list[float]) -> float | str:
    return round(fmean(values), 3) if values else NOT_AVAILABLE


def _peak(values: list[float]) -> float | str:
    return round(max(values), 3) if values else NOT_AVAILABLE


def _intervals(samples: Sequence[Sample]) -> list[float]:
    """Seconds each sample stands for: since the previous sample (the first: since 0)."""
    times = [s.time_s for s in samples]
    return [t - prev for prev, t in zip([0.0, *times], times, strict=False)]


def _power(samples: Sequence[Sample], intervals: list[float]) -> dict[str, Any] | str:
    """Mean/peak power (W) and energy (J); each power value covers its sample's interval.

    That is exact for RAPL (energy differences over the interval) and a left Riemann sum
    for instantaneous readings (NVML, tegrastats, jtop) at the sampling interval.
    """
    powered = [
        (s.power_w, dt) for s, dt in zip(samples, intervals, strict=True) if s.power_w is not None
    ]
    covered_s = sum(dt for _, dt in powered)
    if not powered or covered_s <= 0:
        return NOT_AVAILABLE
    energy_j = sum(p * dt for p, dt in powered)
    sources = sorted({s.power_source for s in samples if s.power_w is not None})
    return {
        "mean_w": round(energy_j / covered_s, 3),
        "peak_w": round(max(p for p, _ in powered), 3),
        "energy_j": round(energy_j, 3),
        "covered_s": round(covered_s, 3),
        "source": " / ".join(sources),
    }


def summarize(
    samples: Sequence[Sample],
    wall_s: float | None = None,
    sources: Mapping[str, str] | None = None,
    notes: Sequence[str] = (),
) -> dict[str, Any]:
    """A JSON-serialisable summary of ``samples``.

    ``wall_s`` is the sampler's measured wall time (default: the last sample's time);
    ``sources`` names the source of each quantity group (``cpu``, ``memory``, ``gpu``,
    ``power``), by default only ``power`` from the CSV's ``power_source`` column.
    Means are over samples, which are evenly spaced; ``stages_s`` attributes each sample's
    interval to the stage running when it was taken (resolution: one sampling interval).
    """
    intervals = _intervals(samples)
    stages: dict[str, float] = defaultdict(float)
    for s, dt in zip(samples, intervals, strict=True):
        stages[s.stage or UNLABELLED] += dt
    gpu_util = _values(samples, "gpu_util_percent")
    system_mem = _values(samples, "system_mem_percent")
    power = _power(samples, intervals)
    if sources is None:
        sources = {"power": power["source"] if isinstance(power, dict) else NOT_AVAILABLE}
    return {
        "wall_s": round(
            wall_s if wall_s is not None else (samples[-1].time_s if samples else 0), 3
        ),
        "samples": len(samples),
        "cpu": {
            "process_mean_percent": _mean(_values(samples, "process_cpu_percent")),
            "process_peak_percent": _peak(_values(samples, "process_cpu_percent")),
            "system_mean_percent": _mean(_values(samples, "system_cpu_percent")),
            "system_peak_percent": _peak(_values(samples, "system_cpu_percent")),
        },
        "peak_rss_mb": _peak(_values(samples, "process_rss_mb")),
        "system_mem": {"mean_percent": _mean(system_mem), "peak_percent": _peak(system_mem)},
        "gpu": (
            {
                "mean_percent": _mean(gpu_util),
                "peak_percent": _peak(gpu_util),
                "peak_mem_mb": _peak(_values(samples, "gpu_mem_mb")),
            }
            if gpu_util
            else NOT_AVAILABLE
        ),
        "power": power,
        "stages_s": {k: round(v, 3) for k, v in sorted(stages.items())},
        "sources": dict(sources),
        "notes": list(notes),
    }
