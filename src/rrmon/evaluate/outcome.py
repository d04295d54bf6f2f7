"""One evaluated session: the manifest row, what is known of its breathing and heart rate,
its report.

``Outcome`` is what the tables, the figures and ``sessions.csv``/``windows.csv`` read;
nothing downstream looks at caches, workers or files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rrmon.breathing.window import WINDOW_FIELDS, WindowResult
from rrmon.evaluate.manifest import Session
from rrmon.evaluate.reference import Truth
from rrmon.pulse.aggregate import RECENT_S

PLATFORM_LETTER = {"spot": "A", "vision60": "B", "husky": "C"}
"""Paper Table "Heterogeneous Platform and Sensor Configuration"."""
MODALITY_LABEL = {"rgb": "RGB", "nir": "NIR", "thermal": "Thermal", "lowlight": "Low-Light"}
"""Row labels of the paper's dataset and validity tables."""

_MANIFEST_COLUMNS = (
    "path",
    "modality",
    "platform",
    "distance_m",
    "pose",
    "environment",
    "subject",
    "reference_signal",
    "protocol",
)


@dataclass
class WindowView:
    """A report window with its breathing phase and reference rate, if known."""

    data: dict[str, Any]
    phase: str | None
    reference_rr_bpm: float | None

    @property
    def accepted(self) -> bool:
        return bool(self.data.get("accepted"))

    @property
    def rr_bpm(self) -> float | None:
        return self.data.get("rr_bpm")


@dataclass
class Outcome:
    """One session's evaluation; ``report`` is None when it failed (see ``error``)."""

    session: Session
    sid: str
    truth: Truth = field(default_factory=Truth)
    key: str = ""
    report: dict[str, Any] | None = None
    error: str = ""
    cached: bool = False
    worker: str = ""
    traces: list[list[list[float]]] = field(default_factory=list)
    windows: list[WindowView] = field(default_factory=list)
    reference_rr_bpm: float | None = None
    reference_hr_bpm: float | None = None

    def __post_init__(self) -> None:
        self.reference_rr_bpm = self.truth.rr_bpm
        self.reference_hr_bpm = self.truth.hr_bpm
        if self.report is None:
            return
        ws = self.report.get("windows", [])
        self.windows = [
            WindowView(
                w,
                self.truth.window_phase(w["start_s"], w["end_s"]),
                self.truth.window_rate(w["start_s"], w["end_s"]),
            )
            for w in ws
        ]
        if self.reference_rr_bpm is None and self.truth.signal is not None:
            refs = [w.reference_rr_bpm for w in self.windows if w.reference_rr_bpm is not None]
            self.reference_rr_bpm = float(np.median(refs)) if refs else None

    @property
    def analysed(self) -> bool:
        """Whether the analysis ran to a report (whatever its status)."""
        return self.report is not None

    @property
    def ok(self) -> bool:
        """Whether the analysis gave a respiratory rate (report status ``ok``)."""
        return self.report is not None and self.report.get("status") == "ok"

    def get(self, key: str) -> Any:
        """A report field (None when the session failed)."""
        return None if self.report is None else self.report.get(key)

    def measured_hr(self, key: str) -> float | None:
        """The report's heart rate ``key`` (``hr_bpm`` or ``hr_10s_bpm``) where its
        ``hr_status`` is ``ok``, else None: what a casualty report carries
        (``rrmon.triage.casualty``: a heart rate only where it was measured)."""
        return self.get(key) if self.get("hr_status") == "ok" else None

    @property
    def reference_hr_10s_bpm(self) -> float | None:
        """True heart rate over the ``RECENT_S`` before the report's ``hr_end_s`` (what
        ``hr_10s_bpm`` is scored on); the session's where the report has no such time."""
        end = self.get("hr_end_s")
        if self.reference_hr_bpm is None or end is None:
            return self.reference_hr_bpm
        return self.truth.hr_over(end - RECENT_S, end)

    def group(self, keys: tuple[str, ...]) -> str:
        """Row label for grouping, e.g. ``RGB / A`` for modality and platform."""
        parts = []
        for k in keys:
            value = self.session.field(k)
            if k == "modality":
                value = MODALITY_LABEL.get(value, value)
            elif k == "platform":
                value = PLATFORM_LETTER.get(value, value)
            parts.append(value or "–")
        return " / ".join(parts)

    def window_results(self) -> list[WindowResult]:
        """The report's windows rebuilt with their traces, for ``rrmon.outputs.figures``."""
        out = []
        for i, w in enumerate(self.windows):
            t, y = self.traces[i] if i < len(self.traces) else ([], [])
            d = {k: w.data.get(k) for k in WINDOW_FIELDS}
            d["harmonic_correction"] = d["harmonic_correction"] or ""
            d["reason"] = d["reason"] or ""
            for k in ("sqi", "spectral_flatness", "peak_prominence", "autocorr", "coverage", "fps"):
                d[k] = float("nan") if d[k] is None else d[k]
            out.append(WindowResult(**d, trace_t=np.asarray(t), trace_y=np.asarray(y)))
        return out

    def row(self) -> dict[str, Any]:
        """The ``sessions.csv`` row: manifest columns, outcome, references (breathing and
        heart rate), every report field flattened (``hr_bpm``, ``hr_10s_bpm``,
        ``hr_status``, ``hr_reason``… where the analysis measured heart rate)."""
        s = self.session
        row: dict[str, Any] = {"session": self.sid, "line": s.line}
        for k in _MANIFEST_COLUMNS:
            row[k] = s.field(k)
        row.update(s.extra)
        row.update(
            state="error" if self.error else "analysed",
            error=self.error,
            cached=self.cached,
            worker=self.worker,
            key=self.key,
            reference_rr_bpm=self.reference_rr_bpm,
            reference_source=self.truth.source if self.reference_rr_bpm is not None else "",
            reference_hr_bpm=self.reference_hr_bpm,
            reference_hr_10s_bpm=self.reference_hr_10s_bpm,
            reference_hr_source=self.truth.hr_source,
        )
        if self.report is not None:
            rep = {k: v for k, v in self.report.items() if k != "windows"}
            rep["n_windows"] = len(self.windows)
            for k, v in flatten(rep).items():
                row[f"report.{k}" if k in row else k] = v
        return row

    def window_rows(self) -> list[dict[str, Any]]:
        """The ``windows.csv`` rows of this session."""
        head = {"session": self.sid, "line": self.session.line}
        for k in ("modality", "platform", "distance_m", "pose"):
            head[k] = self.session.field(k)
        return [
            {**head, **w.data, "phase": w.phase, "reference_rr_bpm": w.reference_rr_bpm}
            for w in self.windows
        ]


def flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings → dotted keys; lists become JSON text."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{name}."))
        elif isinstance(v, list | tuple):
            out[name] = json.dumps(v)
        else:
            out[name] = v
    return out
