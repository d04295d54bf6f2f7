"""Live monitoring pieces: rolling rate over the horizon, pacing, sinks, source loss."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_live_data import ROI, breathing_frames

from rrmon.breathing.aggregate import rolling_rr
from rrmon.breathing.window import WindowResult
from rrmon.commands.inputs import parse_roi
from rrmon.config import Modality, load_profile
from rrmon.frames import ArrayFrame
from rrmon.session.analysis import build_engine
from rrmon.session.live import Monitor, run_monitor
from rrmon.sinks.jsonl import JsonlSink
from rrmon.sources import SourceEvent
from rrmon.sources.multi import MultiSource, Pacer


def _window(end: float, rr: float | None, sqi: float, accepted: bool = True) -> WindowResult:
    e = np.zeros(0)
    return WindowResult(0, end - 15, end, accepted, rr, sqi, 0.1, 5, 0.5, 1, "", "", 30, e, e)


def test_rolling_rr_is_the_weighted_median_of_the_horizon() -> None:
    wins = [(15.0, _window(15, 30.0, 0.9)), (20.0, _window(20, 12.0, 0.5))]
    wins += [(25.0, _window(25, 13.0, 0.6)), (30.0, _window(30, 99.0, 0.9, accepted=False))]
    assert rolling_rr(wins, 30.0, 60.0) == (13.0, 3)  # weight 1.1 of 2.0 is at or below 13
    assert rolling_rr(wins, 24.0, 60.0) == (30.0, 2)  # not windows that end after now
    assert rolling_rr(wins, 30.0, 8.0) == (13.0, 1)  # only the windows ending after 22 s
    assert rolling_rr(wins, 30.0, 1.0) == (None, 0)


def test_paced_releases_frames_at_their_own_time() -> None:
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    items = [(Modality.RGB, ArrayFrame(t, np.zeros((2, 2), np.uint8))) for t in (5.0, 5.5, 6.0)]
    pacer = Pacer(items, clock=lambda: now[0], sleep=sleep)
    out = list(pacer)
    assert len(out) == 3 and slept == pytest.approx([0.5, 0.5]) and pacer.warnings == []


def test_a_replay_the_analysis_falls_behind_drops_frames_rather_than_lagging() -> None:
    """Issue 34: frames more than MAX_LAG_S past their time are dropped and counted, as a
    live camera's would be; the analysis never lags further behind."""
    now = [0.0]
    times = [k / 10 for k in range(40)]  # 4 s at 10 fps
    items = [(Modality.RGB, ArrayFrame(t, np.zeros((2, 2), np.uint8))) for t in times]
    pacer = Pacer(items, clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    lags = []
    for _m, frame in pacer:
        lags.append(now[0] - frame.t)
        now[0] += 0.25  # each frame takes 2.5 frame intervals to analyse
    assert max(lags) <= 1.0 + 0.25 and 0 < len(lags) < len(times)
    assert pacer.dropped[Modality.RGB] == len(times) - len(lags)
    assert "dropped to keep up" in pacer.warnings[0]


def test_jsonl_sink_flushes_each_record(tmp_path: Path) -> None:
    sink = JsonlSink(tmp_path / "u.jsonl")
    sink.emit({"kind": "window", "rr": 1.0})
    assert json.loads((tmp_path / "u.jsonl").read_text()) == {"kind": "window", "rr": 1.0}
    sink.close()


class Collect:
    def __init__(self) -> None:
        self.records: list[dict] = []

    def emit(self, record: dict) -> None:
        self.records.append(record)

    def close(self) -> None:
        pass


class Stopping:
    """A live camera that delivers ``stop_s`` seconds of frames, is lost and gives up."""

    live = True
    expected_frames = None
    name = "camera:fake"

    def __init__(self, stop_s: float) -> None:
        self.stop_s, self.warnings, self.on_event = stop_s, [], None

    def __iter__(self):
        for t, img in breathing_frames(self.stop_s):
            yield ArrayFrame(t, img)
        self.on_event(SourceEvent("source_lost", self.name, t, "no frame", 0.5))
        self.on_event(SourceEvent("source_ended", self.name, t, "gave up"))


def test_source_lost_mid_way_gives_source_lost_and_a_clean_report() -> None:
    profile = load_profile("generic")
    sink = Collect()
    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, parse_roi(ROI)), Modality.RGB, "test", [sink]
    )
    ended = run_monitor(MultiSource({Modality.RGB: Stopping(26.0)}), monitor)
    assert ended == "source_lost"
    windows = [r for r in sink.records if r["kind"] == "window"]
    assert [r["status"] for r in windows] == ["ok", "ok"]
    events = [r for r in sink.records if r["kind"] == "event"]
    assert [e["event"] for e in events] == ["source_lost", "source_ended"]
    assert all(e["status"] == "source_lost" for e in events)
    report = monitor.report("camera:fake", ended)
    assert report["status"] == "source_lost"
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)
    assert report["live"]["ended_by"] == "source_lost" and report["live"]["updates"] == 2
    json.dumps(report, allow_nan=False)


def test_windows_across_a_loss_are_marked_source_lost() -> None:
    profile = load_profile("generic")
    sink = Collect()
    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, parse_roi(ROI)), Modality.RGB, "test", [sink]
    )
    for t, img in breathing_frames(40.0):
        if 20.0 <= t < 23.0:
            if t == 20.0:
                monitor.event(SourceEvent("source_lost", "cam", 19.9, "stalled", 0.5))
            continue
        if t == 23.0:
            monitor.event(SourceEvent("source_resumed", "cam", 23.0, "back"))
        monitor.push(Modality.RGB, ArrayFrame(t, img))
    statuses = [(r["window_end_s"], r["status"]) for r in sink.records if r["kind"] == "window"]
    lost = [end for end, status in statuses if status == "source_lost"]
    assert lost and all(end - 15.0 < 23.0 and end > 19.9 for end in lost)
    assert statuses[-1][1] == "ok"


def test_low_frame_rate_is_reported_unusable() -> None:
    profile = load_profile("generic")
    sink = Collect()
    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, parse_roi(ROI)), Modality.RGB, "test", [sink]
    )
    for t, img in breathing_frames(60.0, fps=4.0):
        monitor.push(Modality.RGB, ArrayFrame(t, img))
    windows = [r for r in sink.records if r["kind"] == "window"]
    assert windows and all(r["status"] == "low_frame_rate" for r in windows)
    assert all(r["rolling_rr_bpm"] is None for r in windows)


class Overlays(Collect):
    """An image sink that takes an overlay every 2 s of session time."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[tuple[float, np.ndarray]] = []

    def wants_image(self, t_s: float) -> bool:
        return not self.images or t_s - self.images[-1][0] >= 2.0

    def image(self, t_s: float, rgb: np.ndarray) -> bool:
        self.images.append((t_s, rgb))
        return True


def test_the_monitor_feeds_a_blurred_roi_overlay_to_image_sinks() -> None:
    profile = load_profile("generic")
    sink = Overlays()
    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, parse_roi(ROI)), Modality.RGB, "test", [sink]
    )
    frames = list(breathing_frames(25.0))
    for t, img in frames:
        monitor.push(Modality.RGB, ArrayFrame(t, img))
    times = [t for t, _ in sink.images]
    assert len(times) >= 10 and min(np.diff(times)) >= 2.0  # paced by the sink
    t_last, overlay = sink.images[-1]
    original = dict(frames)[t_last]
    assert overlay.shape == original.shape and overlay.dtype == np.uint8
    x0, y0, x1, y1 = monitor.segment.engine.subject.roi
    # outside the chest ROI the frame is blurred; the ROI is drawn on, not blurred away
    outside = np.abs(overlay[:y0].astype(int) - original[:y0]).mean()
    assert outside > 1.0
