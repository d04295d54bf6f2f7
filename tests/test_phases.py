"""The report's ``phases``: spans of consistent breathing that overlap neither each other nor
an apnea (issue 33, item 21)."""

from __future__ import annotations

import dataclasses

from hypothesis import given
from hypothesis import strategies as st

from rrmon.breathing.aggregate import phases
from rrmon.breathing.presence import Event
from rrmon.breathing.result import WindowResult


def _window(i: int, rr: float | None, sqi: float = 0.5, start: float = 2.0) -> WindowResult:
    s = start + 5.0 * i  # 15 s windows every 5 s, as the engine steps them
    return WindowResult(i, s, s + 15.0, rr is not None, rr, sqi, 0.3, 5, 0.5, 1, "", "", 15)


# the demo's windows (rrmon demo, seed 7): normal 0–30 s, hold 30–50 s, deep 50–70 s
DEMO_RATES = (16.7, 16.6, 17.4, 16.8, 13.4, None, None, None, None, 8.9, None)
DEMO_SQI = (0.57, 0.54, 0.61, 0.43, 0.31, 0.80, 0.73, 0.25, 0.50, 0.34, 0.25)
DEMO_APNEA = Event(1, "apnea", 28.5, 46.5, 1.0, 0.9)


def _demo() -> list[WindowResult]:
    return [_window(i, r, q) for i, (r, q) in enumerate(zip(DEMO_RATES, DEMO_SQI, strict=True))]


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    return min(a[1], b[1]) - max(a[0], b[0])


def test_the_demos_phases_are_normal_then_deep_breathing_around_the_hold() -> None:
    got = phases(_demo(), events=[DEMO_APNEA])
    # before: 2–32 s 16.7 BPM, 22–37 s 13.4 BPM (a window mostly in the hold), 47–62 s
    assert [(p["start_s"], p["end_s"], p["rr_bpm"]) for p in got] == [
        (2.0, 28.5, 16.7),
        (47.0, 62.0, 8.9),
    ]
    assert [p["windows"] for p in got] == [4, 1]


def test_two_runs_split_by_a_rate_change_meet_midway_through_their_overlap() -> None:
    windows = [_window(0, 15.0), _window(1, 15.2), _window(2, 9.0), _window(3, 9.1)]
    got = phases(windows)
    # runs 2–22 s and 12–32 s overlap by 10 s: they meet at 17 s
    assert [(p["start_s"], p["end_s"]) for p in got] == [(2.0, 17.0), (17.0, 32.0)]
    assert [p["rr_bpm"] for p in got] == [15.1, 9.05]


def test_a_short_apnea_inside_a_run_splits_its_span() -> None:
    windows = [_window(i, 15.0) for i in range(6)]  # 2–42 s
    got = phases(windows, events=[Event(1, "apnea", 20.0, 24.0, 1.0, 0.9)])
    assert [(p["start_s"], p["end_s"]) for p in got] == [(2.0, 20.0), (24.0, 42.0)]
    assert all(p["rr_bpm"] == 15.0 for p in got)


def test_an_ongoing_apnea_ends_the_phases() -> None:
    windows = [_window(i, 15.0) for i in range(4)]  # 2–32 s
    got = phases(windows, events=[Event(1, "apnea", 25.0, None, 1.0, 0.9)])
    assert [(p["start_s"], p["end_s"]) for p in got] == [(2.0, 25.0)]


def test_a_hypopnea_is_breathing_and_cuts_nothing() -> None:
    windows = [_window(i, 15.0) for i in range(4)]
    got = phases(windows, events=[Event(1, "hypopnea", 10.0, 20.0, 0.5, 0.9)])
    assert [(p["start_s"], p["end_s"]) for p in got] == [(2.0, 32.0)]


def _with_ci(w: WindowResult, ci: float) -> WindowResult:
    return dataclasses.replace(w, rr_ci_bpm=ci)


def test_every_phase_carries_an_interval_and_a_status() -> None:
    # 2–32 s at 15 BPM (four windows, each ±0.8), then one window at 9 BPM (±0.8)
    windows = [_with_ci(_window(i, 15.0 + 0.1 * i), 0.8) for i in range(4)]
    windows.append(_with_ci(_window(4, 9.0), 0.8))
    first, second = phases(windows)
    # four windows over 30 s are two independent ones: 0.8 / √2, above their spread
    assert first["rr_ci_bpm"] == 0.57 and first["status"] == "ok"
    # one window: its own interval, but a lone window's rate is not yet confirmed
    assert second["rr_ci_bpm"] == 0.8 and second["status"] == "uncertain"


def test_two_overlapping_windows_are_not_yet_two_measurements() -> None:
    # 2–22 s: the two windows share 10 of their 15 s, and the sway or drift in them
    two = [_with_ci(_window(i, 10.2), 0.6) for i in range(2)]
    assert phases(two)[0]["status"] == "uncertain"
    # 2–32 s: two windows' length of samples, an independent second measurement
    four = [_with_ci(_window(i, 10.2), 0.6) for i in range(4)]
    assert phases(four)[0]["status"] == "ok"


def test_a_phase_wider_than_the_tolerance_is_uncertain() -> None:
    windows = [_with_ci(_window(i, 15.0), 3.5) for i in range(4)]  # 3.5 / √2 = 2.47
    assert phases(windows)[0]["rr_ci_bpm"] == 2.47
    assert phases(windows)[0]["status"] == "uncertain"  # the default 2 BPM
    assert phases(windows, ok_tolerance_bpm=3.0)[0]["status"] == "ok"  # the DTC's 3 BPM


def test_a_phase_without_window_intervals_has_none_and_is_uncertain() -> None:
    (only,) = phases([_window(i, 15.0) for i in range(3)])
    assert only["rr_ci_bpm"] is None and only["status"] == "uncertain"


rates = st.one_of(st.none(), st.floats(6.0, 40.0))


@given(
    st.lists(rates, min_size=1, max_size=30),
    st.lists(st.tuples(st.floats(0.0, 160.0), st.floats(10.0, 40.0)), max_size=3),
)
def test_no_two_phases_overlap_and_none_overlaps_an_apnea(
    rr: list[float | None], holds: list[tuple[float, float]]
) -> None:
    windows = [_window(i, r) for i, r in enumerate(rr)]
    events = [Event(k, "apnea", a, a + d, 1.0, 0.9) for k, (a, d) in enumerate(holds)]
    spans = [(p["start_s"], p["end_s"]) for p in phases(windows, events=events)]
    assert all(a < b for a, b in spans)
    assert all(_overlap(x, y) <= 1e-3 for i, x in enumerate(spans) for y in spans[i + 1 :])
    assert all(_overlap(x, (e.start_s, e.end_s)) <= 1e-3 for x in spans for e in events)
    assert spans == sorted(spans)
