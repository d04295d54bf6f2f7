"""jtop and NVML sources with fake back ends; source selection on this machine."""

from __future__ import annotations

from types import SimpleNamespace

import pynvml
import pytest

from rrmon.telemetry import nvml
from rrmon.telemetry.jetson_stats import JtopSource, values_from_jtop_stats
from rrmon.telemetry.sources import open_sources


def test_jtop_stats_power_tot_in_mw() -> None:
    stats = {"GPU": 35.0, "Power TOT": 21450, "CPU1": 70, "RAM": 0.41}
    assert values_from_jtop_stats(stats) == {"gpu_util_percent": 35.0, "power_w": 21.45}
    assert values_from_jtop_stats({"GPU": "OFF"}) == {}


def test_jtop_source_reads_client_until_not_ok() -> None:
    client = SimpleNamespace(ok=lambda: True, stats={"GPU": 12, "Power TOT": 9000}, close=None)
    assert JtopSource(client).read(0.0) == {"gpu_util_percent": 12, "power_w": 9.0}
    client.ok = lambda: False
    assert JtopSource(client).read(0.0) == {}


def test_nvml_source_units(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(
        pynvml, "nvmlDeviceGetUtilizationRates", lambda h: SimpleNamespace(gpu=h * 20)
    )
    monkeypatch.setattr(
        pynvml, "nvmlDeviceGetMemoryInfo", lambda h: SimpleNamespace(used=h * 2**30)
    )
    monkeypatch.setattr(pynvml, "nvmlDeviceGetPowerUsage", lambda h: 65_000)
    source = nvml.NvmlSource([1, 2], power=True)
    assert source.read(0.0) == {"gpu_util_percent": 30, "gpu_mem_mb": 3072, "power_w": 130}
    assert "power_w" not in nvml.NvmlSource([1], power=False).quantities


def test_nvml_error_leaves_sample_empty(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(h: object) -> None:
        raise pynvml.NVMLError(pynvml.NVML_ERROR_GPU_IS_LOST)

    monkeypatch.setattr(pynvml, "nvmlDeviceGetUtilizationRates", fail)
    assert nvml.NvmlSource([1], power=True).read(0.0) == {}


def test_open_sources_always_has_psutil() -> None:
    sources, notes = open_sources(0.5)
    try:
        assert sources[0].name == "psutil"
        assert all(isinstance(n, str) for n in notes)
        names = [s.name for s in sources]
        assert not ({"nvml"} & set(names) and any(n.startswith(("jtop", "tegra")) for n in names))
    finally:
        for s in sources:
            s.close()
