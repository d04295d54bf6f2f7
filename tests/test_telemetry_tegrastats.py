"""tegrastats parsing on Orin, Xavier and Nano lines, and the source that runs the binary."""

from __future__ import annotations

import stat
import time
from pathlib import Path

import pytest

from rrmon.telemetry.tegrastats import open_tegrastats, parse_line

FIXTURES = Path(__file__).parent / "fixtures" / "telemetry"


def _lines(name: str) -> list[str]:
    return (FIXTURES / name).read_text().splitlines()


def test_orin_vdd_in_line() -> None:
    s = parse_line(_lines("tegrastats_orin.txt")[0])
    assert s is not None
    assert (s.ram_used_mb, s.ram_total_mb) == (5812, 62841)
    assert len(s.cpu_percent) == 12 and s.cpu_percent[:3] == (12, 8, 15)
    assert s.cpu_mean_percent == pytest.approx(92 / 12)
    assert s.gpu_percent == 38
    assert s.power_rail == "VDD_IN"
    assert s.power_w == pytest.approx(22.145)
    assert s.rails_mw["VDD_SOC"] == (5311, 5290)
    assert "RAM" not in s.rails_mw and "SWAP" not in s.rails_mw


def test_orin_offline_cores_and_idle_gpu() -> None:
    s = parse_line(_lines("tegrastats_orin.txt")[1])
    assert s is not None
    assert s.cpu_percent.count(None) == 6
    assert s.cpu_mean_percent == pytest.approx((14 + 9 + 10 + 4 + 7 + 3) / 6)
    assert s.gpu_percent == 0
    assert s.power_w == pytest.approx(18.42)


def test_agx_orin_devkit_rails_without_total_leave_power_empty() -> None:
    s = parse_line(_lines("tegrastats_orin.txt")[2])
    assert s is not None
    assert s.power_rail is None and s.power_w is None
    assert s.rails_mw["VDD_GPU_SOC"] == (2392, 2392)
    assert s.rails_mw["VIN_SYS_5V0"] == (2820, 2820)


def test_agx_xavier_line() -> None:
    s = parse_line(_lines("tegrastats_xavier.txt")[0])
    assert s is not None
    assert (s.ram_used_mb, s.ram_total_mb) == (7431, 31927)
    assert s.cpu_mean_percent == pytest.approx(558 / 8)
    assert s.gpu_percent == 35
    assert set(s.rails_mw) == {"GPU", "CPU", "SOC", "CV", "VDDRQ", "SYS5V"}
    assert s.rails_mw["CPU"] == (5346, 5198)
    assert s.power_w is None


def test_xavier_nx_unitless_vdd_in() -> None:
    s = parse_line(_lines("tegrastats_xavier.txt")[1])
    assert s is not None
    assert s.cpu_percent[-2:] == (None, None)
    assert s.gpu_percent == 22
    assert s.power_rail == "VDD_IN" and s.power_w == pytest.approx(6.843)


def test_nano_pom_5v_in() -> None:
    s = parse_line(_lines("tegrastats_nano.txt")[0])
    assert s is not None
    assert s.gpu_percent == 47
    assert s.power_rail == "POM_5V_IN" and s.power_w == pytest.approx(4.978)
    assert "IRAM" not in s.rails_mw


@pytest.mark.parametrize("line", ["", "hello world", "tegrastats: unknown option\n"])
def test_non_tegrastats_lines(line: str) -> None:
    assert parse_line(line) is None


def test_source_runs_binary_and_reports_latest_line(tmp_path: Path) -> None:
    fake = tmp_path / "tegrastats"
    fixture = FIXTURES / "tegrastats_orin.txt"
    fake.write_text(f'#!/bin/sh\nwhile true; do head -n 1 "{fixture}"; sleep 0.05; done\n')
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    source = open_tegrastats(0.1, executable=str(fake))
    assert source is not None
    try:
        deadline = time.monotonic() + 30  # generous: a loaded machine starts the script late
        while not (values := source.read(time.monotonic())) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert values == {"gpu_util_percent": 38, "power_w": pytest.approx(22.145)}
        assert source.name == "tegrastats[VDD_IN]"
        assert source.read(time.monotonic() + 60) == {}  # stale readings are not reused
    finally:
        source.close()


def test_missing_binary_gives_no_source(tmp_path: Path) -> None:
    assert open_tegrastats(0.5, executable=str(tmp_path / "absent")) is None
