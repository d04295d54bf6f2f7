"""Reference rates and breathing phases for evaluated sessions.

Three sources, in order of preference for the session's reference rate:

1. ``reference_rr_bpm`` in the manifest;
2. ``reference_signal``: a CSV respiration waveform (time column in seconds, then a value
   column, e.g. a belt); each window's reference is its spectral peak in the band of
   paper §III-C, the session's the median over its windows;
3. the simulator's sidecar ``OUT.json`` beside ``OUT.mp4`` (``truth``: ``expected_rr_bpm``
   and the per-second ``rate_bpm`` and ``phase``), picked up automatically; for a scene
   with several people also each person's box, rate and breath-holds (``people``).

The heart-rate reference: ``reference_hr_bpm`` in the manifest, else the sidecar's
``pulse`` (``mean_hr_bpm`` and the beat onsets ``beats_s``, ``rrmon.simulate.pulse``).
The true rate over a stretch (the 10 s a DARPA Triage Challenge report is scored on) is
the beats in it (``rrmon.simulate.pulse.mean_beat_rate``), else the session's reference.

Phases come from the sidecar's per-second truth, else from ``protocol: paper`` (normal
0–30 s, hold 30–50 s, deep 50–70 s, paper §IV). A window belongs to a phase when more
than half of it lies in that phase.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import periodogram

from rrmon.config import SignalConfig
from rrmon.errors import InputError
from rrmon.evaluate.manifest import Session
from rrmon.simulate.breathing import PROTOCOL
from rrmon.simulate.pulse import mean_beat_rate

Interval = tuple[str, float, float]
HOLD = "hold"
BAND_BPM = SignalConfig().band_bpm
SIMULATOR = "rrmon simulate"  # the sidecar's "generator"
_FREQ_STEP_BPM = 0.05  # zero-padding of the reference spectrum


@dataclass(frozen=True)
class PersonTruth:
    """One person of a simulated scene with several people (the sidecar's ``people``)."""

    id: int
    box: tuple[float, float, float, float]  # person box in pixels, x0 y0 x1 y1
    rr_bpm: float | None
    distance_m: float | None
    pose: str
    holds: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Truth:
    """What is known about a session's breathing and heart rate, from whichever source
    gave it."""

    rr_bpm: float | None = None
    source: str = ""
    phases: tuple[Interval, ...] = ()
    second_rates: np.ndarray | None = None  # true rate of each second [s, s+1), BPM
    signal: tuple[np.ndarray, np.ndarray] | None = None  # belt waveform (t in s, value)
    people: tuple[PersonTruth, ...] = ()  # every person of a crowd scene
    hr_bpm: float | None = None  # the session's true heart rate, BPM
    hr_source: str = ""  # "manifest" or "sidecar" where hr_bpm is known
    hr_beats: np.ndarray | None = None  # the simulator's beat onsets, s

    def hr_over(self, start: float, end: float) -> float | None:
        """True heart rate (BPM) over ``[start, end]``: the simulated beats in it, else
        the session's reference."""
        if self.hr_beats is None:
            return self.hr_bpm
        rate = mean_beat_rate(self.hr_beats, start, end)
        return rate if np.isfinite(rate) else None

    def window_phase(self, start: float, end: float) -> str | None:
        """The phase covering more than half of ``[start, end]``, or None."""
        return majority_phase(self.phases, start, end)

    def window_rate(self, start: float, end: float) -> float | None:
        """Reference rate of one window: per-second truth, else the belt's spectral peak,
        else the session's reference. A window that is mostly breath-hold has none.
        """
        if self.window_phase(start, end) == HOLD:
            return None
        if self.second_rates is not None:
            s = np.arange(self.second_rates.size)
            inside = (s + 0.5 >= start) & (s + 0.5 <= end) & (self.second_rates > 0)
            return float(np.mean(self.second_rates[inside])) if inside.any() else None
        if self.signal is not None:
            return spectral_rate(*self.signal, start, end)
        return self.rr_bpm


def majority_phase(phases: tuple[Interval, ...], start: float, end: float) -> str | None:
    """Name of the phase whose overlap with ``[start, end]`` exceeds half its length."""
    length = end - start
    overlap: dict[str, float] = {}
    for name, a, b in phases:
        overlap[name] = overlap.get(name, 0.0) + max(0.0, min(b, end) - max(a, start))
    best = max(overlap.items(), key=lambda kv: kv[1], default=None)
    return best[0] if best and length > 0 and best[1] > length / 2 else None


def spectral_rate(
    t: np.ndarray, y: np.ndarray, start: float = -np.inf, end: float = np.inf
) -> float | None:
    """Dominant rate (BPM) of a waveform within ``[start, end]`` in the band of §III-C.

    The segment is resampled to its median sampling rate, detrended and zero-padded so
    the frequency step is ``_FREQ_STEP_BPM``.
    """
    inside = (t >= start) & (t <= end)
    ts, ys = t[inside], y[inside]
    if ts.size < 8:
        return None
    fs = 1.0 / float(np.median(np.diff(ts)))
    grid = np.arange(ts[0], ts[-1], 1.0 / fs)
    yu = np.interp(grid, ts, ys)
    nfft = max(grid.size, int(np.ceil(fs * 60.0 / _FREQ_STEP_BPM)))
    f, p = periodogram(yu, fs=fs, window="hann", nfft=nfft, detrend="linear")
    lo, hi = BAND_BPM
    band = (f >= lo / 60.0) & (f <= hi / 60.0)
    if not band.any() or p[band].max() <= 0:
        return None
    return float(f[band][np.argmax(p[band])] * 60.0)


def read_waveform(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Time (s) and value of a CSV respiration recording: first column time, second value."""
    if not path.is_file():
        raise InputError(f"{path}: reference signal not found")
    with path.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    try:
        data = np.array([[float(v) for v in r[:2]] for r in rows[1:]], dtype=float)
    except ValueError:
        raise InputError(f"{path}: every value below the header must be a number") from None
    if data.ndim != 2 or data.shape[0] < 8 or data.shape[1] < 2:
        raise InputError(f"{path}: needs a header, a time column, a value column and 8+ rows")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        raise InputError(f"{path}: the time column must increase strictly")
    return t, data[:, 1]


def sidecar_path(video: Path) -> Path | None:
    """The simulator's ``OUT.json`` beside ``OUT.mp4``, when there is one."""
    side = video.with_suffix(".json")
    return side if side.is_file() and side != video else None


def _phase_intervals(phases: list[str]) -> tuple[Interval, ...]:
    """Per-second phase names → merged ``(name, start, end)`` intervals."""
    out: list[Interval] = []
    for s, name in enumerate(phases):
        if out and out[-1][0] == name and out[-1][2] == s:
            out[-1] = (name, out[-1][1], s + 1.0)
        else:
            out.append((name, float(s), s + 1.0))
    return tuple(out)


def read_sidecar(path: Path) -> Truth:
    """Truth written by ``rrmon simulate`` next to its video (other JSON files: none)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: unreadable JSON beside the video ({exc})") from None
    if not isinstance(data, dict) or data.get("generator") != SIMULATOR:
        return Truth()
    truth = data.get("truth") or {}
    pulse = data.get("pulse") or {}  # only where the video has a pulse rendered
    try:
        rates = np.asarray(truth.get("rate_bpm", []), dtype=float)
        expected = truth.get("expected_rr_bpm")
        expected = float(expected) if expected else None
        hr = float(pulse["mean_hr_bpm"]) if pulse.get("mean_hr_bpm") else None
        beats = np.asarray(pulse.get("beats_s", []), dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: malformed simulator truth ({exc})") from None
    return Truth(
        rr_bpm=expected,
        source="sidecar",
        phases=_phase_intervals([str(p) for p in truth.get("phase", [])]),
        second_rates=rates if rates.size else None,
        people=_people(path, data.get("people") or []),
        hr_bpm=hr,
        hr_source="sidecar" if hr is not None else "",
        hr_beats=beats if beats.size >= 2 else None,
    )


def _people(path: Path, people: list) -> tuple[PersonTruth, ...]:
    """The sidecar's ``people`` of a scene with more than one person."""
    if len(people) < 2:
        return ()
    try:
        out = []
        for p in people:
            t = p.get("truth") or {}
            rr = t.get("expected_rr_bpm")
            holds = [(a, b) for name, a, b in _phase_intervals(t.get("phase", [])) if name == HOLD]
            x0, y0, x1, y1 = (float(v) for v in p["box"])
            out.append(
                PersonTruth(
                    id=int(p["id"]),
                    box=(x0, y0, x1, y1),
                    rr_bpm=float(rr) if rr else None,
                    distance_m=float(p["distance_m"]) if p.get("distance_m") else None,
                    pose=str(p.get("pose") or ""),
                    holds=tuple(holds),
                )
            )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: malformed simulator people ({exc})") from None
    return tuple(out)


def load_truth(session: Session) -> Truth:
    """Everything known about a session's breathing and heart rate (the module docstring)."""
    side = sidecar_path(session.path)
    truth = read_sidecar(side) if side else Truth()
    phases = truth.phases or (PROTOCOL if session.protocol == "paper" else ())
    if session.holds:
        phases = tuple(p for p in phases if p[0] != HOLD) + tuple(
            (HOLD, a, b) for a, b in session.holds
        )
    signal = read_waveform(session.reference_signal) if session.reference_signal else None
    if session.reference_rr_bpm is not None:
        rr, source = session.reference_rr_bpm, "manifest"
    elif signal is not None:
        rr, source = None, "reference_signal"  # filled in from the windows
    else:
        rr, source = truth.rr_bpm, truth.source
    if session.reference_hr_bpm is not None:
        hr, hr_source = session.reference_hr_bpm, "manifest"
    else:
        hr, hr_source = truth.hr_bpm, truth.hr_source
    return Truth(
        rr,
        source if rr is not None or signal else "",
        phases,
        None if signal else truth.second_rates,
        signal,
        truth.people,
        hr,
        hr_source,
        truth.hr_beats,
    )
