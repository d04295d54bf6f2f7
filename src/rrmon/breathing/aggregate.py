"""From windows to a verdict: the SQI-weighted median and the status (paper §III-E).

The final rate is the SQI-weighted median of the accepted windows: the value at which the
cumulative SQI weight of the sorted estimates reaches half of the total weight. The same
aggregation gives the report's rate (all windows of a run) and the monitor's rolling rate
(the windows of the last ``rate.horizon_s`` seconds), and one status rule serves both.

Beyond the paper, ``minute_rate`` is the rate a medic counting the last minute would
count (``rr_60s_bpm``): the time-weighted mean over the last 60 s, the figure the DARPA
Triage Challenge scores (``rrmon.triage.casualty``). The same function serves the report and the
monitor.

Every rate carries its 90 % half-width (``rr_ci_bpm``; issue 31): a window's from the error
model, a session's, a rolling rate's and a minute's combined from their windows' by
``rrmon.breathing.uncertainty`` (a rate backed by one window carries that window's
interval), each widened by what its unmeasured seconds could hold (``UNSEEN_BPM``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rrmon.breathing.presence import ABSENT, UNKNOWN, Event
from rrmon.breathing.uncertainty import (
    combine,
    covered,
    independent_windows,
    minute_ci,
    session_ci,
)
from rrmon.breathing.window import WindowResult
from rrmon.signal.reasons import Reason

if TYPE_CHECKING:
    from rrmon.pulse.window import PulseWindow

STATUSES = (
    "ok",
    "uncertain",
    "no_reliable_signal",
    "no_person",
    "too_short",
    "low_frame_rate",
    "source_lost",
)
# A rate is ``ok`` only where its 90 % half-width is within the tolerance (issue 31, item
# 3): ``rate.ok_tolerance_bpm``, 2 BPM by default, 3 in the DTC profile (the challenge's).
UNCERTAIN = "uncertain"
RATED = ("ok", UNCERTAIN)  # the statuses that carry a rate


def weighted_median(values: Sequence[float], weights: Sequence[float]) -> float | None:
    """The smallest value whose cumulative weight reaches half the total (paper §III-E).

    Non-positive or non-finite weights are ignored; returns None when nothing remains.
    When the cumulative weight equals exactly half at a value, the midpoint with the next
    value is returned, so two equal-weight windows give their mean.

    Examples
    --------
    >>> weighted_median([12.0, 15.0, 30.0], [0.5, 0.6, 0.2])
    15.0
    >>> weighted_median([14.0, 16.0], [0.5, 0.5])
    15.0
    """
    v = np.asarray(values, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    keep = np.isfinite(v) & np.isfinite(w) & (w > 0)
    v, w = v[keep], w[keep]
    if v.size == 0:
        return None
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cum = np.cumsum(w)
    half = cum[-1] / 2.0
    i = int(np.searchsorted(cum, half - 1e-12 * cum[-1]))
    if np.isclose(cum[i], half, rtol=1e-12, atol=0) and i + 1 < v.size:
        return float((v[i] + v[i + 1]) / 2.0)
    return float(v[i])


def aggregate_rr(windows: Iterable[WindowResult]) -> float | None:
    """SQI-weighted median rate of the accepted windows among ``windows`` (paper §III-E)."""
    acc = [w for w in windows if w.accepted and w.rr_bpm is not None]
    return weighted_median([w.rr_bpm for w in acc], [w.sqi for w in acc])


def aggregate_ci(
    windows: Sequence[WindowResult], rr: float | None, events: Iterable[Event] = ()
) -> float | None:
    """The 90 % half-width of ``rr``, the aggregate rate of ``windows``: their intervals
    combined, widened by the share of the windows' time that neither an accepted window
    nor an apnea (``events``) covers (``rrmon.breathing.uncertainty.session_ci``, at up to
    ``UNSEEN_BPM`` from the rate); None without a rate."""
    acc = [w for w in windows if w.accepted and w.rr_bpm is not None]
    if rr is None or not acc:
        return None
    start, end = min(w.start_s for w in windows), max(w.end_s for w in windows)
    spans = [(w.start_s, w.end_s) for w in acc]
    apneas = [(e.start_s, end if e.end_s is None else e.end_s) for e in events if e.type == "apnea"]
    seen = covered([(max(a, start), min(b, end)) for a, b in spans + apneas]) / (end - start)
    return session_ci(
        rr,
        [w.rr_bpm for w in acc],
        [w.sqi for w in acc],
        [w.rr_ci_bpm for w in acc],
        spans,
        seen_fraction=min(1.0, seen),
        unseen_bpm=UNSEEN_BPM,
    )


def valid_fraction(windows: Sequence[WindowResult]) -> float:
    """Share of ``windows`` accepted with a rate (paper Table VI's "valid windows")."""
    acc = sum(1 for w in windows if w.accepted and w.rr_bpm is not None)
    return acc / len(windows) if windows else 0.0


def rolling_rr(
    windows: Iterable[tuple[float, WindowResult]], now_s: float, horizon_s: float
) -> tuple[float | None, int]:
    """The aggregate rate of the accepted windows ending in ``(now - horizon, now]``.

    ``windows`` are (end time in session seconds, window) pairs. Returns the rate (None
    when no accepted window is in the horizon) and how many windows it rests on.
    """
    recent = [
        w
        for end, w in windows
        if now_s - horizon_s < end <= now_s + 1e-9 and w.accepted and w.rr_bpm is not None
    ]
    return aggregate_rr(recent), len(recent)


def rolling_ci(
    windows: Iterable[tuple[float, WindowResult]], now_s: float, horizon_s: float
) -> float | None:
    """The 90 % half-width of ``rolling_rr``'s rate (``aggregate_ci`` over the windows of
    the horizon, accepted or not)."""
    recent = [w for end, w in windows if now_s - horizon_s < end <= now_s + 1e-9]
    return aggregate_ci(recent, aggregate_rr(recent))


MINUTE_S = 60.0  # the challenge's assessment span: the true rate averaged over 60 s
# A rate needs half the minute measured. If the unmeasured part breathed at a rate up to
# 6 BPM from the measured part (a resting adult's rate varies by about that within a
# minute; the protocol's phase changes are larger and are seen, not guessed), the mean is
# still within the challenge's 3 BPM; below half, one unseen phase can move it further.
MIN_MEASURED_FRACTION = 0.5
UNSEEN_BPM = 6.0  # how far the unmeasured part may breathe from the measured (as above)
GRID_S = 0.1  # resolution of the minute's time grid


@dataclass(frozen=True, slots=True)
class MinuteRate:
    """The breaths of the last ``horizon_s`` seconds as a rate (``rr_60s_bpm``).

    ``t_s`` is the instant it refers to (the minute's end); ``measured_fraction`` the share
    of the minute with a rate (an accepted window or an apnea); ``apnea_s`` the seconds of
    apnea in it (counted as zero breaths); ``gaps`` the unmeasured (start, end) spans.
    ``rr_bpm`` is None when less than ``MIN_MEASURED_FRACTION`` was measured;
    ``rr_ci_bpm`` its 90 % half-width (``minute_ci``; None without a rate or without the
    windows' intervals).
    """

    rr_bpm: float | None
    t_s: float
    measured_fraction: float
    apnea_s: float
    gaps: tuple[tuple[float, float], ...]
    horizon_s: float = MINUTE_S
    rr_ci_bpm: float | None = None

    @property
    def observed_from_s(self) -> float | None:
        """The first measured instant of the minute (None when nothing was measured)."""
        if self.measured_fraction <= 0:
            return None
        start = self.t_s - self.horizon_s
        return self.gaps[0][1] if self.gaps and self.gaps[0][0] <= start + 1e-6 else start

    def to_dict(self) -> dict:
        """JSON-ready fields of the report's ``rr_60s``."""
        return {
            "rr_bpm": None if self.rr_bpm is None else round(self.rr_bpm, 2),
            "rr_ci_bpm": None if self.rr_ci_bpm is None else round(self.rr_ci_bpm, 2),
            "t_s": round(self.t_s, 3),
            "horizon_s": self.horizon_s,
            "measured_fraction": round(self.measured_fraction, 3),
            "apnea_s": round(self.apnea_s, 1),
            "observed_from_s": self.observed_from_s,
            "gaps": [{"start_s": a, "end_s": b} for a, b in self.gaps],
        }


def minute_rate(
    spans: Iterable[tuple[float, ...]],
    apneas: Iterable[tuple[float, float | None]],
    t_s: float,
    horizon_s: float = MINUTE_S,
    min_fraction: float = MIN_MEASURED_FRACTION,
) -> MinuteRate:
    """The time-weighted rate of ``(t_s - horizon_s, t_s]`` (beyond the paper).

    ``spans`` are the (start, end, rate) of accepted windows, or (start, end, rate,
    rr_ci_bpm); each instant takes the mean rate of the windows covering it, so every
    window weighs by how much of the minute it covers. ``apneas`` are (onset, end or None
    while ongoing): no breaths, whatever a window covering them says. Instants that
    neither covers are gaps, excluded from the mean. The mean of a per-instant rate over
    the minute is its breath count per minute. With the windows' intervals, the rate
    carries its own (``rrmon.breathing.uncertainty.minute_ci``: the windows' combined by
    the share of the minute each gives, and the gaps at up to ``UNSEEN_BPM`` from it).

    Examples
    --------
    >>> m = minute_rate([(0, 15, 12.0), (15, 30, 12.0), (30, 45, 12.0), (45, 60, 18.0)], [], 60)
    >>> m.rr_bpm, m.measured_fraction
    (13.5, 1.0)
    >>> m = minute_rate([(30, 45, 12.0), (45, 60, 12.0)], [(10, 30)], 60)  # 0-10 s unseen
    >>> round(m.rr_bpm, 2), m.apnea_s, m.gaps  # 30 s at 12 and 20 s at 0 over 50 s
    (7.2, 20.0, ((0.0, 10.0),))
    >>> minute_rate([(45, 60, 12.0)], [], 60).rr_bpm is None  # a quarter of the minute
    True
    """
    n = int(round(horizon_s / GRID_S))
    t = t_s - horizon_s + (np.arange(n) + 0.5) * GRID_S
    total = np.zeros(n)
    count = np.zeros(n)
    spans = list(spans)
    masks = []
    for start, end, rr, *_ in spans:
        inside = (t > start) & (t < end)
        total[inside] += rr
        count[inside] += 1
        masks.append(inside)
    apnea = np.zeros(n, dtype=bool)
    for start, end in apneas:
        apnea |= (t > start) & (t < (t_s if end is None else end))
    measured = apnea | (count > 0)
    rate = np.where(apnea, 0.0, total / np.maximum(count, 1))
    fraction = float(measured.mean())
    rr = float(rate[measured].mean()) if fraction >= min_fraction and measured.any() else None
    edges = np.flatnonzero(np.diff(np.r_[0, (~measured).astype(np.int8), 0]))
    gaps = tuple(
        (round(float(t[a] - GRID_S / 2), 3), round(float(t[b - 1] + GRID_S / 2), 3))
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    )
    apnea_s = round(float(apnea.sum() * GRID_S), 3)
    ci = None
    if rr is not None and all(len(s) > 3 and s[3] is not None for s in spans):
        share = np.where(apnea, 0.0, 1.0 / np.maximum(count, 1))  # each window's part
        weights = [float(share[m].sum()) / n for m in masks]
        ci = minute_ci(
            [s[2] for s in spans],
            weights,
            [s[3] for s in spans],
            [(max(s[0], t_s - horizon_s), min(s[1], t_s)) for s in spans],
            measured_fraction=fraction,
            unseen_bpm=UNSEEN_BPM,
        )
    return MinuteRate(rr, t_s, fraction, apnea_s, gaps, horizon_s, ci)


def window_minute_rate(
    windows: Iterable[WindowResult],
    events: Iterable[Event],
    t_s: float,
    horizon_s: float = MINUTE_S,
    offset_s: float = 0.0,
) -> MinuteRate:
    """``minute_rate`` of accepted ``windows`` and apnea ``events`` (engine clock plus
    ``offset_s``) for the minute ending at ``t_s``."""
    spans = [
        (w.start_s + offset_s, w.end_s + offset_s, w.rr_bpm, w.rr_ci_bpm)
        for w in windows
        if w.accepted and w.rr_bpm is not None
    ]
    apneas = [
        (e.start_s + offset_s, None if e.end_s is None else e.end_s + offset_s)
        for e in events
        if e.type == "apnea"
    ]
    return minute_rate(spans, apneas, t_s, horizon_s)


def rate_status(rr: float | None, rr_ci: float | None, tolerance_bpm: float) -> str | None:
    """``ok`` where the rate ``rr`` has a 90 % half-width ``rr_ci`` within
    ``tolerance_bpm``, ``uncertain`` where it has a wider one or none, None without a rate
    (issue 31, item 3; ``decide_status`` and the last minute's ``rr_60s_status``).

    >>> rate_status(14.0, 1.2, 2.0), rate_status(14.0, 2.7, 2.0), rate_status(None, None, 2.0)
    ('ok', 'uncertain', None)
    """
    if rr is None:
        return None
    return "ok" if rr_ci is not None and rr_ci <= tolerance_bpm else UNCERTAIN


def decide_status(
    windows: Sequence[WindowResult],
    rr: float | None,
    *,
    subject_found: bool,
    failure_stage: str | None = None,
    source_lost: bool = False,
    rr_ci: float | None = None,
    tolerance_bpm: float | None = None,
) -> str:
    """The status for ``windows`` and their aggregate ``rr``, in order of precedence.

    The report passes every window of a run and its rate; the monitor the latest window
    and the rolling rate. ``subject_found``: a chest ROI was found; ``failure_stage``:
    where the pose stage failed before one was (``pose_detection`` or
    ``keypoint_alignment``). With a ``tolerance_bpm`` a rate is ``ok`` only where its
    90 % half-width ``rr_ci`` is within it, else ``uncertain`` (the rate and its interval
    are still reported; no interval is no certainty). Without one, every rate is ``ok``
    (the paper's rule).

    Examples
    --------
    >>> from rrmon.breathing.window import WindowResult
    >>> w = WindowResult(0, 0.0, 15.0, True, 15.0, 0.5, 0.3, 5, 0.5, 1, "", "", 15)
    >>> decide_status([w], 15.0, subject_found=True, rr_ci=1.2, tolerance_bpm=2.0)
    'ok'
    >>> decide_status([w], 15.0, subject_found=True, rr_ci=4.6, tolerance_bpm=2.0)
    'uncertain'
    """
    if source_lost:
        return "source_lost"
    if not windows:
        return "too_short"
    if all(w.reason == Reason.LOW_FRAME_RATE for w in windows):
        return "low_frame_rate"  # below window.min_fps: unusable, no number
    if rr is not None:
        return "ok" if tolerance_bpm is None else rate_status(rr, rr_ci, tolerance_bpm)
    if not subject_found and failure_stage in (None, "pose_detection"):
        return "no_person"
    return "no_reliable_signal"


def window_warnings(windows: Sequence[WindowResult], band_bpm: tuple[float, float]) -> list[str]:
    """Warnings a person must read that only the windows can tell.

    Breathing slower than the band (``below_band``) is a danger sign in itself, and the
    rate it would have shown is its harmonic, so it is never reported as a rate. A
    ``below_band`` window is no sign of it where an accepted window sharing more than half
    its seconds (its neighbour 5 s before or after) measured breathing in the band: those
    seconds breathed at that rate (the one window's spectrum was fooled by sway or drift).
    Over the simulator's tune and held-out videos (four seeds of every cell), 9 of the 30
    videos that warned did so only from such windows, among them subjects breathing 16,
    20 and 32 BPM whose sessions were ``ok``.

    Examples
    --------
    >>> from rrmon.breathing.result import WindowResult
    >>> def w(i, rr, reason=""):
    ...     return WindowResult(i, 5.0 * i, 5.0 * i + 15, rr is not None, rr, 0.5, 0.3, 5,
    ...                         0.5, 1, "", reason, 10)
    >>> window_warnings([w(0, 32.0), w(1, None, "below_band"), w(2, 31.5)], (8, 35))
    []
    >>> window_warnings([w(0, None, "sqi"), w(1, None, "below_band")], (8, 35))[0][:31]
    'breathing slower than 8 BPM, th'
    """
    slow = [w for w in windows if w.reason == Reason.BELOW_BAND and not _contradicted(w, windows)]
    if not slow:
        return []
    return [
        f"breathing slower than {band_bpm[0]:g} BPM, the band measured, in {len(slow)} "
        "window(s): no rate given (its harmonic would pass for one); check the casualty"
    ]


MOSTLY = 0.5  # of a window's span inside an apnea: its rate is the hold's, not breathing's


def _contradicted(w: WindowResult, windows: Sequence[WindowResult]) -> bool:
    """Whether an accepted window with a rate shares more than ``MOSTLY`` of ``w``'s span."""
    span = w.end_s - w.start_s
    return any(
        o.accepted
        and o.rr_bpm is not None
        and min(o.end_s, w.end_s) - max(o.start_s, w.start_s) > MOSTLY * span
        for o in windows
    )


def _apnea_share(w: WindowResult, apneas: Sequence[tuple[float, float]]) -> float:
    """The share of ``w``'s span inside the (onset, end) ``apneas``."""
    span = w.end_s - w.start_s
    inside = sum(max(0.0, min(w.end_s, b) - max(w.start_s, a)) for a, b in apneas)
    return inside / span if span > 0 else 0.0


def _without(span: tuple[float, float], apneas: Sequence[tuple[float, float]]) -> list:
    """The parts of ``span`` outside every apnea."""
    pieces = [span]
    for a, b in apneas:
        pieces = [q for lo, hi in pieces for q in ((lo, min(hi, a)), (max(lo, b), hi))]
        pieces = [(lo, hi) for lo, hi in pieces if hi - lo > 1e-9]
    return pieces


CONFIRMING_WINDOWS = 2.0  # a phase is ok only over this many independent windows' time


def phases(
    windows: Sequence[WindowResult],
    tolerance: float = 0.15,
    events: Sequence[Event] = (),
    ok_tolerance_bpm: float = 2.0,
) -> list[dict]:
    """Spans of consistent breathing, none overlapping another or an apnea (beyond the paper).

    The paper's single SQI-weighted median mixes a protocol's normal and deep breathing. A
    phase is a run of consecutive accepted windows; it ends at a rejected window, at a
    window more than ``MOSTLY`` inside an apnea of ``events`` (its rate is mostly the
    hold's), or where a window's rate departs from the run's median by more than
    ``tolerance`` (relative) and 1 BPM. The windows overlap (15 s every 5 s), so two runs'
    spans would too: their boundary is put midway through the overlap; and a span stops at
    an apnea's edges (an apnea has no breaths, whatever a window over it says, as in
    ``minute_rate``), a span an apnea splits giving one phase per part. Each phase is
    ``{start_s, end_s, rr_bpm, windows}``: its run's SQI-weighted median rate and the
    number of the run's windows over it; a span left with nothing is dropped. Like every
    rate, a phase's carries its 90 % half-width ``rr_ci_bpm``: its run's window intervals
    combined (``rrmon.breathing.uncertainty.combine``: their typical interval over the
    square root of the independent windows, never narrower than their spread), and a
    ``status`` (``rate_status``: ``ok`` within ``ok_tolerance_bpm``, else ``uncertain``).
    A phase covers its span by its own windows, so no unseen time widens it; but a phase
    whose windows cover less than two windows' length (``CONFIRMING_WINDOWS``
    independent windows, ``rrmon.breathing.uncertainty.independent_windows``: overlapping
    windows share their samples and their errors), 30 s with 15 s windows, is
    ``uncertain`` whatever its interval. A medic counts breaths for 30 s at least (30 s
    doubled; NEWS2, Royal College of Physicians 2017, asks for a full minute), and a
    shorter span is no independent second measurement: a lone window between phases is
    where a harmonic the cross-window check had nothing to correct against shows, and two
    neighbours sharing 10 s share the sway that made a rate at the band's lower edge.
    Measured by benchmarks/intervals.py (its phases table): on the held-out split, one
    ``ok`` phase in 79 was more than 2 BPM off under a two-window rule, none in 29 under
    this one.

    Examples
    --------
    >>> from rrmon.breathing.window import WindowResult
    >>> def w(i, rr):
    ...     acc = rr is not None
    ...     return WindowResult(i, 5.0 * i, 5.0 * i + 15, acc, rr, 0.5, 0.3, 5, 0.5, 1, "", "", 15)
    >>> [p["rr_bpm"] for p in phases([w(0, 15.0), w(1, 15.4), w(2, None), w(3, 9.0), w(4, 9.2)])]
    [15.2, 9.1]
    >>> [(p["start_s"], p["end_s"]) for p in phases([w(0, 15.0), w(1, 15.4), w(2, 9.0)])]
    [(0.0, 15.0), (15.0, 25.0)]
    """
    apneas = [
        (e.start_s, float("inf") if e.end_s is None else e.end_s)
        for e in events
        if e.type == "apnea"
    ]
    runs: list[list[WindowResult]] = [[]]
    for w in windows:
        if not (w.accepted and w.rr_bpm is not None) or _apnea_share(w, apneas) > MOSTLY:
            runs.append([])
            continue
        run = runs[-1]
        if run:
            ref = float(np.median([r.rr_bpm for r in run]))
            if abs(w.rr_bpm - ref) > max(tolerance * ref, 1.0):
                runs.append(run := [])
        run.append(w)
    runs = [r for r in runs if r]
    spans = [[r[0].start_s, r[-1].end_s] for r in runs]
    for a, b in zip(spans, spans[1:], strict=False):
        if a[1] > b[0]:  # overlapping windows: the boundary midway through the overlap
            a[1] = b[0] = (a[1] + b[0]) / 2.0
    out: list[dict] = []
    for run, (start, end) in zip(runs, spans, strict=True):
        rr = aggregate_rr(run)
        own = [(w.start_s, w.end_s) for w in run]
        rates = [w.rr_bpm for w in run if w.rr_bpm is not None]
        ci = combine(rr, rates, [w.sqi for w in run], [w.rr_ci_bpm for w in run], own)
        length = float(np.median([b - a for a, b in own]))
        confirmed = independent_windows(own, length) >= CONFIRMING_WINDOWS
        for lo, hi in _without((start, end), apneas):
            out.append(
                {
                    "start_s": round(lo, 3),
                    "end_s": round(hi, 3),
                    "rr_bpm": None if rr is None else round(rr, 2),
                    "rr_ci_bpm": None if ci is None else round(ci, 2),
                    "status": rate_status(rr, ci if confirmed else None, ok_tolerance_bpm),
                    "windows": sum(1 for w in run if w.start_s < hi and w.end_s > lo),
                }
            )
    return out


VERDICT_WINDOWS = 3  # the last windows the breathing verdict looks back over


def verdict_of(breathing: Sequence[str], apnea_ongoing: bool) -> str:
    """The breathing verdict from the windows' own (``breathing`` of each, oldest first)
    and whether an apnea is still going on: the rule of ``breathing_verdict``, on plain
    values, so the live board and the report give the same verdict.

    Examples
    --------
    >>> verdict_of(["present", "unknown", "unknown"], False), verdict_of(["present"], True)
    ('present', 'absent')
    >>> verdict_of(["absent", "unknown", "unknown", "unknown"], False)
    'unknown'
    """
    if apnea_ongoing:
        return ABSENT
    for b in reversed(breathing[-VERDICT_WINDOWS:]):
        if b != UNKNOWN:
            return b
    return UNKNOWN


def breathing_verdict(windows: Sequence[WindowResult], events: Sequence[Event]) -> str:
    """Is the person breathing at the end of the run? ``present``, ``absent`` or ``unknown``.

    ``absent`` when an apnea is still going on or the latest judged window saw no
    breathing above the noise floor; ``present`` when it saw breathing; ``unknown`` when
    the last few windows could not be judged (occlusion, too far, too dark, no subject).
    """
    ongoing = any(e.type == "apnea" and e.end_s is None for e in events)
    return verdict_of([w.breathing for w in windows[-VERDICT_WINDOWS:]], ongoing)


class WindowLog:
    """Every window and breathing event of one subject in a run, for the report and figures.

    The figure traces of all but the last ``keep_traces`` windows are dropped (None keeps
    them all), so a session of hours holds the windows' numbers, not their signals.
    """

    def __init__(self, keep_traces: int | None = None) -> None:
        self.windows: list[WindowResult] = []
        self.keep_traces = keep_traces
        self._events: dict[tuple[int | None, int], Event] = {}
        # heart-rate windows (``rrmon.pulse``), by person (None: the single subject)
        self.pulse: dict[int | None, list[PulseWindow]] = {}

    @property
    def events(self) -> list[Event]:
        """Each event in its latest state (ongoing ones with ``end_s`` None), by onset."""
        return sorted(self._events.values(), key=lambda e: e.start_s)

    def person_ids(self) -> list[int]:
        """The identities of the people whose windows are logged (``--people all``)."""
        return sorted({w.person_id for w in self.windows if w.person_id is not None})

    def for_person(self, person_id: int | None) -> WindowLog:
        """The windows and events of one person (None: the single subject's)."""
        sub = WindowLog(self.keep_traces)
        sub.windows = [w for w in self.windows if w.person_id == person_id]
        sub._events = {k: e for k, e in self._events.items() if k[0] == person_id}
        if person_id in self.pulse:
            sub.pulse = {person_id: self.pulse[person_id]}
        return sub

    def add_pulse(self, person_id: int | None, w: PulseWindow) -> None:
        """Log one heart-rate window of a person (None: the single subject)."""
        self.pulse.setdefault(person_id, []).append(w)

    def pulse_windows(self, person_id: int | None = None) -> list[PulseWindow]:
        """The heart-rate windows of one person (None: the single subject's), in time
        order."""
        return self.pulse.get(person_id, [])

    @property
    def breathing(self) -> str:
        """The breathing verdict at the end of the run (``breathing_verdict``)."""
        return breathing_verdict(self.windows, self.events)

    def add(self, w: WindowResult) -> None:
        """Log one window and the events it changed."""
        for e in w.events:
            self._events[(w.person_id, e.id)] = e
        self.windows.append(w)
        k = self.keep_traces
        if k is not None and len(self.windows) > k:
            old = self.windows[-k - 1]
            if old.trace_t.size:
                self.windows[-k - 1] = old.without_trace()

    @property
    def rr_bpm(self) -> float | None:
        """The run's rate: the SQI-weighted median of its accepted windows."""
        return aggregate_rr(self.windows)

    @property
    def rr_ci_bpm(self) -> float | None:
        """The 90 % half-width of the run's rate (``aggregate_ci``)."""
        return aggregate_ci(self.windows, self.rr_bpm, self.events)

    @property
    def valid_fraction(self) -> float:
        """Share of the run's windows accepted with a rate."""
        return valid_fraction(self.windows)

    def minute_rate(self, horizon_s: float = MINUTE_S) -> MinuteRate | None:
        """The rate of the run's last minute (``minute_rate``); None without windows."""
        if not self.windows:
            return None
        return window_minute_rate(self.windows, self.events, self.windows[-1].end_s, horizon_s)
