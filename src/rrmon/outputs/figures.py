"""Figures: the band-passed signal with SQI-rejected windows (paper Fig. "signals"), under
it the pulse (issue 32) with its rejected windows, and the ROI overlay (keypoints, chest
ROI, 64 grid blocks).

Privacy: images of people are written with faces blurred unless ``blur=False``
(``--no-blur``; how, in ``rrmon.outputs.overlay``). Which people and regions apply is decided by
``rrmon.outputs.files``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import cv2  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rrmon.breathing.presence import Event  # noqa: E402
from rrmon.breathing.window import WindowResult  # noqa: E402
from rrmon.outputs.atomic import atomic_path  # noqa: E402
from rrmon.pulse.aggregate import corroborated  # noqa: E402
from rrmon.pulse.window import PulseWindow  # noqa: E402

PulseRow = Sequence[PulseWindow] | None  # a panel's heart-rate windows (None: no panel)


def draw_signal_panel(
    ax: plt.Axes,
    windows: Sequence[WindowResult],
    title: str = "",
    rr_bpm: float | None = None,
    events: Sequence[Event] = (),
    rr_ci_bpm: float | None = None,
    status: str | None = None,
) -> None:
    """The breathing signal over time in its own units; rejected windows shaded red.

    The trace is each window's newest step of the breathing signal (the sign-aligned
    mean of its reference blocks, band-passed, in block intensity), so a breath-hold is
    visibly flat and each stretch and its shading belong to exactly one window. Accepted
    windows are marked with their rate; apneas (hatched, purple) and hypopneas (orange)
    are shaded over their duration. An accepted window whose stretch lies inside an
    apnea is marked hollow and grey, its rate in brackets: the apnea has no breaths
    whatever a window over it says (as ``rr_60s`` counts it), so no rate is claimed
    inside the hatching.

    On a second axis (right, BPM) the rate trace: each accepted window's rate over its
    stretch, shaded by its 90 % interval ``rr ± rr_ci_bpm`` (issue 31, item 7); the run's
    rate ``rr_bpm ± rr_ci_bpm`` as a dashed line in a light band, and in the title with
    its ``status`` where that is not ``ok`` (``uncertain``: wider than the tolerance).
    """
    traces = [(w.trace_t, w.trace_y) for w in windows if w.trace_t.size]
    top = 1.0
    if traces:
        t = np.concatenate([a for a, _ in traces])
        y = np.concatenate([b for _, b in traces])
        ax.plot(t, y, lw=0.8, color="tab:blue")
        top = max(float(np.percentile(np.abs(y), 99.5)) * 1.15, 1e-6)
    end = max((w.end_s for w in windows), default=0.0)
    apneas = [
        (e.start_s, e.end_s if e.end_s is not None else end) for e in events if e.type == "apnea"
    ]
    for w in windows:
        # the stretch of the trace this window contributed (its newest step; all of it
        # for the first), so overlapping windows do not paint over each other
        lo, hi = (w.trace_t[0], w.trace_t[-1]) if w.trace_t.size else (w.start_s, w.end_s)
        if not w.accepted:
            ax.axvspan(lo, hi, color="red", alpha=0.15, lw=0)
        elif w.rr_bpm is not None:
            mid = (lo + hi) / 2
            if any(a <= mid <= b for a, b in apneas):  # the apnea's, not a breathing rate
                ax.plot([mid], [1.05 * top], marker="v", mfc="none", color="0.5", ms=4)
                ax.annotate(
                    f"({w.rr_bpm:.1f})", (mid, 1.12 * top), ha="center", fontsize=6, color="0.5",
                    bbox={"fc": "white", "ec": "none", "pad": 0.5},
                )  # fmt: skip
                continue
            ax.plot([mid], [1.05 * top], marker="v", color="tab:green", ms=4)
            ax.annotate(f"{w.rr_bpm:.1f}", (mid, 1.12 * top), ha="center", fontsize=6)
    _rate_trace(ax, windows, apneas, rr_bpm, rr_ci_bpm)
    for e in events:
        colour = "tab:purple" if e.type == "apnea" else "tab:orange"
        stop = e.end_s if e.end_s is not None else end
        ax.axvspan(e.start_s, stop, facecolor="none", edgecolor=colour, hatch="//", lw=0.8)
        ax.annotate(e.type, (e.start_s, -1.12 * top), color=colour, fontsize=7)
    ax.set_ylim(-1.25 * top, 1.25 * top)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("breathing signal (intensity)")
    label = title
    if rr_bpm is not None:
        ci = "" if rr_ci_bpm is None else f" ± {rr_ci_bpm:.1f}"
        label += f"  RR {rr_bpm:.1f}{ci} BPM"
        if status is not None and status != "ok":
            label += f" ({status})"
    ax.set_title(label.strip(), fontsize=9)


RATE_COLOUR = "tab:green"


def _rate_trace(
    ax: plt.Axes,
    windows: Sequence[WindowResult],
    apneas: Sequence[tuple[float, float]],
    rr_bpm: float | None,
    rr_ci_bpm: float | None,
) -> None:
    """The accepted windows' rates (outside apneas) on a twin axis, each over its stretch
    and shaded by its interval; the run's rate and interval across the panel."""
    xs: list[float] = []
    ys: list[float] = []
    cis: list[float] = []
    for w in windows:
        if not w.accepted or w.rr_bpm is None or w.rr_ci_bpm is None:
            continue
        lo, hi = (w.trace_t[0], w.trace_t[-1]) if w.trace_t.size else (w.start_s, w.end_s)
        if any(a <= (lo + hi) / 2 <= b for a, b in apneas):
            continue
        xs += [float(lo), float(hi), np.nan]
        ys += [w.rr_bpm, w.rr_bpm, np.nan]
        cis += [w.rr_ci_bpm, w.rr_ci_bpm, np.nan]
    if not xs and (rr_bpm is None or rr_ci_bpm is None):
        return
    rate = ax.twinx()
    if xs:
        x, y, c = np.array(xs), np.array(ys), np.array(cis)
        rate.plot(x, y, color=RATE_COLOUR, lw=1.2)
        rate.fill_between(x, y - c, y + c, color=RATE_COLOUR, alpha=0.2, lw=0)
    if rr_bpm is not None and rr_ci_bpm is not None:
        rate.axhline(rr_bpm, color=RATE_COLOUR, ls="--", lw=0.8)
        rate.axhspan(rr_bpm - rr_ci_bpm, rr_bpm + rr_ci_bpm, color=RATE_COLOUR, alpha=0.07)
    rate.set_ylabel("RR ± 90 % interval (BPM)", color=RATE_COLOUR, fontsize=8)
    rate.tick_params(axis="y", labelcolor=RATE_COLOUR, labelsize=7)


def draw_pulse_panel(ax: plt.Axes, windows: Sequence[PulseWindow], hr_bpm: float | None) -> None:
    """The pulse over time, under the breathing signal: each heart-rate window's newest
    hop of the chosen method's band-passed pulse (``PulseWindow.trace_t``/``trace_y``, in
    units of its standard deviation; all of the first window), rejected windows' hops
    shaded red with their reason, rated ones marked with their rate: green where another
    window corroborates it (``rrmon.pulse.aggregate.corroborated``: what the session's
    rate is made of), grey and in brackets where it stands alone."""
    seen = {id(w) for w in corroborated(windows)}
    ends = [w.end_s for w in windows]
    hop = float(np.median(np.diff(ends))) if len(ends) > 1 else 0.0
    traced = [w for w in windows if w.trace_t.size]
    if traced:
        for w in traced:
            ax.plot(w.trace_t, w.trace_y, lw=0.6, color="tab:red")
    top = 3.0
    last_reason = None
    for i, w in enumerate(windows):
        lo = w.start_s if i == 0 or hop <= 0 else w.end_s - hop
        if not w.accepted:
            ax.axvspan(lo, w.end_s, color="red", alpha=0.12, lw=0)
            if w.reason is not None and w.reason != last_reason:
                ax.annotate(str(w.reason), (lo, -1.15 * top), fontsize=6, color="0.35")
            last_reason = w.reason
        else:
            last_reason = None
            mid = (lo + w.end_s) / 2
            alone = id(w) not in seen
            colour = "0.55" if alone else "tab:green"
            ax.plot([mid], [1.05 * top], marker="v", color=colour, ms=4,
                    fillstyle="none" if alone else "full")  # fmt: skip
            text = f"({w.hr_bpm:.0f})" if alone else f"{w.hr_bpm:.0f}"
            ax.annotate(text, (mid, 1.12 * top), ha="center", fontsize=6, color=colour)
    ax.set_ylim(-1.3 * top, 1.3 * top)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("pulse (SD)")
    label = "pulse" + (f"  HR {hr_bpm:.1f} BPM" if hr_bpm is not None else "  HR not measured")
    ax.set_title(label, fontsize=9)


def save_signals_png(
    path: str | Path,
    windows: Sequence[WindowResult],
    title: str,
    rr_bpm: float | None,
    events: Sequence[Event] = (),
    rows: Sequence[tuple[str, Sequence[WindowResult], float | None, Sequence[Event]]] = (),
    rr_ci_bpm: float | None = None,
    status: str | None = None,
    pulse: Sequence[tuple[PulseRow, float | None]] = (),
) -> Path:
    """``signals.png``: one panel as in the paper's signal figure, events marked.

    With ``rows`` (``--people all``: a title, windows, rate and events per person) one
    panel per person instead. ``pulse``: each panel's heart-rate windows and rate, drawn
    in a panel under it (``draw_pulse_panel``; None or an empty list: none).
    """
    fig = signals_figure(windows, title, rr_bpm, events, rows, rr_ci_bpm, status, pulse)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


LEGEND = (
    "each stretch = a window's newest step: red = rejected, ▼ = accepted, its RR (BPM);"
    " hatched = apnea / hypopnea; grey ▽ (RR) = accepted inside an apnea, no breaths counted"
    "\ngreen (right axis) = each accepted window's RR, shaded ± its 90 % interval; dashed ="
    " the run's RR, its interval lighter"
)
PULSE_LEGEND = (
    "pulse: each stretch = a heart-rate window's newest hop (its method, band-passed, in SD):"
    " red = rejected, its reason; ▼ = rated, its HR (BPM); grey ▽ (HR) = rated alone, not counted"
)
PULSE_LEGEND_IN = 0.15  # the pulse legend's line, above the breathing legend's
LEGEND_IN = 0.45  # inches below the panels for the legend, clear of every label in them


def signals_figure(
    windows: Sequence[WindowResult],
    title: str,
    rr_bpm: float | None,
    events: Sequence[Event] = (),
    rows: Sequence[tuple[str, Sequence[WindowResult], float | None, Sequence[Event]]] = (),
    rr_ci_bpm: float | None = None,
    status: str | None = None,
    pulse: Sequence[tuple[PulseRow, float | None]] = (),
) -> plt.Figure:
    """The figure ``save_signals_png`` writes: the panels, each breathing panel with its
    pulse panel under it where it has one, and the legend below them (outside every
    panel, so no event's label or trace covers it). ``rr_ci_bpm`` and ``status`` are the
    single panel's run's (``draw_signal_panel``)."""
    panels = [(*r, None, None) for r in rows] or [
        (title, windows, rr_bpm, events, rr_ci_bpm, status)
    ]
    pulses = list(pulse) + [(None, None)] * (len(panels) - len(pulse))
    kinds: list[tuple[str, object]] = []
    for panel, (pw, hr) in zip(panels, pulses, strict=True):
        kinds.append(("breathing", panel))
        if pw:
            kinds.append(("pulse", (pw, hr)))
    ratios = [3.2 if k == "breathing" else 2.2 for k, _ in kinds]
    has_pulse = any(k == "pulse" for k, _ in kinds)
    legend_in = LEGEND_IN + (PULSE_LEGEND_IN if has_pulse else 0.0)
    height = sum(ratios) + legend_in
    fig, axes = plt.subplots(
        len(kinds), 1, figsize=(10, height), dpi=110, squeeze=False,
        gridspec_kw={"height_ratios": ratios},
    )  # fmt: skip
    above = None
    for a, (kind, item) in zip(axes[:, 0], kinds, strict=True):
        if kind == "breathing":
            label, ws, rr, evs, ci, st = item  # type: ignore[misc]
            draw_signal_panel(a, ws, label, rr, evs, ci, st)
            above = a
        else:
            pw, hr = item  # type: ignore[misc]
            draw_pulse_panel(a, pw, hr)
            if above is not None:  # one time axis for the two panels of a subject
                (l0, h0), (l1, h1) = above.get_xlim(), a.get_xlim()
                for ax in (above, a):
                    ax.set_xlim(min(l0, l1), max(h0, h1))
    if has_pulse:
        fig.text(0.01, LEGEND_IN / height, PULSE_LEGEND, fontsize=7,
                 color="0.3", va="bottom")  # fmt: skip
    fig.text(0.01, 0.08 / height, LEGEND, fontsize=7, color="0.3", va="bottom")
    fig.tight_layout(rect=(0, legend_in / height, 1, 1))
    return fig


def save_roi_png(path: str | Path, img: np.ndarray) -> Path:
    """``roi.png``: an H×W×3 RGB overlay (``rrmon.outputs.overlay.draw_roi``), written
    atomically."""
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
            # OpenCV says only False (full disk, most often): an error like any write's
            raise OSError(f"could not write the image {Path(path).name}")
    return Path(path)
