"""Jetson telemetry from ``tegrastats``: a parser for its lines and a source that runs it.

The paper's Jetson Orin AGX platform measures power with tegrastats' ``VDD_IN`` rail (paper
Table I, "Power Monitor"; §V, "Platform Computational Performance"). The line format is
NVIDIA's (Jetson Linux Developer Guide, "tegrastats Utility"); the parts used here:

* ``RAM used/totalMB`` - memory in MB;
* ``CPU [x%@f,y%@f,off,...]`` (or ``[x%,y%]@f`` on older releases) - per-core load %;
* ``GR3D_FREQ x%@f`` (Xavier, Nano) or ``GR3D_FREQ x%@[f,f]`` (Orin) - iGPU load %;
* power rails ``NAME cur/avg`` in mW: ``VDD_IN 5123mW/5100mW`` on Orin (JetPack 5+),
  ``VDD_IN 4545/4545`` on Xavier NX and TX2, ``POM_5V_IN 2557/2557`` on Nano (JetPack 4).

Total input power is the ``VDD_IN`` rail, else ``POM_5V_IN``. Boards that print only
partial rails (AGX Xavier: ``GPU CPU SOC CV VDDRQ SYS5V``; AGX Orin developer kits on some
releases: ``VDD_GPU_SOC VDD_CPU_CV VIN_SYS_5V0 ...``) have no total here: the rails are
parsed but power stays empty rather than summing rails that miss the board's losses.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import threading
import time
from dataclasses import dataclass, field

TOTAL_RAILS = ("VDD_IN", "POM_5V_IN")
#: A reading older than this many sampling intervals (plus one second) is stale.
_STALE_INTERVALS = 3

_RAM = re.compile(r"\bRAM (\d+)/(\d+)MB")
_CPU = re.compile(r"\bCPU \[([^\]]*)\]")
_CORE = re.compile(r"(\d+(?:\.\d+)?)%")
_GR3D = re.compile(r"\bGR3D(?:_FREQ)? (\d+(?:\.\d+)?)%")
_RAIL = re.compile(r"(?<![\w@])([A-Z][A-Z0-9_]*) (\d+)(?:mW)?/(\d+)(?:mW)?(?!\w)")


@dataclass(frozen=True)
class TegrastatsSample:
    """One parsed tegrastats line; ``None`` where the line does not report the quantity.

    ``cpu_percent`` has one entry per core, ``None`` for a core reported ``off``;
    ``rails_mw`` maps rail name to (current, average) power in mW.
    """

    ram_used_mb: float | None = None
    ram_total_mb: float | None = None
    cpu_percent: tuple[float | None, ...] = ()
    gpu_percent: float | None = None
    rails_mw: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def cpu_mean_percent(self) -> float | None:
        """Mean load (%) over the cores that are online."""
        online = [c for c in self.cpu_percent if c is not None]
        return sum(online) / len(online) if online else None

    @property
    def power_rail(self) -> str | None:
        """The rail holding total input power (``VDD_IN`` or ``POM_5V_IN``), if printed."""
        return next((r for r in TOTAL_RAILS if r in self.rails_mw), None)

    @property
    def power_w(self) -> float | None:
        """Current total input power in W, from ``power_rail``."""
        rail = self.power_rail
        return self.rails_mw[rail][0] / 1000 if rail else None


def parse_line(line: str) -> TegrastatsSample | None:
    """Parse one tegrastats line (Orin, Xavier or Nano format); ``None`` if it is not one."""
    ram = _RAM.search(line)
    cpu = _CPU.search(line)
    gr3d = _GR3D.search(line)
    rails = {m[1]: (float(m[2]), float(m[3])) for m in _RAIL.finditer(line)}
    if not (ram or cpu or gr3d or rails):
        return None
    cores: tuple[float | None, ...] = ()
    if cpu:
        cores = tuple(
            float(m[1]) if (m := _CORE.match(core.strip())) else None for core in cpu[1].split(",")
        )
    return TegrastatsSample(
        ram_used_mb=float(ram[1]) if ram else None,
        ram_total_mb=float(ram[2]) if ram else None,
        cpu_percent=cores,
        gpu_percent=float(gr3d[1]) if gr3d else None,
        rails_mw=rails,
    )


class TegrastatsSource:
    """Runs ``tegrastats --interval MS`` and reports its latest iGPU load and input power.

    A reader thread keeps the newest parsed line; readings older than three intervals
    (plus 1 s) count as missing, so a dead tegrastats leaves cells empty, not frozen.
    Jetson memory is unified, so ``gpu_mem_mb`` has no source here.
    """

    quantities = ("gpu_util_percent", "power_w")

    def __init__(self, executable: str, interval_s: float) -> None:
        self._interval_s = interval_s
        self._latest: tuple[float, TegrastatsSample] | None = None
        command = [executable, "--interval", str(max(1, round(interval_s * 1000)))]
        # tegrastats writes through stdio: line-buffer it so each line reaches the pipe now.
        stdbuf = shutil.which("stdbuf")
        self._proc = subprocess.Popen(
            [stdbuf, "-oL", *command] if stdbuf else command,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self._reader = threading.Thread(target=self._follow, name="tegrastats", daemon=True)
        self._reader.start()

    @property
    def name(self) -> str:
        """``tegrastats[RAIL]`` once the total-power rail is known, else ``tegrastats``."""
        rail = self._latest[1].power_rail if self._latest else None
        return f"tegrastats[{rail}]" if rail else "tegrastats"

    def _follow(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            parsed = parse_line(line)
            if parsed is not None:
                self._latest = (time.monotonic(), parsed)

    def read(self, now: float) -> dict[str, float]:
        """iGPU load (%) and total input power (W) from the newest line, if fresh at ``now``."""
        latest = self._latest
        if latest is None or now - latest[0] > _STALE_INTERVALS * self._interval_s + 1.0:
            return {}
        sample = latest[1]
        values = {"gpu_util_percent": sample.gpu_percent, "power_w": sample.power_w}
        return {k: v for k, v in values.items() if v is not None}

    def close(self) -> None:
        """Stop tegrastats and its reader thread."""
        self._proc.terminate()
        try:
            self._proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._reader.join(timeout=2)
        if self._proc.stdout is not None:
            self._proc.stdout.close()


def open_tegrastats(interval_s: float, executable: str | None = None) -> TegrastatsSource | None:
    """A running ``TegrastatsSource`` if the ``tegrastats`` binary exists here, else ``None``."""
    # Resolve first: behind stdbuf, a missing binary would not fail Popen.
    candidates = [executable] if executable else ["tegrastats", "/usr/bin/tegrastats"]
    exe = next((found for c in candidates if (found := shutil.which(c))), None)
    if exe is None:
        return None
    try:
        return TegrastatsSource(exe, interval_s)
    except OSError:
        return None
