"""Live cameras and network streams through OpenCV (paper §III-A: "USB-connected sensors").

``camera:N`` and ``/dev/videoN`` open a V4L2 device (``--width/--height/--fps`` request
a mode); ``rtsp://``, ``http://`` and the other URL schemes of ``rrmon.sources`` open a
stream through OpenCV's FFmpeg backend with open and read timeouts.

Frame times come from the wall clock at capture (``clock="wall"``, the default for
devices, so several cameras share one time axis), from the stream's own timestamps
(``clock="stream"``, the default for RTSP, RTMP and SRT, whose packets carry them), or
from the arrival of each frame (``clock="arrival"``: ``time.monotonic``, anchored to the
wall clock once). Wall and arrival times are read as frames come in, so both pass
through ``rrmon.sources.arrival.ArrivalClock``: frames that arrive in a burst get the
stream's real rate, measured over seconds, never a time later than their arrival.
Arrival is the default for HTTP(S) streams and for MJPEG on any other
transport: MJPEG over HTTP carries no timestamps at all, and OpenCV's position counter
then simply assumes 25 fps, which turned a 10 BPM subject on a 10 fps stream into 25 BPM
(issue 17). A stream clock restarts when the stream is reopened; the source re-bases it
so the time lost while disconnected stays a gap, which the engine then rejects as
``frame_gap`` instead of splicing the two sides together.

Whatever the clock, the rate at which frames arrive is measured (leaving out the first
second after each opening, when buffered frames come in a burst, and outages) and
reported in ``extra`` (``clock``, ``claimed_fps``, ``measured_fps``), which the report
carries; a claimed rate more than 20 % off the measured one is a warning.

A failed read (device unplugged, stream stalled past ``stall_s``) is not the end: the
source emits ``source_lost``, releases the device and reopens it with exponential
back-off (0.5 s doubling to 10 s), then emits ``source_resumed``. After ``retries``
consecutive failed reopenings (None: never give up) it emits ``source_ended`` and stops.
``close`` may be called from another thread than the one iterating (a session's end
while a reader thread reads or backs off): it ends the back-off at once and releases the
device as soon as the read in progress returns (at most ``stall_s``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Literal, Protocol

import cv2
import numpy as np

from rrmon.errors import InputError, UsageError
from rrmon.frames import ArrayFrame, Frame
from rrmon.sources.arrival import ArrivalClock
from rrmon.sources.base import EventHandler, EventKind, SourceEvent
from rrmon.sources.inputs import url_scheme

log = logging.getLogger(__name__)

BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 10.0
Clock = Literal["wall", "stream", "arrival"]
CLOCKS = ("wall", "stream", "arrival")
TIMESTAMPED_SCHEMES = ("rtsp", "rtsps", "rtmp", "srt")  # transports whose packets carry PTS
SETTLE_S = 1.0  # after an opening, frames buffered while it probed arrive in a burst
MEASURE_MIN_S = 5.0  # arrival time needed before the measured rate is compared
RATE_TOLERANCE = 0.2  # a claimed rate this far off the measured one is a warning
_ARRIVAL_ORIGIN = time.time() - time.monotonic()  # monotonic seconds → wall-clock axis


def default_clock(spec: str, fourcc: str = "") -> Clock:
    """The clock a SOURCE is timed by unless one is asked for (see the module docstring)."""
    scheme = url_scheme(spec)
    if not scheme:
        return "wall"
    if scheme in ("http", "https") or (fourcc == "MJPG" and scheme not in TIMESTAMPED_SCHEMES):
        return "arrival"
    return "stream"


def _fourcc(cap: Capture) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC) or 0)
    if code <= 0:
        return ""
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)).strip("\x00 ")


class Capture(Protocol):
    """The part of ``cv2.VideoCapture`` the source uses."""

    def isOpened(self) -> bool: ...  # noqa: N802 (OpenCV's name)

    def read(self) -> tuple[bool, np.ndarray | None]: ...

    def get(self, prop: int) -> float: ...

    def release(self) -> None: ...


Opener = Callable[[str | int, int, list[int]], Capture]


def backoff_delays(first: float = BACKOFF_FIRST_S, cap: float = BACKOFF_MAX_S) -> Iterator[float]:
    """0.5, 1, 2, 4, 8, 10, 10, … seconds between reconnect attempts."""
    delay = first
    while True:
        yield delay
        delay = min(cap, delay * 2.0)


def _target(spec: str) -> tuple[str | int, int, bool]:
    """(what to open, OpenCV backend, whether it is a network stream) for a SOURCE."""
    if spec.startswith("camera:"):
        return int(spec.removeprefix("camera:")), cv2.CAP_V4L2, False
    if spec.startswith("/dev/video"):
        if not Path(spec).exists():
            raise InputError(f"{spec}: no such camera device")
        return spec, cv2.CAP_V4L2, False
    return spec, cv2.CAP_FFMPEG, True


def _open_cv(target: str | int, api: int, params: list[int]) -> Capture:
    return cv2.VideoCapture(target, api, params)


class CameraSource:
    """A V4L2 camera or network stream; iterate to get ``Frame`` objects as they arrive."""

    live = True
    realtime = True  # frames come as they are captured: dropped when late (sources.multi)
    expected_frames = None

    def __init__(
        self,
        spec: str,
        *,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        clock: Clock | None = None,
        retries: int | None = None,
        stall_s: float = 5.0,
        opener: Opener = _open_cv,
        sleep: Callable[[float], object] | None = None,
    ) -> None:
        self.name = spec
        self.warnings: list[str] = []
        self.on_event: EventHandler | None = None
        self._target, self._api, _stream = _target(spec)
        if clock is not None and clock not in CLOCKS:
            raise UsageError(f"{spec}: clock must be one of {', '.join(CLOCKS)}, not '{clock}'")
        self.retries = retries
        self._params = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(stall_s * 1000),
            cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(stall_s * 1000),
        ]  # fmt: skip
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height)):
            if value:
                self._params += [prop, int(value)]
        if fps:
            self._params += [cv2.CAP_PROP_FPS, int(round(fps))]
        self._stopped = threading.Event()  # close(): the session is over, stop reconnecting
        self._stall_s = stall_s
        self._device = threading.Lock()  # held while the capture is read, opened or released
        self._opener = opener
        self._sleep = sleep or self._stopped.wait  # a back-off that close() cuts short
        self._cap = self._open()
        if self._cap is None:
            raise InputError(f"{spec}: cannot open the camera or stream (connected? permitted?)")
        self.clock: Clock = clock or default_clock(spec, _fourcc(self._cap))
        claimed = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.claimed_fps = claimed if 0.0 < claimed <= 1000.0 else None
        self.extra: dict[str, object] = {
            "clock": self.clock,
            "claimed_fps": self.claimed_fps,
            "measured_fps": None,
        }
        self._opened_at = time.monotonic()
        self._arrived: float | None = None  # monotonic time of the previous frame
        self._n_intervals, self._sum_dt = 0, 0.0
        self._rate_checked = False
        self._smooth = ArrivalClock()
        self._pending: list[Frame] = []
        self._t_last: float | None = None
        self._offset = 0.0  # stream clock → continuous session clock
        self._rebase = False
        self._lost_wall: float | None = None  # monotonic time of the current outage's start
        self._failures = 0
        self._delays = backoff_delays()

    def _open(self) -> Capture | None:
        cap = self._opener(self._target, self._api, self._params)
        if cap.isOpened():
            self._opened_at = time.monotonic()
            return cap
        cap.release()
        return None

    def _emit(self, kind: EventKind, detail: str, retry_in_s: float | None = None) -> None:
        event = SourceEvent(kind, self.name, self._t_last, detail, retry_in_s)
        log.warning("%s: %s (%s)", self.name, kind, detail)
        if kind != "source_resumed":
            self.warnings.append(f"{self.name}: {kind} at t={self._t_last}: {detail}")
        if self.on_event is not None:
            self.on_event(event)

    def _measure(self, now: float) -> None:
        """Count the interval since the previous frame into the measured arrival rate."""
        prev, self._arrived = self._arrived, now
        if prev is None or now - self._opened_at < SETTLE_S or now - prev > 1.0:
            return  # the burst after an opening, or an outage: not the stream's rate
        self._n_intervals += 1
        self._sum_dt += now - prev
        if self._sum_dt < MEASURE_MIN_S:
            return
        measured = self._n_intervals / self._sum_dt
        self.extra["measured_fps"] = round(measured, 2)
        claimed = self.claimed_fps
        if self._rate_checked or claimed is None:
            return
        self._rate_checked = True
        if abs(claimed - measured) > RATE_TOLERANCE * measured:
            how = "timed by their arrival" if self.clock != "stream" else "its timestamps are used"
            msg = (
                f"{self.name}: the source claims {claimed:g} fps but frames arrive at "
                f"{measured:.1f} fps; {how}"
            )
            log.warning(msg)
            self.warnings.append(msg)

    def _time(self, cap: Capture) -> float:
        now = time.monotonic()
        self._measure(now)
        if self.clock == "wall":
            return self._smoothed(now) + (time.time() - now)
        if self.clock == "arrival":
            return self._smoothed(now) + _ARRIVAL_ORIGIN
        t = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        if self._rebase and self._t_last is not None and self._lost_wall is not None:
            self._offset = self._t_last + (time.monotonic() - self._lost_wall) - t
        self._rebase = False
        return t + self._offset

    def _smoothed(self, now: float) -> float:
        """``now`` through the burst-smoothing clock, which starts afresh after an outage."""
        if self._lost_wall is not None:
            self._smooth.reset()
        return self._smooth(now)

    def _read(self) -> Frame | None:
        with self._device:
            if self._cap is None:
                return None
            ok, image = self._cap.read()
            if not ok or image is None:
                return None
            t = self._time(self._cap)
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        return ArrayFrame(t, image)

    def _reconnect(self) -> bool:
        """Reopen with back-off; False once ``retries`` attempts in a row have failed."""
        self._release()
        if self._stopped.is_set():  # closed by its owner: not a lost source
            return False
        if self._lost_wall is None:
            self._lost_wall = time.monotonic()
            self._rebase = True
        while True:
            self._failures += 1
            if self.retries is not None and self._failures > self.retries:
                self._emit("source_ended", f"gave up after {self.retries} reconnect attempts")
                return False
            delay = next(self._delays)
            self._emit("source_lost", f"no frame; reconnect attempt {self._failures}", delay)
            self._sleep(delay)
            with self._device:
                if self._stopped.is_set():  # closed while waiting: the session has ended
                    return False
                self._cap = self._open()
            if self._cap is not None:
                return True

    def _resumed(self) -> None:
        assert self._lost_wall is not None
        gap = time.monotonic() - self._lost_wall
        self._lost_wall, self._failures, self._delays = None, 0, backoff_delays()
        self._emit("source_resumed", f"frames again after {gap:.1f} s")

    def __iter__(self) -> Iterator[Frame]:
        try:
            while not self._stopped.is_set():
                frame = self._pending.pop(0) if self._pending else self._read()
                if frame is None:
                    if not self._reconnect():
                        return
                    continue
                self._t_last = frame.t
                if self._lost_wall is not None:
                    self._resumed()
                yield frame
        finally:
            self.close()

    def first_frame(self, index: int) -> Frame:
        """Read ``index + 1`` live frames and return the last (they are replayed, not lost)."""
        while len(self._pending) <= index:
            frame = self._read() if self._cap is not None else None
            if frame is None:
                raise InputError(f"{self.name}: no frame from the camera or stream")
            self._pending.append(frame)
        return self._pending[index]

    def close(self) -> None:
        """Stop any reconnecting (a reader thread's back-off too) and release the device.

        The device is released once a read in progress on another thread returns; if that
        takes longer than ``stall_s`` (+1 s), the reading thread releases it on its way out.
        """
        self._stopped.set()
        if self._device.acquire(timeout=self._stall_s + 1.0):
            try:
                self._release_now()
            finally:
                self._device.release()

    def _release(self) -> None:
        with self._device:
            self._release_now()

    def _release_now(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
