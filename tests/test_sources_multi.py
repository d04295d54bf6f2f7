"""Several cameras: merged order, live switching with hysteresis, ROS 2 without rclpy."""

from __future__ import annotations

import _thread
import signal
import sys
import threading
import time

import numpy as np
import pytest
from test_sources_camera import FakeCapture
from typer.testing import CliRunner

from rrmon.config import Modality, load_profile
from rrmon.errors import InputError, UsageError
from rrmon.frames import ArrayFrame
from rrmon.modality import ModalitySwitcher
from rrmon.sources import SourceEvent, open_source
from rrmon.sources.camera import CameraSource
from rrmon.sources.multi import MultiSource

LIMIT_S = 30.0  # generous: these waits end in well under a second on an idle machine


class Recorded:
    live = False
    expected_frames = None

    def __init__(self, name: str, times: list[float]) -> None:
        self.name, self.times, self.warnings = name, times, []

    def __iter__(self):
        return (ArrayFrame(t, np.zeros((4, 4), np.uint8)) for t in self.times)

    def first_frame(self, index: int) -> ArrayFrame:
        return ArrayFrame(self.times[index], np.zeros((4, 4), np.uint8))


class Live(Recorded):
    live = True


def _gray(level: float, t: float = 0.0) -> ArrayFrame:
    return ArrayFrame(t, np.full((4, 4), level, np.uint8))


def test_recordings_are_merged_in_time_order() -> None:
    merged = MultiSource(
        {Modality.RGB: Recorded("a", [0.0, 0.2, 0.4]), Modality.NIR: Recorded("b", [0.1, 0.3])}
    )
    assert [(str(m), f.t) for m, f in merged] == [
        ("rgb", 0.0), ("nir", 0.1), ("rgb", 0.2), ("nir", 0.3), ("rgb", 0.4)
    ]  # fmt: skip


def test_live_sources_are_read_in_threads() -> None:
    merged = MultiSource({Modality.RGB: Live("a", [0.0, 0.1]), Modality.NIR: Live("b", [0.05])})
    assert sorted(f.t for _m, f in merged) == [0.0, 0.05, 0.1]


def test_a_live_source_the_analysis_cannot_follow_loses_frames_not_time() -> None:
    """Issue 34: a realtime source's frame that waited more than MAX_LAG_S is dropped
    and counted; events are never dropped."""
    from rrmon.sources.multi import MAX_LAG_S

    class Camera(Live):
        realtime = True

        def __iter__(self):
            for k in range(200):
                if k == 100:
                    self.on_event(SourceEvent("source_lost", "cam", k / 30, "test"))
                yield ArrayFrame(k / 30, np.zeros((4, 4), np.uint8))

    merged = MultiSource({Modality.RGB: Camera("cam", [])}, queue_frames=8)
    now = [0.0]
    merged._clock = lambda: now[0]
    frames, events = 0, 0
    for _m, item in merged:
        if isinstance(item, SourceEvent):
            events += 1
            continue
        frames += 1
        now[0] += 2 * MAX_LAG_S  # the analysis of each frame outlasts the lag allowed
        time.sleep(0.01)  # the camera's reader fills the queue meanwhile
    assert events == 1 and frames + merged.dropped[Modality.RGB] == 200
    assert merged.dropped[Modality.RGB] > 100 and "dropped to keep up" in merged.warnings[0]
    slow = MultiSource({Modality.RGB: Live("fake", [k / 30 for k in range(50)])})
    slow._clock = lambda: now.__setitem__(0, now[0] + 2 * MAX_LAG_S) or now[0]
    assert len(list(slow)) == 50 and slow.warnings == []  # not realtime: waited for


def _reconnecting_camera() -> CameraSource:
    """A stream that gives one frame, then is lost for good: it backs off and retries for ever."""
    caps = iter([FakeCapture(1)] + [FakeCapture(0, opens=False)] * 1000)
    return CameraSource("rtsp://robot/stream", retries=None, opener=lambda *_: next(caps))


def _readers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("rrmon-read-")]


def test_close_ends_a_session_whose_camera_is_reconnecting() -> None:
    """Issue 25: closing must end the camera's back-off, its reader and the consumer."""
    merged = MultiSource({Modality.RGB: _reconnecting_camera()})
    lost = threading.Event()

    def consume() -> None:
        for _m, item in merged:
            if isinstance(item, SourceEvent) and item.kind == "source_lost":
                lost.set()

    consumer = threading.Thread(target=consume, daemon=True)
    consumer.start()
    assert lost.wait(LIMIT_S)
    merged.close()
    consumer.join(LIMIT_S)
    assert not consumer.is_alive(), "the consumer waits on a session that was closed"
    assert not _readers(), "a reader thread still retries the lost camera"


def test_ctrl_c_reaches_the_consumer_while_the_camera_reconnects() -> None:
    """A Ctrl-C without a signal (as the tests send) is seen between back-off attempts."""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # conftest.py
    merged = MultiSource({Modality.RGB: _reconnecting_camera()})
    lost = threading.Event()
    threading.Thread(
        target=lambda: lost.wait(LIMIT_S) and _thread.interrupt_main(), daemon=True
    ).start()
    deadline = time.monotonic() + LIMIT_S
    with pytest.raises(KeyboardInterrupt):
        for _m, item in merged:
            if isinstance(item, SourceEvent) and item.kind == "source_lost":
                lost.set()
            if time.monotonic() > deadline:
                pytest.fail("no KeyboardInterrupt")
    merged.close()
    assert not _readers()


def test_live_and_recorded_do_not_mix() -> None:
    with pytest.raises(UsageError, match="mix"):
        MultiSource({Modality.RGB: Live("a", []), Modality.NIR: Recorded("b", [])})


def test_light_off_moves_spot_from_rgb_to_nir_once() -> None:
    profile = load_profile("spot")
    sw = ModalitySwitcher(profile, [Modality.RGB, Modality.NIR], Modality.RGB, every_s=1.0)
    levels = [120] * 5 + [30] * 6
    switches = [sw.observe(Modality.RGB, _gray(b), float(t)) for t, b in enumerate(levels)]
    done = [s for s in switches if s is not None]
    assert len(done) == 1 and done[0].target == Modality.NIR
    assert done[0].t == 6.0, "two checks in a row must agree"
    assert sw.current == Modality.NIR


def test_flicker_near_the_threshold_does_not_switch() -> None:
    profile = load_profile("spot")
    sw = ModalitySwitcher(profile, [Modality.RGB, Modality.NIR], Modality.RGB, every_s=1.0)
    for t, b in enumerate([62, 57, 63, 55, 61, 58, 64, 20, 90]):
        assert sw.observe(Modality.RGB, _gray(b), float(t)) is None
    assert sw.switches == []


def test_only_the_probe_camera_is_checked() -> None:
    profile = load_profile("spot")
    sw = ModalitySwitcher(profile, [Modality.RGB, Modality.NIR], Modality.RGB, every_s=0.0)
    for t in range(4):
        assert sw.observe(Modality.NIR, _gray(5), float(t)) is None


def test_ros2_without_rclpy_says_to_source_ros(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rclpy", None)
    with pytest.raises(InputError, match="rclpy cannot be imported.*source"):
        open_source("ros2:/camera/image", ros2_transport="rclpy")
    from rrmon.sinks.ros2 import Ros2Publisher

    with pytest.raises(InputError, match="ROS 2 is not available"):
        Ros2Publisher("/rrmon")


def test_monitor_on_ros2_without_rclpy_exits_3(monkeypatch: pytest.MonkeyPatch) -> None:
    import typer

    from rrmon.commands import monitor
    from rrmon.errors import RrmonError

    monkeypatch.setitem(sys.modules, "rclpy", None)
    app = typer.Typer()
    monitor.register(app)
    app.command("noop")(lambda: None)  # keep "monitor" a sub-command
    args = ["monitor", "ros2:/camera/image", "--ros2-transport", "rclpy", "--roi", "0,0,1,1"]
    result = CliRunner().invoke(app, args)
    assert isinstance(result.exception, RrmonError) and result.exception.exit_code == 3
    assert "source your ros 2 installation" in str(result.exception).lower()
