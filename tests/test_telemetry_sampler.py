"""The background sampler: on this machine, and with fake sources of known values."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import pytest

from rrmon.errors import UsageError
from rrmon.telemetry import COLUMNS, NOT_AVAILABLE, TelemetrySampler, read_samples
from rrmon.telemetry.host import HostSource
from rrmon.telemetry.sampler import FINAL_GAP_S

# Stage times and energy cover the samples' intervals: up to FINAL_GAP_S short of the wall
# time (the last interval is not sampled again), plus each stage rounded to 1 ms.
COVERED_S = FINAL_GAP_S + 0.005


def _busy(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sum(range(1000))


def test_sampler_on_this_machine(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    stage = {"now": "decode"}
    with TelemetrySampler(path, interval_s=0.2, stage=lambda: stage["now"]) as tel:
        _busy(0.5)
        stage["now"] = "pose"
        _busy(0.5)
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    # one row per interval plus the final one; a loaded machine may delay a sample
    assert 3 <= len(rows) <= tel.summary()["wall_s"] / 0.2 + 2
    for row in rows:
        for column in ("process_cpu_percent", "system_cpu_percent", "process_rss_mb"):
            assert float(row[column]) >= 0
        assert 0 < float(row["system_mem_percent"]) <= 100
    summary = tel.summary()
    json.dumps(summary)
    used = summary["sources"]
    assert used["cpu"] == "psutil" and used["memory"] == "psutil"
    assert summary["cpu"]["process_mean_percent"] > 10  # this thread was busy throughout
    assert summary["peak_rss_mb"] > 10
    assert set(summary["stages_s"]) == {"decode", "pose"}
    assert sum(summary["stages_s"].values()) == pytest.approx(summary["wall_s"], abs=COVERED_S)
    assert 1.0 <= summary["wall_s"] < 60.0  # seconds, not ms; a loaded machine adds some
    assert summary["samples"] == len(rows)
    # GPU and power only where this machine has a source; never invented.
    if used["gpu"] == NOT_AVAILABLE:
        assert summary["gpu"] == NOT_AVAILABLE
        assert all(r["gpu_util_percent"] == r["gpu_mem_mb"] == "" for r in rows)
    if used["power"] == NOT_AVAILABLE:
        assert summary["power"] == NOT_AVAILABLE
        assert all(r["power_w"] == r["power_source"] == "" for r in rows)
    assert not (tmp_path / ".t.csv.partial").exists()


class _FakePower:
    quantities = ("power_w",)

    def __init__(self, name: str, watts: float) -> None:
        self.name, self.watts, self.closed = name, watts, False

    def read(self, now: float) -> dict[str, float]:
        return {"power_w": self.watts}

    def close(self) -> None:
        self.closed = True


class _FakeGpu:
    name = "fakegpu"
    quantities = ("gpu_util_percent", "gpu_mem_mb")

    def read(self, now: float) -> dict[str, float]:
        return {"gpu_util_percent": 40.0, "gpu_mem_mb": 512.0}

    def close(self) -> None:
        pass


class _Broken:
    name = "broken"
    quantities = ("gpu_util_percent",)

    def __init__(self) -> None:
        self.calls = 0

    def read(self, now: float) -> dict[str, float]:
        self.calls += 1
        if self.calls > 1:
            raise RuntimeError("device vanished")
        return {}

    def close(self) -> None:
        pass


def test_sources_combine_and_power_integrates(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "t.csv"
    rapl, nvml = _FakePower("rapl[package-0]", 30.0), _FakePower("nvml", 12.5)
    broken = _Broken()
    sources = [HostSource(), _FakeGpu(), rapl, nvml, broken]
    with TelemetrySampler(path, 0.1, sources=sources) as tel:
        time.sleep(0.25)
        assert (tmp_path / "sub" / ".t.csv.partial").exists() and not path.exists()
        time.sleep(0.3)
    samples = read_samples(path)
    assert all(s.power_w == pytest.approx(42.5) for s in samples)
    assert {s.power_source for s in samples} == {"rapl[package-0]+nvml"}
    assert all(s.gpu_util_percent == 40 and s.gpu_mem_mb == 512 for s in samples)
    summary = tel.summary()
    assert summary["power"]["mean_w"] == pytest.approx(42.5)
    assert summary["power"]["energy_j"] == pytest.approx(
        42.5 * summary["wall_s"], abs=42.5 * COVERED_S
    )
    assert summary["gpu"] == {"mean_percent": 40, "peak_percent": 40, "peak_mem_mb": 512}
    assert summary["sources"]["power"] == "rapl[package-0]+nvml"
    assert summary["stages_s"] == {"unlabelled": pytest.approx(summary["wall_s"], abs=COVERED_S)}
    assert rapl.closed and nvml.closed


def test_csv_is_complete_when_the_run_raises(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    with pytest.raises(KeyboardInterrupt), TelemetrySampler(path, 0.05, sources=[HostSource()]):
        time.sleep(0.12)
        raise KeyboardInterrupt
    samples = read_samples(path)
    assert samples and all(s.process_rss_mb is not None for s in samples)


def test_short_run_still_has_a_sample(tmp_path: Path) -> None:
    with TelemetrySampler(tmp_path / "t.csv", 5.0, sources=[HostSource()]) as tel:
        pass
    assert tel.summary()["samples"] == 1


@pytest.mark.parametrize("interval", [0.0, -1.0])
def test_interval_must_be_positive(tmp_path: Path, interval: float) -> None:
    with pytest.raises(UsageError):
        TelemetrySampler(tmp_path / "t.csv", interval)


def test_unwritable_path_is_a_usage_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(UsageError), TelemetrySampler(blocker / "t.csv", sources=[]):
        pass
