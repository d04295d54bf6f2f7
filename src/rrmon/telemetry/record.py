"""The telemetry CSV record: one row per sample, an empty cell where a quantity has no source.

Columns follow the quantities the paper compares across platforms (paper §V, "Platform
Computational Performance", Fig. platform_perf): CPU and GPU utilisation, memory and total
power over time. Units are in the column names: seconds, percent, MiB (``_mb``) and watts.
"""

from __future__ import annotations

import csv
from dataclasses import astuple, dataclass, fields
from pathlib import Path

from rrmon.errors import InputError

COLUMNS = (
    "time_s",
    "stage",
    "process_cpu_percent",
    "system_cpu_percent",
    "process_rss_mb",
    "system_mem_percent",
    "gpu_util_percent",
    "gpu_mem_mb",
    "power_w",
    "power_source",
)
#: The measured quantities a source may provide, in column order.
QUANTITIES = COLUMNS[2:9]


@dataclass(frozen=True)
class Sample:
    """One telemetry sample; ``None`` means "no source for this quantity here".

    ``time_s`` counts seconds since the sampler started; CPU percentages follow psutil
    (process: 100 = one core busy, may exceed 100 on several cores; system: 0-100 over all
    cores); ``process_rss_mb`` and ``gpu_mem_mb`` are MiB; ``power_w`` is watts averaged over
    the interval since the previous sample, summed over ``power_source`` (``+``-joined).
    """

    time_s: float
    stage: str = ""
    process_cpu_percent: float | None = None
    system_cpu_percent: float | None = None
    process_rss_mb: float | None = None
    system_mem_percent: float | None = None
    gpu_util_percent: float | None = None
    gpu_mem_mb: float | None = None
    power_w: float | None = None
    power_source: str = ""


assert tuple(f.name for f in fields(Sample)) == COLUMNS


def _cell(value: float | str | None, column: str) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    return f"{value:.3f}" if column == "time_s" else f"{value:.6g}"


def format_row(sample: Sample) -> list[str]:
    """The CSV cells of ``sample``, in ``COLUMNS`` order (empty where ``None``)."""
    return [_cell(v, c) for v, c in zip(astuple(sample), COLUMNS, strict=True)]


def _number(text: str, column: str, path: Path, line: int) -> float | None:
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        raise InputError(
            f"{path}, line {line}: column {column} holds {text!r}, not a number"
        ) from None


def read_samples(path: Path) -> list[Sample]:
    """Read a telemetry CSV written by ``TelemetrySampler``; empty cells become ``None``."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise InputError(
                    f"{path} is not an rrmon telemetry CSV (missing columns: {', '.join(missing)})"
                )
            samples = []
            for line, row in enumerate(reader, start=2):
                nums = {c: _number(row[c] or "", c, path, line) for c in QUANTITIES}
                time_s = _number(row["time_s"] or "", "time_s", path, line)
                if time_s is None:
                    raise InputError(f"{path}, line {line}: time_s is empty")
                samples.append(
                    Sample(
                        time_s=time_s,
                        stage=row["stage"] or "",
                        power_source=row["power_source"] or "",
                        **nums,
                    )
                )
    except OSError as exc:
        raise InputError(f"cannot read telemetry file {path}: {exc.strerror}") from None
    except (UnicodeDecodeError, csv.Error):  # a video or other binary file given by mistake
        raise InputError(f"{path} is not an rrmon telemetry CSV (not CSV text)") from None
    return samples
