"""x86 CPU package and DRAM power from RAPL energy counters under ``/sys/class/powercap``.

The paper's x86 platform (Husky A300, RTX 4060 Ti) measures power with "nvidia-smi + RAPL"
(paper Table I, "Power Monitor"; §V, "Platform Computational Performance"): this module is
the RAPL half. Each ``intel-rapl:N`` zone named ``package-N`` and each sub-zone named
``dram`` holds ``energy_uj``, a microjoule counter that wraps at ``max_energy_range_uj``.
Since Linux 5.10 ``energy_uj`` is readable by root only on most distributions; unreadable
zones are skipped and reported, never guessed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

POWERCAP_ROOT = Path("/sys/class/powercap")
#: Zone names summed into the power column: CPU package(s) and DRAM, as in the paper.
_MEASURED = ("package-", "dram")


@dataclass(frozen=True)
class RaplZone:
    """One readable RAPL zone: its name, counter file and wrap-around range (µJ)."""

    name: str
    energy_path: Path
    max_energy_range_uj: int


def energy_delta_uj(previous: int, current: int, max_energy_range_uj: int) -> int:
    """Energy in µJ between two counter readings, allowing one wrap-around.

    The counter runs from 0 to ``max_energy_range_uj`` inclusive and then restarts at 0, so
    a reading below the previous one means it wrapped once in between.
    """
    return (current - previous) % (max_energy_range_uj + 1)


def _read_int(path: Path) -> int:
    return int(path.read_text().strip())


def discover_zones(root: Path = POWERCAP_ROOT) -> tuple[list[RaplZone], list[str]]:
    """Readable package and DRAM zones under ``root``, and a note for each unreadable one."""
    zones: list[RaplZone] = []
    notes: list[str] = []
    for zone_dir in sorted(root.glob("intel-rapl:*")):
        try:
            name = (zone_dir / "name").read_text().strip()
        except OSError:
            continue
        if not name.startswith(_MEASURED):
            continue
        energy_path = zone_dir / "energy_uj"
        try:
            _read_int(energy_path)
            max_range = _read_int(zone_dir / "max_energy_range_uj")
        except (OSError, ValueError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) else "not an integer"
            notes.append(f"rapl: {zone_dir.name} ({name}) unreadable: {reason}")
            continue
        zones.append(RaplZone(name, energy_path, max_range))
    return zones, notes


class RaplSource:
    """Mean package + DRAM power (W) over the interval since the previous ``read``.

    The first read only sets the baseline. A zone that fails to read drops the power of that
    interval (a partial sum would understate it) and is re-baselined at its next good read.
    """

    quantities = ("power_w",)

    def __init__(self, zones: list[RaplZone]) -> None:
        assert zones, "RaplSource needs at least one readable zone"
        self._zones = zones
        self._last: dict[str, tuple[int, float] | None] = {z.name: None for z in zones}
        self.name = "rapl[" + "+".join(z.name for z in zones) + "]"

    def read(self, now: float) -> dict[str, float]:
        """``{"power_w": W}`` averaged since the previous read at monotonic time ``now`` (s)."""
        total_uj = 0
        elapsed: float | None = None
        complete = True
        for zone in self._zones:
            try:
                energy = _read_int(zone.energy_path)
            except (OSError, ValueError):
                self._last[zone.name] = None
                complete = False
                continue
            last = self._last[zone.name]
            self._last[zone.name] = (energy, now)
            if last is None:
                complete = False
                continue
            total_uj += energy_delta_uj(last[0], energy, zone.max_energy_range_uj)
            elapsed = now - last[1]
        if not complete or elapsed is None or elapsed <= 0:
            return {}
        return {"power_w": total_uj / 1e6 / elapsed}

    def close(self) -> None:
        """Nothing to release."""


def open_rapl(root: Path = POWERCAP_ROOT) -> tuple[RaplSource | None, list[str]]:
    """A ``RaplSource`` over the readable zones under ``root`` (or ``None``), and notes."""
    zones, notes = discover_zones(root)
    for note in notes:
        log.info(note)
    return (RaplSource(zones) if zones else None), notes
