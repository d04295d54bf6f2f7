"""Cameras and streams: loss, back-off, reconnection and clocks, on a fake capture."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from rrmon.errors import InputError, UsageError
from rrmon.sources import SourceEvent, open_source
from rrmon.sources.camera import CameraSource, backoff_delays


class FakeCapture:
    """A stream that plays ``frames`` frames at 10 fps of stream time, then fails."""

    def __init__(self, frames: int, start_ms: float = 0.0, opens: bool = True) -> None:
        self.left, self.pos_ms, self.opens = frames, start_ms - 100.0, opens
        self.released = False

    def isOpened(self) -> bool:  # noqa: N802
        return self.opens

    def read(self) -> tuple[bool, np.ndarray | None]:
        if self.left <= 0:
            return False, None
        self.left -= 1
        self.pos_ms += 100.0
        return True, np.full((8, 8, 3), (10, 20, 30), np.uint8)

    def get(self, _prop: int) -> float:
        return self.pos_ms

    def release(self) -> None:
        self.released = True


def _camera(captures: Iterator[FakeCapture], retries: int | None = 3) -> tuple[CameraSource, list]:
    sleeps: list[float] = []
    src = CameraSource(
        "rtsp://robot/stream",
        retries=retries,
        opener=lambda *_: next(captures),
        sleep=sleeps.append,
    )
    return src, sleeps


def test_backoff_doubles_up_to_ten_seconds() -> None:
    it = backoff_delays()
    assert [next(it) for _ in range(7)] == [0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 10.0]


def test_lost_stream_reconnects_and_resumes_with_the_gap_kept() -> None:
    # 5 frames, stall, one failed reopening, then a stream whose clock restarts at 0
    caps = iter([FakeCapture(5), FakeCapture(0, opens=False), FakeCapture(3)])
    src, sleeps = _camera(caps, retries=3)
    events: list[SourceEvent] = []
    src.on_event = events.append
    frames = []
    for frame in src:
        frames.append(frame)
        if len(frames) == 8:
            break
    kinds = [e.kind for e in events]
    assert kinds == ["source_lost", "source_lost", "source_resumed"]
    assert sleeps == [0.5, 1.0]
    assert events[0].t == pytest.approx(0.4)
    t = [f.t for f in frames]
    assert t[4] == pytest.approx(0.4)
    assert t[5] > t[4], "the restarted stream clock is re-based after the last frame"
    assert frames[0].rgb()[0, 0].tolist() == [30, 20, 10], "BGR from OpenCV becomes RGB"


def test_gives_up_after_retries_with_source_ended() -> None:
    caps = iter([FakeCapture(2)] + [FakeCapture(0, opens=False)] * 5)
    src, sleeps = _camera(caps, retries=2)
    events: list[SourceEvent] = []
    src.on_event = events.append
    assert len(list(src)) == 2
    assert [e.kind for e in events] == ["source_lost", "source_lost", "source_ended"]
    assert len(sleeps) == 2
    assert any("source_ended" in w for w in src.warnings)


def test_first_frames_are_replayed_not_lost() -> None:
    src, _ = _camera(iter([FakeCapture(4)]), retries=0)
    assert src.first_frame(1).t == pytest.approx(0.1)
    assert [f.t for f in src] == pytest.approx([0.0, 0.1, 0.2, 0.3])


def test_camera_that_cannot_open_is_an_input_error() -> None:
    with pytest.raises(InputError, match="cannot open"):
        CameraSource("camera:3", opener=lambda *_: FakeCapture(0, opens=False))


def test_missing_device_and_wrong_options() -> None:
    with pytest.raises(InputError, match="no such camera device"):
        open_source("/dev/video97")
    with pytest.raises(UsageError, match="topic"):
        open_source("camera:0", topic="/x")
    with pytest.raises(UsageError, match="width"):
        open_source("rtsp://robot/stream", width=640)


def test_close_ends_a_reconnect_back_off_at_once() -> None:
    """The monitor closes its sources at the end; a reader thread must not retry on."""
    import threading

    caps = iter([FakeCapture(1)] + [FakeCapture(0, opens=False)] * 1000)
    src = CameraSource("rtsp://robot/stream", retries=None, opener=lambda *_: next(caps))
    lost = threading.Event()
    src.on_event = lambda e: lost.set() if e.kind == "source_lost" else None
    reader = threading.Thread(target=lambda: list(src), daemon=True)
    reader.start()
    assert lost.wait(30.0)
    src.close()
    reader.join(30.0)  # generous on a loaded machine; without close it would retry for ever
    assert not reader.is_alive()


def test_arrival_clock_measures_the_rate_and_warns_on_a_wrong_claim(monkeypatch) -> None:
    """20 fps claimed, one frame every 0.1 s of (fake) monotonic time arriving."""
    from rrmon.sources import camera

    now = [100.0]
    monkeypatch.setattr(camera.time, "monotonic", lambda: now[0])

    class Claims20(FakeCapture):
        def read(self):
            now[0] += 0.1
            return super().read()

        def get(self, prop: int) -> float:
            return 20.0 if prop == camera.cv2.CAP_PROP_FPS else super().get(prop)

    src = CameraSource("http://robot/stream.mjpg", retries=0, opener=lambda *_: Claims20(80))
    t = [f.t for f in src]
    assert src.extra["clock"] == "arrival" and src.extra["claimed_fps"] == 20.0
    assert src.extra["measured_fps"] == pytest.approx(10.0)
    assert np.diff(t) == pytest.approx(0.1, abs=1e-6)  # frame times are the arrival times
    assert any("claims 20 fps but frames arrive at 10.0 fps" in w for w in src.warnings)
