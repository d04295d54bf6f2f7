"""From heart-rate windows to the session's figures: ``hr_bpm``, ``hr_10s_bpm``, flags.

* Corroboration (``corroborated``): a rated window counts only where another rated
  window agrees with it within ``CONFIRM_BPM`` and shares at most half its samples (ends
  ``CONFIRM_SEPARATION_S`` to ``CONFIRM_HORIZON_S`` apart), the tentative-track rule of
  multi-object trackers (SORT, ByteTrack) applied to a rate. Each window's gates hold its
  own false alarms low, but a session judges dozens of windows (one a second), so one of
  them passing on noise alone is to be expected: a video with no pulse at all had one
  window of 59 rated, at 56 BPM (the demo's, at 2.95 dB against the 2.8 dB threshold). Two
  windows on half-independent samples agreeing by chance is that chance squared, times
  the share of the band ``CONFIRM_BPM`` covers; a heart's rate, which changes by a few
  BPM over tens of seconds, is seen again. An uncorroborated rate is ``unknown``
  (``UNCONFIRMED``).
* ``hr_bpm`` (``session_hr``): the SQI-weighted median of the corroborated windows, the
  aggregation of the breathing rate (paper §III-E; ``rrmon.breathing.aggregate
  .weighted_median``), or None with the reason most windows gave.
* ``hr_10s_bpm`` (``recent_hr``): what the DARPA Triage Challenge scores, the rate over
  the 10 s before the report: the SQI-weighted median of the accepted windows that lie
  (at least ``RECENT_OVERLAP`` of them) inside the last ``horizon_s``, None otherwise.
* Flags (``hr_flags``): ``tachycardia`` above 100 BPM, the adult resting definition
  (2015 ACC/AHA/HRS guideline for supraventricular tachycardia, Page et al.,
  Circulation 133(14), 2016); ``triage_tachycardia`` above 120 BPM, the pulse that makes
  a walking-wounded-excluded casualty priority 1 in the NATO/UK Triage Sieve (MIMMS,
  Advanced Life Support Group, 3rd ed., 2012); ``bradycardia`` below 50 BPM, sinus
  bradycardia in the 2018 ACC/AHA/HRS bradycardia guideline (Kusumoto et al.,
  Circulation 140(8), 2019). Flags are raised only on a measured rate.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from rrmon.breathing.aggregate import weighted_median
from rrmon.jsonfmt import rounded
from rrmon.pulse.reasons import NOT_MEASURABLE, PulseReason
from rrmon.pulse.window import PulseWindow

TACHYCARDIA_BPM = 100.0  # Page et al. 2016 (ACC/AHA/HRS): adult tachycardia
TRIAGE_TACHYCARDIA_BPM = 120.0  # Triage Sieve (MIMMS): priority 1
BRADYCARDIA_BPM = 50.0  # Kusumoto et al. 2019 (ACC/AHA/HRS): sinus bradycardia
RECENT_S = 10.0  # the DARPA Triage Challenge scores the 10 s before the report
RECENT_OVERLAP = 0.8  # share of a window that must lie in the recent span
DTC_TOLERANCE_BPM = 5.0  # the DARPA Triage Challenge scores a heart rate right within 5 BPM
CONFIRM_BPM = DTC_TOLERANCE_BPM  # a rate seen again within the DTC's tolerance is the same
CONFIRM_SEPARATION_S = 5.0  # half a 10 s window: the two share at most half their samples
CONFIRM_HORIZON_S = 60.0  # a heart's rate is seen again within a minute, or not at all
UNCONFIRMED = "unconfirmed"  # the session's reason: rated windows, none corroborated


@dataclass(frozen=True, slots=True)
class HeartRate:
    """A session's (or a monitor's) heart rate.

    ``hr_bpm`` the SQI-weighted median of every accepted window, ``hr_10s_bpm`` that of
    the last ``RECENT_S``; ``reason`` why ``hr_bpm`` is None (None when it is measured);
    ``status`` ``ok``/``unknown``/``not_measurable``; ``windows``/``rated`` how many
    windows there were and how many gave a rate; ``end_s`` the last window's end (the
    time ``hr_10s_bpm`` refers to).
    """

    hr_bpm: float | None
    hr_10s_bpm: float | None
    status: str
    reason: PulseReason | str | None
    windows: int
    rated: int
    end_s: float | None
    flags: tuple[str, ...] = ()

    def fields(self, offset_s: float = 0.0) -> dict[str, object]:
        """The heart-rate fields of a report and of a monitor's update: ``hr_bpm``,
        ``hr_10s_bpm``, ``hr_status``, ``hr_reason``, ``hr_flags`` and ``hr_end_s`` (the
        last window's end, plus ``offset_s``: the monitor's session clock)."""
        return {
            "hr_bpm": rounded(self.hr_bpm, 1),
            "hr_10s_bpm": rounded(self.hr_10s_bpm, 1),
            "hr_status": self.status,
            "hr_reason": None if self.reason is None else str(self.reason),
            "hr_flags": list(self.flags),
            "hr_end_s": rounded(None if self.end_s is None else self.end_s + offset_s, 3),
        }


def _rated(windows: Iterable[PulseWindow]) -> list[PulseWindow]:
    return [w for w in windows if w.accepted]


def corroborated(windows: Iterable[PulseWindow]) -> list[PulseWindow]:
    """The rated ``windows`` that another rated window corroborates (module docstring).

    Examples
    --------
    >>> from rrmon.pulse.window import PulseWindow
    >>> w = lambda end, hr: PulseWindow(end - 10, end, "ok", hr, 0.8, 4.0, "pos", None)
    >>> [x.end_s for x in corroborated([w(20, 72.0), w(22, 73.0), w(30, 74.0), w(60, 110.0)])]
    [20, 22, 30]
    """
    rated = _rated(windows)
    return [
        w
        for w in rated
        if any(
            CONFIRM_SEPARATION_S <= abs(v.end_s - w.end_s) <= CONFIRM_HORIZON_S
            and abs(v.hr_bpm - w.hr_bpm) <= CONFIRM_BPM
            for v in rated
        )
    ]


def aggregate_hr(windows: Iterable[PulseWindow]) -> float | None:
    """SQI-weighted median rate of the accepted ``windows`` (paper §III-E's rule).

    Examples
    --------
    >>> from rrmon.pulse.window import PulseWindow
    >>> ws = [PulseWindow(0, 10, "ok", hr, q, 5.0, "pos", None)
    ...       for hr, q in ((70.0, 0.6), (72.0, 0.9), (90.0, 0.2))]
    >>> aggregate_hr(ws)
    72.0
    """
    acc = _rated(windows)
    return weighted_median([w.hr_bpm for w in acc], [w.sqi for w in acc])


def recent_hr(
    windows: Iterable[PulseWindow], now_s: float, horizon_s: float = RECENT_S
) -> float | None:
    """SQI-weighted median of the accepted windows of which at least ``RECENT_OVERLAP``
    lies inside ``(now_s − horizon_s, now_s]`` (``hr_10s_bpm``)."""
    lo = now_s - horizon_s
    recent = []
    for w in _rated(windows):
        span = max(w.end_s - w.start_s, 1e-9)
        inside = max(0.0, min(w.end_s, now_s) - max(w.start_s, lo)) / span
        if inside >= RECENT_OVERLAP and w.end_s <= now_s + 1e-9:
            recent.append(w)
    return aggregate_hr(recent)


def hr_flags(hr_bpm: float | None) -> tuple[str, ...]:
    """The triage flags of a measured rate (module docstring); () for None.

    Examples
    --------
    >>> hr_flags(130.0), hr_flags(45.0), hr_flags(72.0), hr_flags(None)
    (('tachycardia', 'triage_tachycardia'), ('bradycardia',), (), ())
    """
    if hr_bpm is None:
        return ()
    out = []
    if hr_bpm > TACHYCARDIA_BPM:
        out.append("tachycardia")
    if hr_bpm > TRIAGE_TACHYCARDIA_BPM:
        out.append("triage_tachycardia")
    if hr_bpm < BRADYCARDIA_BPM:
        out.append("bradycardia")
    return tuple(out)


def _reason(windows: Sequence[PulseWindow]) -> PulseReason | None:
    """The reason of the unrated windows: a not-measurable one first, else the most
    common (ties: the earliest gate's, as the gate table orders them)."""
    reasons = [w.reason for w in windows if w.reason is not None]
    if not reasons:
        return None
    for r in reasons:
        if r in NOT_MEASURABLE:
            return r
    counts = Counter(reasons)
    order = list(PulseReason)
    return max(counts, key=lambda r: (counts[r], -order.index(r)))


def session_hr(windows: Sequence[PulseWindow], now_s: float | None = None) -> HeartRate:
    """The heart rate of a session's ``windows`` (in time order), at ``now_s`` (default:
    the last window's end).

    Examples
    --------
    >>> from rrmon.pulse.window import PulseWindow
    >>> from rrmon.pulse.reasons import PulseReason
    >>> ws = [PulseWindow(e - 10, e, "ok", 72.0 + e / 10, 0.8, 4.0, "pos", None)
    ...       for e in range(10, 31)]
    >>> hr = session_hr(ws)
    >>> round(hr.hr_bpm, 1), round(hr.hr_10s_bpm, 1), hr.rated
    (74.0, 74.9, 21)
    >>> bad = [PulseWindow(0, 10, "unknown", None, 0.1, -3.0, "pos", PulseReason.SQI)]
    >>> session_hr(bad).fields()["hr_reason"]
    'sqi'
    >>> session_hr(bad + [PulseWindow(1, 11, "ok", 56.0, 0.7, 3.0, "pos", None)]).status
    'unknown'
    """
    ws = list(windows)
    end = max((w.end_s for w in ws), default=None)
    now = end if now_s is None else now_s
    seen = corroborated(ws)
    hr = aggregate_hr(seen)
    recent = recent_hr(seen, now) if now is not None else None
    rated = len(_rated(ws))
    # rated windows, none corroborated: unknown; no window at all: the input was shorter
    # than one window
    reason = (
        None
        if hr is not None
        else UNCONFIRMED
        if rated
        else (_reason(ws) or PulseReason.TOO_FEW_SAMPLES)
    )
    if hr is not None:
        status = "ok"
    elif reason in NOT_MEASURABLE:
        status = "not_measurable"
    else:
        status = "unknown"
    flags = hr_flags(recent if recent is not None else hr)
    return HeartRate(hr, recent, status, reason, len(ws), rated, end, flags)
