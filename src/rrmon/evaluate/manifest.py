"""Study manifests: one row per recorded session, as CSV or YAML.

Columns (paper §IV describes the study they come from): ``path`` (video, relative to the
manifest), ``modality``, ``platform`` (a profile name, or the paper's letters A = spot,
B = vision60, C = husky), ``distance_m``, ``pose`` (standing | seated | lying; stand, sit
and lie are accepted), ``environment``, ``subject``, and optionally ``reference_rr_bpm``,
``reference_signal`` (a CSV respiration waveform with a time column, e.g. from a belt) and
``protocol`` (``paper`` = normal 0–30 s, hold 30–50 s, deep 50–70 s), ``holds`` (known
breath-holds, ``30-50;90-110`` in seconds: scored by the apnea table),
``reference_hr_bpm`` (the session's true heart rate, e.g. a pulse oximeter's mean: scored
by the heart-rate table). Every other column is kept in ``Session.extra`` so tables can
group on it.

A YAML manifest is a list of mappings, or a mapping whose ``sessions`` key holds that
list. Bad rows are returned as ``RowProblem`` with their line number; the rest still run.
A row naming the same recording (resolved path), modality and platform as an earlier
row is such a problem too ("duplicate of line N"): counted twice, it would weigh double
in every table. The text is UTF-8 (a byte-order mark is allowed); anything else stops
with the line and byte that are not.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from rrmon.config import PLATFORMS, Modality
from rrmon.errors import InputError
from rrmon.profiles.reading import read_yaml

PLATFORM_LETTERS = {"a": "spot", "b": "vision60", "c": "husky"}
"""Paper Table "Heterogeneous Platform and Sensor Configuration": Platform A/B/C."""

POSES = ("standing", "seated", "lying")
DEFAULT_GROUP_BY = ("modality", "platform")  # manifest columns that define table groups
_POSE_ALIASES = {"stand": "standing", "sit": "seated", "sitting": "seated", "lie": "lying"}


class Session(BaseModel):
    """One manifest row, validated; ``line`` is where it starts in the manifest."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    line: int
    path: Path
    modality: Modality
    platform: str = "generic"
    distance_m: float | None = Field(default=None, gt=0.0, le=1000.0)
    pose: Literal["standing", "seated", "lying"] | None = None
    environment: str = ""
    subject: str = ""
    reference_rr_bpm: float | None = Field(default=None, gt=0.0, le=120.0)
    reference_signal: Path | None = None
    protocol: Literal["paper"] | None = None
    holds: tuple[tuple[float, float], ...] = ()
    reference_hr_bpm: float | None = Field(default=None, gt=0.0, le=300.0)  # > 300: a typo
    extra: dict[str, str] = Field(default_factory=dict)

    @field_validator("holds", mode="before")
    @classmethod
    def _holds(cls, v: Any) -> Any:
        """``30-50`` or ``30-50;90-110``: breath-hold intervals in seconds."""
        if not isinstance(v, str):
            return v
        out = []
        for part in filter(None, (p.strip() for p in v.split(";"))):
            a, sep, b = part.partition("-")
            if not sep:
                raise ValueError(f"holds '{v}': expected START-END[;START-END…] in seconds")
            lo, hi = float(a), float(b)
            if not 0 <= lo < hi:
                raise ValueError(f"holds '{v}': each interval needs 0 <= START < END")
            out.append((lo, hi))
        return tuple(out)

    @field_validator("modality", mode="before")
    @classmethod
    def _modality(cls, v: Any) -> Any:
        text = str(v).strip().lower().replace("-", "")
        return {"lowlight": "lowlight", "ll": "lowlight"}.get(text, text)

    @field_validator("platform", mode="before")
    @classmethod
    def _platform(cls, v: Any) -> str:
        text = str(v).strip().lower()
        text = PLATFORM_LETTERS.get(text, text)
        if text not in PLATFORMS:
            raise ValueError(
                f"unknown platform '{v}'; use A, B, C or one of {', '.join(PLATFORMS)}"
            )
        return text

    @field_validator("pose", mode="before")
    @classmethod
    def _pose(cls, v: Any) -> Any:
        if v is None:
            return None
        text = str(v).strip().lower()
        return _POSE_ALIASES.get(text, text)

    @property
    def name(self) -> str:
        """A short label: the file name without its extension."""
        return self.path.stem

    def field(self, key: str) -> str:
        """A column's value as text (manifest column or extra), for grouping."""
        if key in self.extra:
            return self.extra[key]
        value = getattr(self, key, None)
        if value is None:
            return ""
        if isinstance(value, float):
            return f"{value:g}"
        return str(value)


@dataclass(frozen=True, slots=True)
class RowProblem:
    """A manifest row that cannot run, and why (for a person)."""

    line: int
    message: str
    path: str = ""

    def __str__(self) -> str:
        return f"line {self.line}: {self.message}"


_KNOWN = set(Session.model_fields) - {"line", "extra"}


def _clean(raw: dict[str, Any]) -> dict[str, Any]:
    """Blank cells are missing values; keys are trimmed."""
    out = {}
    for k, v in raw.items():
        if k is None:
            continue
        if isinstance(v, str):
            v = v.strip()
        if v is None or v == "" or (isinstance(v, float) and math.isnan(v)):
            continue
        out[str(k).strip()] = v
    return out


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        field = ".".join(str(p) for p in err["loc"]) or "row"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "missing":
            msg = "required column is empty or missing"
        parts.append(f"{field}: {msg}")
    return "; ".join(parts)


def parse_row(raw: dict[str, Any], line: int, base: Path) -> Session | RowProblem:
    """Validate one row; paths become relative to ``base`` (the manifest's folder)."""
    row = _clean(raw)
    known = {k: v for k, v in row.items() if k in _KNOWN}
    extra = {k: str(v) for k, v in row.items() if k not in _KNOWN}
    for key in ("path", "reference_signal"):
        if key in known:
            known[key] = base / Path(str(known[key])).expanduser()
    try:
        return Session(line=line, extra=extra, **known)
    except ValidationError as exc:
        return RowProblem(line, _describe(exc), str(row.get("path", "")))


def _csv_rows(text: str) -> Iterable[tuple[int, dict[str, Any]]]:
    reader = csv.DictReader(text.splitlines(keepends=True))
    for row in reader:
        # line_num is the record's last line: its only line unless a quoted cell wraps
        if any((v or "").strip() for v in row.values() if isinstance(v, str)):
            yield reader.line_num, row


def _yaml_rows(text: str, origin: str) -> Iterable[tuple[int, dict[str, Any]]]:
    data, node = read_yaml(text, origin, InputError)  # bounded: no alias bomb
    if isinstance(data, dict) and "sessions" in data:
        node = next(v for k, v in node.value if k.value == "sessions")
        data = data["sessions"]
    if not isinstance(data, list):
        raise InputError(f"{origin}: expected a list of sessions (or a 'sessions:' list)")
    for item_node, item in zip(node.value, data, strict=True):
        line = item_node.start_mark.line + 1
        yield line, item if isinstance(item, dict) else {"path": None, "_not_a_mapping": item}


def read_text_utf8(path: Path) -> str:
    """The manifest's text, UTF-8 with or without a BOM; else an error naming the line."""
    data = path.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        byte = data[exc.start]
        raise InputError(
            f"{path}: line {line} is not UTF-8 text (byte 0x{byte:02x}); save the manifest "
            "as UTF-8 (e.g. 'iconv -f latin1 -t utf-8')"
        ) from None


def _duplicates(sessions: list[Session]) -> tuple[list[Session], list[RowProblem]]:
    """The sessions without repeats of an earlier row, and a problem for each repeat."""
    first: dict[tuple[str, str, str], int] = {}
    kept, problems = [], []
    for s in sessions:
        key = (str(s.path.resolve()), str(s.modality), s.platform)
        if key in first:
            problems.append(
                RowProblem(
                    s.line,
                    f"duplicate of line {first[key]} (same recording, modality and "
                    "platform); counted once",
                    str(s.path),
                )
            )
            continue
        first[key] = s.line
        kept.append(s)
    return kept, problems


def load_manifest(path: str | Path) -> tuple[list[Session], list[RowProblem]]:
    """Read a CSV or YAML manifest: the valid sessions and the rows that were not."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: manifest not found")
    text = read_text_utf8(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        rows = _yaml_rows(text, str(path))
    elif path.suffix.lower() == ".csv":
        rows = _csv_rows(text)
    else:
        raise InputError(f"{path}: a manifest is a .csv, .yaml or .yml file")
    sessions: list[Session] = []
    problems: list[RowProblem] = []
    base = path.resolve().parent
    for line, raw in rows:
        if "_not_a_mapping" in raw:
            problems.append(RowProblem(line, "a session must be a mapping of column: value"))
            continue
        parsed = parse_row(raw, line, base)
        (problems if isinstance(parsed, RowProblem) else sessions).append(parsed)
    if not sessions and not problems:
        raise InputError(f"{path}: the manifest lists no sessions")
    sessions, repeats = _duplicates(sessions)
    problems = sorted([*problems, *repeats], key=lambda p: p.line)
    return sessions, problems
