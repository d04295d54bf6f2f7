"""Summary figures from samples with known answers; the CSV record round trip."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rrmon.errors import InputError
from rrmon.telemetry import NOT_AVAILABLE, Sample, read_samples, summarize
from rrmon.telemetry.record import COLUMNS, format_row


def test_energy_stages_and_peaks() -> None:
    samples = [
        Sample(0.5, "decode", 50, 20, 100, 30, 10, 200, 20.0, "x"),
        Sample(1.0, "pose", 150, 60, 120, 31, 30, 300, 40.0, "x"),
        Sample(2.0, "pose", 100, 40, 110, 32, 20, 250, 10.0, "x"),
    ]
    s = summarize(samples)
    assert s["wall_s"] == 2.0 and s["samples"] == 3
    assert s["cpu"] == {
        "process_mean_percent": 100,
        "process_peak_percent": 150,
        "system_mean_percent": 40,
        "system_peak_percent": 60,
    }
    assert s["peak_rss_mb"] == 120
    assert s["system_mem"] == {"mean_percent": 31, "peak_percent": 32}
    assert s["gpu"] == {"mean_percent": 20, "peak_percent": 30, "peak_mem_mb": 300}
    # 20 W for 0.5 s + 40 W for 0.5 s + 10 W for 1 s
    assert s["power"]["energy_j"] == pytest.approx(40)
    assert s["power"]["mean_w"] == pytest.approx(20)
    assert s["power"]["peak_w"] == 40 and s["power"]["source"] == "x"
    assert s["stages_s"] == {"decode": 0.5, "pose": 1.5}
    assert s["sources"] == {"power": "x"}


def test_missing_quantities_say_not_available() -> None:
    s = summarize([Sample(0.5, "", 10, 10, 50, 5), Sample(1.0, "", 12, 11, 51, 5)])
    assert s["gpu"] == NOT_AVAILABLE and s["power"] == NOT_AVAILABLE
    assert s["sources"] == {"power": NOT_AVAILABLE}
    assert summarize([])["cpu"]["system_mean_percent"] == NOT_AVAILABLE


def test_zero_watts_is_a_measurement() -> None:
    s = summarize([Sample(1.0, power_w=0.0, power_source="nvml")])
    assert s["power"]["mean_w"] == 0 and s["power"]["energy_j"] == 0


@given(st.lists(st.tuples(st.floats(0.01, 5), st.floats(0, 500)), min_size=1, max_size=30))
def test_mean_power_lies_within_the_samples(steps: list[tuple[float, float]]) -> None:
    t, samples = 0.0, []
    for dt, watts in steps:
        t += dt
        samples.append(Sample(t, power_w=watts, power_source="p"))
    power = summarize(samples)["power"]
    watts = [w for _, w in steps]
    assert min(watts) - 1e-3 <= power["mean_w"] <= max(watts) + 1e-3
    assert power["energy_j"] == pytest.approx(sum(dt * w for dt, w in steps), abs=1e-2)


def test_record_round_trip(tmp_path: Path) -> None:
    sample = Sample(1.25, "signal", 12.5, 7.0, 88.25, 41.0, None, None, 3.5, "rapl[package-0]")
    path = tmp_path / "t.csv"
    path.write_text(",".join(COLUMNS) + "\n" + ",".join(format_row(sample)) + "\n")
    assert read_samples(path) == [sample]


def test_not_a_telemetry_csv(tmp_path: Path) -> None:
    path = tmp_path / "x.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="missing columns"):
        read_samples(path)
    path.write_text(",".join(COLUMNS) + "\n1.0,pose,lots,,,,,,,\n")
    with pytest.raises(InputError, match="line 2: column process_cpu_percent"):
        read_samples(path)
    with pytest.raises(InputError, match="cannot read"):
        read_samples(tmp_path / "absent.csv")
