"""``signals.png`` (issue 33, item 21): no rate claimed inside an apnea's hatching, and the
legend clear of the event labels."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from rrmon.breathing.presence import Event
from rrmon.breathing.result import WindowResult
from rrmon.outputs.figures import LEGEND, signals_figure

APNEA = Event(1, "apnea", 28.5, 46.5, 1.0, 0.9)


def _windows() -> list[WindowResult]:
    """The demo's run: accepted windows whose newest steps end at 17, 22, … 37 s, then the
    hold's rejected ones."""
    out = []
    for i, rr in enumerate((16.7, 16.6, 17.4, 16.8, 13.4, None, None)):
        start = 2.0 + 5.0 * i
        t = (
            np.linspace(start, start + 15.0, 60)
            if i == 0
            else np.linspace(start + 10, start + 15, 20)
        )
        out.append(
            WindowResult(
                i, start, start + 15.0, rr is not None, rr, 0.5, 0.3, 5, 0.5, 1, "", "", 15,
                trace_t=t, trace_y=np.sin(t),
            )
        )  # fmt: skip
    return out


def test_accepted_rates_inside_an_apnea_are_not_drawn_as_rates() -> None:
    fig = signals_figure(_windows(), "demo", 16.7, [APNEA])
    try:
        ax = fig.axes[0]
        solid = [ln.get_xdata()[0] for ln in ax.lines if ln.get_marker() == "v"
                 and ln.get_markerfacecolor() != "none"]  # fmt: skip
        hollow = [ln.get_xdata()[0] for ln in ax.lines if ln.get_marker() == "v"
                  and ln.get_markerfacecolor() == "none"]  # fmt: skip
        assert solid and not any(APNEA.start_s <= x <= APNEA.end_s for x in solid)
        assert hollow == [29.5, 34.5]  # the newest steps 27–32 s and 32–37 s
        labels = {t.get_text() for t in ax.texts}
        assert {"(16.8)", "(13.4)"} <= labels and "16.8" not in labels
    finally:
        plt.close(fig)


def test_the_legend_is_clear_of_the_apnea_label() -> None:
    fig = signals_figure(_windows(), "demo", 16.7, [APNEA])
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        legend = next(t for t in fig.texts if t.get_text() == LEGEND)
        box = legend.get_window_extent(renderer)
        ax = fig.axes[0]
        label = next(t for t in ax.texts if t.get_text() == "apnea")
        assert not box.overlaps(label.get_window_extent(renderer))
        assert not box.overlaps(ax.get_window_extent(renderer))  # below the panel
        assert box.x1 <= fig.bbox.x1 and box.y0 >= 0  # and inside the figure
    finally:
        plt.close(fig)


def test_the_rate_trace_is_shaded_by_its_interval() -> None:
    """Issue 31, item 7: each accepted window's rate ± its 90 % half-width on the rate
    axis, the run's interval and status in the title."""
    import dataclasses

    from matplotlib.collections import PolyCollection

    wins = [dataclasses.replace(w, rr_ci_bpm=0.8) if w.accepted else w for w in _windows()]
    fig = signals_figure(wins, "demo", 16.7, [APNEA], rr_ci_bpm=4.6, status="uncertain")
    try:
        main, rate = fig.axes
        bands = [c for c in rate.collections if isinstance(c, PolyCollection)]
        assert bands, "no interval shaded around the rate trace"
        lo, hi = (
            bands[0].get_paths()[0].vertices[:, 1].min(),
            bands[0].get_paths()[0].vertices[:, 1].max(),
        )
        assert (lo, hi) == pytest.approx((16.7 - 0.8, 16.7 + 0.8))
        assert "RR 16.7 ± 4.6 BPM (uncertain)" in main.get_title()
    finally:
        plt.close(fig)


def _pulse_windows():
    from rrmon.pulse.reasons import PulseReason
    from rrmon.pulse.window import PulseWindow

    out = []
    for k, end in enumerate(range(12, 20)):
        t = np.linspace(end - 1.0, end, 30)
        ok = k % 3 != 0
        out.append(
            PulseWindow(end - 10.0, end, "ok" if ok else "unknown", 72.0 if ok else None, 0.6,
                        4.0, "pos", None if ok else PulseReason.SQI,
                        trace_t=t, trace_y=np.sin(2 * np.pi * 1.2 * t))
        )  # fmt: skip
    return out


def test_the_pulse_trace_is_a_panel_under_the_breathing_trace() -> None:
    from rrmon.outputs.figures import PULSE_LEGEND

    fig = signals_figure(_windows(), "demo", 16.7, [APNEA], pulse=[(_pulse_windows(), 72.0)])
    try:
        breathing, pulse = fig.axes
        assert breathing.get_position().y0 > pulse.get_position().y1  # under it
        assert pulse.get_title() == "pulse  HR 72.0 BPM"
        rated = [ln for ln in pulse.lines if ln.get_marker() == "v"]
        assert len(rated) == 5 and "72" in {t.get_text() for t in pulse.texts}
        # 16 and 17 s: no other rated window 5 s or more away agrees, so they stand alone
        alone = [ln for ln in rated if ln.get_fillstyle() == "none"]
        assert len(alone) == 2 and "(72)" in {t.get_text() for t in pulse.texts}
        assert "sqi" in {t.get_text() for t in pulse.texts}  # a rejected window's reason
        assert {t.get_text() for t in fig.texts} == {LEGEND, PULSE_LEGEND}
    finally:
        plt.close(fig)


def test_without_pulse_windows_there_is_no_pulse_panel() -> None:
    fig = signals_figure(_windows(), "demo", 16.7, [APNEA], pulse=[([], None)])
    try:
        assert len(fig.axes) == 1 and {t.get_text() for t in fig.texts} == {LEGEND}
    finally:
        plt.close(fig)
