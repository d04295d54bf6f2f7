"""The monitor's terminal sink: a live table on a terminal, a line per update as it happens
in a log (issue 33, item 19: into a log, no row until the end, then the last 8 of 11)."""

from __future__ import annotations

import io

from rich.console import Console

from rrmon.sinks.terminal import LiveDisplay, LogLines, terminal_sink, update_line


def _window(k: int, accepted: bool = True) -> dict:
    end = 18.0 + 5.0 * k
    return {
        "kind": "window",
        "t_s": end,
        "window_start_s": end - 15.0,
        "window_end_s": end,
        "sqi": 0.5,
        "spectral_flatness": 0.2,
        "peak_prominence": 6.0,
        "autocorr": 0.6,
        "accepted": accepted,
        "reason": "" if accepted else "peak_prominence",
        "rr_bpm": 15.0 if accepted else None,
        "rolling_rr_bpm": 15.0,
        "rolling_windows": k + 1,
        "horizon_s": 60.0,
        "status": "ok",
        "modality": "rgb",
    }


def test_into_a_log_every_update_is_a_line_at_once() -> None:
    out = io.StringIO()
    console = Console(file=out, force_terminal=False, width=80)  # a line is never wrapped
    sink = terminal_sink(console, "rrmon monitor — v.mp4")
    assert isinstance(sink, LogLines)
    before = out.getvalue().count("\n")
    for k in range(11):
        sink.emit(_window(k, accepted=k != 4))
        assert out.getvalue().count("\n") == before + k + 1  # as it happens, not at the end
    sink.emit({"kind": "event", "t_s": 70.0, "event": "apnea", "detail": "APNEA: no breathing"})
    sink.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "rrmon monitor — v.mp4"
    windows = [line for line in lines if " window " in line]
    assert len(windows) == 11  # every update, not the last 8
    assert windows[0].startswith("t=18.0 s  window 3–18 s  SQI 0.50")
    assert "peak_prominence" in windows[4] and "RR —" in windows[4]
    assert lines[-1] == "t=70.0 s  apnea: APNEA: no breathing"


def test_on_a_terminal_it_is_the_live_table() -> None:
    console = Console(file=io.StringIO(), force_terminal=True, width=120)
    sink = terminal_sink(console, "t")
    try:
        assert isinstance(sink, LiveDisplay)
    finally:
        sink.close()


def test_a_switch_and_a_person_have_their_lines() -> None:
    switch = {"kind": "switch", "t_s": 22.0, "from": "rgb", "to": "nir", "reason": "dark"}
    assert update_line(switch) == "t=22.0 s  switch rgb → nir (dark)"
    assert "  person 2  window 3–18 s" in update_line({**_window(0), "person_id": 2})


def test_a_window_line_carries_the_heart_rate_or_why_not() -> None:
    from rrmon.sinks.terminal import update_line

    base = {"kind": "window", "t_s": 20.0, "window_start_s": 5.0, "window_end_s": 20.0,
            "sqi": 0.57, "spectral_flatness": 0.21, "peak_prominence": 5.25, "autocorr": 0.61,
            "accepted": True, "reason": None, "rr_bpm": 15.0, "rolling_rr_bpm": 15.0,
            "status": "ok", "modality": "rgb"}  # fmt: skip
    assert "HR" not in update_line(base)  # heart rate off
    line = update_line(base | {"hr_status": "ok", "hr_10s_bpm": 71.6, "hr_reason": None})
    assert "rolling 15.0 BPM  HR 72 BPM  ok" in line
    line = update_line(base | {"hr_status": "not_measurable", "hr_10s_bpm": None,
                               "hr_reason": "thermal"})  # fmt: skip
    assert "HR — (thermal)" in line
