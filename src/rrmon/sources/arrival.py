"""Burst smoothing: frame times from when frames arrive, at the rate they really come.

A stream without timestamps of its own (MJPEG over HTTP) can only be timed by the
arrival of its frames, and networks deliver frames in bursts: an MJPEG server sending
15 fps as bursts of 5 frames every third of a second gives intervals of a millisecond
inside a burst. Timed naively, a window's median interval says 500–1000 fps, and a
resampling grid at that rate holds millions of rows (issue 24). Recordings made from
such streams keep the bursts in their timestamps.

``ArrivalClock`` gives each frame a time on a straight line through the last
``span_s`` seconds of arrivals: the slope is the least-squares fit of arrival time
against frame count over the last frame of each burst that has ended (a burst: frames
less than half the mean interval apart; the last one waited least to be sent; a steady
camera's every frame is its own burst), and the line is lowered until no frame of the
span lies before it, so a frame is never given a time later than
its arrival (the clock never runs ahead of the wall clock). A steady camera's times
come out as they arrived, less their jitter; a bursty one's come out evenly spaced, one
burst behind. An outage (no frame for ``reset_gap_s``) or a line that falls more than
``max_lag_s`` behind the arrivals starts the fit afresh, so a lost stretch stays a gap
that the engine rejects (``frame_gap``) instead of being spliced over.

``RecordedClock`` applies the same to a recording's own timestamps (a file or bag made
from a bursty stream) once they show a burst, and refuses times no camera could have.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from rrmon.errors import InputError

FASTEST_FPS = 1000.0  # no camera whose frames rrmon analyses records faster
SPAN_S = 8.0  # seconds of arrivals the rate is fitted over
MIN_SPAN_S = 1.0  # ... and at least this much (or MIN_FIT_FRAMES frames) before it is used
MIN_FIT_FRAMES = 64
RESET_GAP_S = 2.0  # no frame for this long: an outage, not a burst
MAX_LAG_S = 3.0  # the line may fall this far behind the arrivals, then it starts afresh
MAX_FIT_FRAMES = 1024  # arrivals held at most (8 s at 128 fps), whatever their times
_TICK = 1e-6  # successive times differ by at least this


class ArrivalClock:
    """Arrival times (seconds, increasing) → evenly spaced frame times; see the module."""

    def __init__(
        self,
        span_s: float = SPAN_S,
        reset_gap_s: float = RESET_GAP_S,
        max_lag_s: float = MAX_LAG_S,
    ) -> None:
        self.span_s = span_s
        self.reset_gap_s = reset_gap_s
        self.max_lag_s = max_lag_s
        self._a: deque[float] = deque(maxlen=MAX_FIT_FRAMES)
        self._i: deque[int] = deque(maxlen=MAX_FIT_FRAMES)
        self._n = 0
        self.t_last: float | None = None
        self.rate: float | None = None  # frames per second of the current fit, if any

    def reset(self) -> None:
        """Forget the arrivals (after a reconnection): the next frame starts a new fit."""
        self._a.clear()
        self._i.clear()
        self.rate = None

    def __call__(self, arrival: float) -> float:
        """The time of a frame that arrived at ``arrival``; never later than it."""
        if self._a and arrival - self._a[-1] > self.reset_gap_s:
            self.reset()
        self._a.append(arrival)
        self._i.append(self._n)
        self._n += 1
        while arrival - self._a[0] > self.span_s:
            self._a.popleft()
            self._i.popleft()
        t = self._fitted(arrival)
        if self.t_last is not None:
            t = max(t, self.t_last + _TICK)
        if t < arrival - self.max_lag_s:
            self.reset()
            self._a.append(arrival)
            self._i.append(self._n - 1)
            t = max(arrival, (self.t_last or arrival) + _TICK)
        self.t_last = t
        return t

    def _fitted(self, arrival: float) -> float:
        """The newest frame's time on the lowered line, or its arrival before a fit."""
        if len(self._a) < 3 or (
            self._a[-1] - self._a[0] < MIN_SPAN_S and len(self._a) < MIN_FIT_FRAMES
        ):
            return arrival
        a = np.fromiter(self._a, dtype=np.float64, count=len(self._a))
        i = np.fromiter(self._i, dtype=np.float64, count=len(self._i))
        # fit the last frame of each burst that has ended: it waited least for sending
        gap = np.diff(a) > 0.5 * (a[-1] - a[0]) / (a.size - 1)
        ends = np.flatnonzero(gap)
        if ends.size < 3:
            return arrival
        fi, fa = i[ends], a[ends]
        di = fi - fi.mean()
        slope = float(np.dot(di, fa - fa.mean()) / np.dot(di, di))
        if not slope > 0.0:
            return arrival
        self.rate = 1.0 / slope
        return min(arrival, float(i[-1] * slope + np.min(a - slope * i)))


class RecordedClock:
    """A recording's frame times as they come, re-timed once they are seen to come in bursts.

    Intervals shorter than a camera's (``1 / FASTEST_FPS``, or repeats) mark a burst;
    from the first one on, times go through an ``ArrivalClock`` fed with the recording's
    own times, and ``MIN_FIT_FRAMES`` frames in a row faster than ``FASTEST_FPS`` are an
    ``InputError`` (the times are not a camera's), ending with ``hint``. A time that goes
    back starts the fit afresh and is passed on as it is (the engine re-bases it).
    ``warn`` receives the notice that the times are re-timed.
    """

    def __init__(self, name: str, warn: Callable[[str], None], hint: str = "") -> None:
        self.name, self.warn, self.hint = name, warn, hint
        self.clock = ArrivalClock()
        self.bursty = False
        self._recent: deque[float] = deque(maxlen=MIN_FIT_FRAMES)

    def __call__(self, t: float) -> float:
        prev = self._recent[-1] if self._recent else None
        if prev is not None and t < prev:
            self.clock = ArrivalClock()
            self._recent.clear()
        elif prev is not None and t - prev < 0.9 / FASTEST_FPS and not self.bursty:
            self.bursty = True
            for earlier in self._recent:  # the fit starts from the frames just before
                self.clock(earlier)
        self._recent.append(t)
        if not self.bursty or (prev is not None and t < prev):
            return t
        smooth = self.clock(t)
        span = t - self._recent[0]
        if len(self._recent) == MIN_FIT_FRAMES and span < (MIN_FIT_FRAMES - 1) / FASTEST_FPS:
            raise InputError(
                f"{self.name}: its timestamps put {MIN_FIT_FRAMES} frames within "
                f"{1000 * span:.1f} ms, closer than any camera records (over "
                f"{FASTEST_FPS:g} fps){self.hint}"
            )
        if self.clock.rate:
            self.warn(
                f"{self.name}: frames come in bursts (under {1000 / FASTEST_FPS:g} ms apart); "
                "they are timed at their rate over seconds"
            )
        return smooth
