"""RAPL energy counters on a fake powercap tree: power, wrap-around, unreadable files."""

from __future__ import annotations

from pathlib import Path

import pytest

from rrmon.telemetry.rapl import energy_delta_uj, open_rapl

MAX_UJ = 262_143_328_850


def _zone(root: Path, zone: str, name: str, energy_uj: int, max_uj: int = MAX_UJ) -> Path:
    d = root / zone
    d.mkdir(parents=True)
    (d / "name").write_text(f"{name}\n")
    (d / "energy_uj").write_text(f"{energy_uj}\n")
    (d / "max_energy_range_uj").write_text(f"{max_uj}\n")
    return d / "energy_uj"


def test_energy_delta_wraps_once() -> None:
    assert energy_delta_uj(100, 400, 1000) == 300
    assert energy_delta_uj(900, 99, 1000) == 200  # 900 -> 1000, 0 -> 99


def test_package_plus_dram_power_with_wrap_around(tmp_path: Path) -> None:
    pkg = _zone(tmp_path, "intel-rapl:0", "package-0", MAX_UJ - 5_000_000)
    dram = _zone(tmp_path, "intel-rapl:0:2", "dram", 1_000_000)
    _zone(tmp_path, "intel-rapl:0:0", "core", 7)  # inside the package: not added again
    _zone(tmp_path, "intel-rapl:1", "psys", 7)  # platform domain: would double-count
    source, notes = open_rapl(tmp_path)
    assert source is not None and notes == []
    assert source.name == "rapl[package-0+dram]"
    assert source.read(10.0) == {}  # baseline only
    pkg.write_text(f"{15_000_000 - 1}\n")  # wrapped: 5 J to the top, 15 J after
    dram.write_text(f"{3_000_000}\n")  # 2 J
    assert source.read(10.5)["power_w"] == pytest.approx((20 + 2) / 0.5)


def test_unreadable_zone_is_skipped_and_noted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _zone(tmp_path, "intel-rapl:0", "package-0", 0)
    locked = _zone(tmp_path, "intel-rapl:0:2", "dram", 0)
    real_read_text = Path.read_text

    def read_text(self: Path, *args: object, **kwargs: object) -> str:
        if self == locked:
            raise PermissionError(13, "Permission denied", str(self))
        return real_read_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    source, notes = open_rapl(tmp_path)
    assert source is not None and source.name == "rapl[package-0]"
    assert notes == ["rapl: intel-rapl:0:2 (dram) unreadable: Permission denied"]


def test_all_zones_unreadable_means_no_source(tmp_path: Path) -> None:
    energy = _zone(tmp_path, "intel-rapl:0", "package-0", 0)
    energy.write_text("not a number\n")
    source, notes = open_rapl(tmp_path)
    assert source is None
    assert notes == ["rapl: intel-rapl:0 (package-0) unreadable: not an integer"]


def test_no_powercap_tree(tmp_path: Path) -> None:
    assert open_rapl(tmp_path / "absent") == (None, [])


def test_zone_failing_mid_run_drops_that_interval(tmp_path: Path) -> None:
    pkg = _zone(tmp_path, "intel-rapl:0", "package-0", 0)
    dram = _zone(tmp_path, "intel-rapl:0:2", "dram", 0)
    source, _ = open_rapl(tmp_path)
    assert source is not None
    source.read(0.0)
    pkg.write_text("1000000\n")
    dram.write_text("garbage\n")
    assert source.read(1.0) == {}  # a partial sum would understate the power
    dram.write_text("500000\n")
    pkg.write_text("2000000\n")
    assert source.read(2.0) == {}  # dram re-baselines
    pkg.write_text("3000000\n")
    dram.write_text("1500000\n")
    assert source.read(3.0)["power_w"] == pytest.approx(2.0)
