"""One heart-rate window: skin colour in, a rate with its SNR and reason out (issue 32).

Its parts live by idea: the thresholds in ``rrmon.pulse.settings``, the skin track and
the removal of its motion in ``rrmon.pulse.track``, the reading of a spectrum (the SNR,
breathing harmonics, vibration) in ``rrmon.pulse.spectrum``; here the window itself:
``input_gates``, then ``read_pulse``, in ``analyse_pulse``.

Per window of ``PulseSettings.window_s`` (10 s, the span the DARPA Triage Challenge
scores) every ``hop_s`` (1 s): the skin samples of the window (``SkinTrack``, one row per
frame, from ``rrmon.pulse.skin``) pass the ordered gates of ``rrmon.pulse.gates.GATES``;
those that measure the input (frame rate, face, clipping, light level, samples, skin size,
change of light, motion) come first. Then the skin colour is put on a uniform grid
(``rrmon.signal.filtering.resample_uniform``), what the skin's measured motion explains is
removed (``remove_motion``), and the colour is turned into pulse signals by POS, CHROM and
GREEN (one channel: ``gray_pulse``; ``rrmon.pulse.chrominance``), each band-passed to
40–180 BPM (``rrmon.signal.filtering.bandpass``, Butterworth SOS, zero phase) and read by
its spectrum (``rrmon.signal.sqi.band_spectrum``: Hann, zero-padded, parabolic peak).

**SQI** (``snr``): the SNR of de Haan & Jeanne (IEEE TBME 60(10), 2013): the power within
``template_bpm`` of the peak and of its first harmonic against the rest of the band's,
``10·log10(S/N)``, with the detected peak in place of their reference rate. The window's
``sqi`` (0–1, the weight of the aggregate) is the template's share ``S/(S + N)``.

**Choosing among the methods.** The three read the same skin; the window takes the one of
the highest SNR and requires a second one to put its peak within ``agree_bpm``
(``methods_disagree`` otherwise), the rate then the SNR-weighted mean of those that agree.
POS and CHROM cancel a change of light that GREEN reads as a pulse; GREEN is the least
noisy on a small face, where the chrominance projections amplify the noise of the red
and blue channels (measured: docs/heart-rate.md). A peak that one method alone sees on the
same pixels is more often an artefact than the heart.

**Harmonics.** A subharmonic at half the peak holding ``subharmonic_ratio`` of its power
is the pulse, the peak its harmonic (``rrmon.signal.rate.subharmonic_correction``). A peak
at k × the breathing rate (passed in, from the breathing window) is the breathing's
harmonic when the breathing's next harmonics beside it, (k ± 1) × the rate, are peaks of
the spectrum too with ``harmonic_share`` of its power: breathing that leaks into the skin
colour brings its harmonic series, the heart's pulse has nothing between its own
harmonics, so a pulse at twice the breathing rate is kept. A peak within
``harmonic_tolerance_bpm`` of a harmonic, or of an alias at the frame rate, of a given
vibration frequency (the robot's gait, a motor) is no rate.

**Modalities.** Thermal: ``not_measurable`` (``thermal``); below ``min_fps``:
``not_measurable`` (``frame_rate``). A single channel (NIR; a monochrome low-light sensor;
an RGB image whose three channels are one) takes ``gray_pulse`` and the stricter
``snr_min_db_mono``: one channel has no second method to agree with and cannot tell a
pulse from a change of light as chrominance signals can.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rrmon.config import Modality
from rrmon.pulse.chrominance import METHODS as SIGNALS
from rrmon.pulse.chrominance import gray_pulse
from rrmon.pulse.gates import GATES
from rrmon.pulse.reasons import PulseReason, status_of
from rrmon.pulse.settings import HR_BAND_BPM, PulseSettings
from rrmon.pulse.spectrum import (
    VIBRATION_HARMONICS,
    MethodEstimate,
    breathing_harmonic,
    estimate,
    snr_db,
    template_share,
    vibration_distance,
)
from rrmon.pulse.track import MIN_MOTION_PX, SkinTrack, face_motion, on_grid, remove_motion
from rrmon.signal.filtering import bandpass, resample_uniform
from rrmon.signal.gates import GateCheck

__all__ = [
    "HR_BAND_BPM",
    "MIN_MOTION_PX",
    "VIBRATION_HARMONICS",
    "MethodEstimate",
    "PulseSettings",
    "PulseWindow",
    "SkinTrack",
    "analyse_pulse",
    "breathing_harmonic",
    "estimate",
    "face_motion",
    "pulse_windows",
    "remove_motion",
    "snr_db",
    "template_share",
    "vibration_distance",
]
_EPS = 1e-9
DEFAULT_SETTINGS = PulseSettings()
_NO_TRACE = np.zeros(0, np.float32)


@dataclass(frozen=True, slots=True)
class PulseWindow:
    """A heart-rate window's result (see the module docstring).

    ``status`` ``ok``/``unknown``/``not_measurable``; ``hr_bpm`` only when ``ok``;
    ``sqi`` in [0, 1] (the SNR template's share), ``snr_db`` the SNR; ``method`` what
    gave the rate (``pos``, ``chrom``, ``pos+chrom``, ``gray``); ``reason`` the first
    failed gate's; ``gates`` every check made, in table order; ``estimates`` each
    method's reading.
    """

    start_s: float
    end_s: float
    status: str
    hr_bpm: float | None
    sqi: float
    snr_db: float | None
    method: str
    reason: PulseReason | None
    gates: tuple[GateCheck, ...] = ()
    estimates: tuple[MethodEstimate, ...] = ()
    fps: float | None = None
    extra: dict = field(default_factory=dict)
    trace_t: np.ndarray = field(default_factory=lambda: _NO_TRACE, repr=False, compare=False)
    trace_y: np.ndarray = field(default_factory=lambda: _NO_TRACE, repr=False, compare=False)

    @property
    def accepted(self) -> bool:
        return self.status == "ok" and self.hr_bpm is not None

    def to_dict(self) -> dict[str, object]:
        """The report's per-window ``hr`` entry."""
        return {
            "start_s": round(self.start_s, 3),
            "end_s": round(self.end_s, 3),
            "status": self.status,
            "hr_bpm": None if self.hr_bpm is None else round(self.hr_bpm, 2),
            "sqi": round(self.sqi, 4),
            "snr_db": None if self.snr_db is None else round(self.snr_db, 2),
            "method": self.method,
            "reason": None if self.reason is None else str(self.reason),
            "gates": [c.to_dict() for c in self.gates],
        }


def _mono(colour: np.ndarray) -> bool:
    if colour.shape[1] == 1:
        return True
    return float(np.ptp(colour - colour[:, :1], axis=0).max() + np.abs(
        colour[:, 1:] - colour[:, :1]).max()) < 1e-6  # fmt: skip


def analyse_pulse(
    track: SkinTrack,
    start: float,
    end: float,
    *,
    modality: Modality | str = Modality.RGB,
    rr_bpm: float | None = None,
    vibration_hz: Sequence[float] = (),
    camera_moving: bool | None = None,
    settings: PulseSettings = DEFAULT_SETTINGS,
    whole_trace: bool = False,
) -> PulseWindow:
    """Judge and read one heart-rate window ``[start, end]`` of ``track``.

    ``rr_bpm`` is the breathing rate of the same window (for the harmonic gate),
    ``vibration_hz`` the robot's known vibration frequencies, ``camera_moving`` the
    camera-motion verdict of the window (``rrmon.motion``; None: not measured). The
    gates that measure the input come first (``input_gates``), then the pulse is read
    (``read_pulse``). The window keeps the chosen method's band-passed pulse, in units of
    its standard deviation, over its newest ``hop_s`` (all of it with ``whole_trace``),
    for the figure. Pure.

    Examples
    --------
    A skin patch pulsing at 72 BPM, 10 s at 30 fps:

    >>> t = np.arange(0, 10, 1 / 30)
    >>> rgb = np.array([190.0, 130.0, 110.0]) * (
    ...     1 - 0.002 * np.sin(2 * np.pi * 1.2 * t)[:, None] * [0.43, 1.0, 0.69])
    >>> rgb += np.random.default_rng(0).normal(0, 0.05, rgb.shape)
    >>> n = t.size
    >>> track = SkinTrack(t, rgb, np.full(n, 900.0), np.zeros(n), rgb @ [.299, .587, .114],
    ...                   np.full((n, 2), 50.0), np.full(n, 40.0))
    >>> w = analyse_pulse(track, 0.0, 10.0)
    >>> w.status, round(w.hr_bpm), w.method
    ('ok', 72, 'pos+chrom+green')
    >>> analyse_pulse(track, 0.0, 10.0, modality="thermal").status
    'not_measurable'
    """
    checks: list[GateCheck] = []
    info: dict = {}
    seg = track.between(start, end)
    seen, fps = input_gates(seg, start, end, modality, camera_moving, settings, checks, info)
    read = None
    if seen is not None and fps is not None:
        read = read_pulse(seg, seen, fps, end, rr_bpm, vibration_hz, settings, checks, info,
                          whole_trace)  # fmt: skip
    ordered = GATES.ordered(checks)
    code = GATES.reason(ordered)
    reason = None if code is None else PulseReason(code)
    status = status_of(reason)
    if read is None:
        return PulseWindow(start, end, status, None, 0.0, None, "", reason, ordered, (), fps, info)
    hr, sqi, snr, method, ests, (tt, ty) = read
    hr = hr if status == "ok" else None
    return PulseWindow(
        start, end, status, hr, sqi, snr, method, reason, ordered, ests, fps, info, tt, ty
    )


def input_gates(
    seg: SkinTrack,
    start: float,
    end: float,
    modality: Modality | str,
    camera_moving: bool | None,
    s: PulseSettings,
    checks: list[GateCheck],
    info: dict,
) -> tuple[np.ndarray | None, float | None]:
    """The gates of ``GATES`` that measure the window's input (modality, frame rate,
    face, clipping, light level, samples, gap, skin size, change of light, face and
    camera motion), appended to ``checks`` with what they saw in ``info``. Returns the
    rows of ``seg`` holding skin when the pulse can be read from them (else None) and
    the samples' frame rate (None where there were none)."""
    thermal = Modality(modality) == Modality.THERMAL
    checks.append(GATES["modality"].check(not thermal, None, "thermal"))
    if thermal:
        return None, None
    if seg.t.size < 2:  # no frame in the window: nothing seen, the rate unknown
        checks.append(GATES["face"].check(False, 0.0, 1))
        return None, None
    fps = float(1.0 / np.median(np.diff(seg.t)))
    checks.append(GATES["frame_rate"].check(fps >= s.min_fps, fps, s.min_fps))
    if not fps >= s.min_fps:
        return None, fps
    valid, seen = seg.valid, seg.seen
    checks.append(GATES["face"].check(bool(seen.any()), float(seen.sum()), 1))
    if not seen.any():
        return None, fps
    clip = seg.clipped[seen]
    clipped = float(np.median(clip[np.isfinite(clip)])) if np.isfinite(clip).any() else 0.0
    checks.append(GATES["clipping"].check(clipped <= s.max_clipped, clipped, s.max_clipped))
    level = seg.level[valid]
    lvl = float(np.median(level)) if level.size else float("nan")
    checks.append(GATES["dark"].check(not lvl < s.min_level, lvl, s.min_level))
    ts = seg.t[valid]
    dt = 1.0 / fps
    covered = (ts[-1] - ts[0] + dt) / max(end - start, _EPS) if ts.size else 0.0
    checks.append(GATES["samples"].check(covered >= s.min_coverage, covered, s.min_coverage))
    edges = np.concatenate([[start], ts, [end]])
    gap = float(np.diff(edges).max())
    gap_ok = gap <= max(s.max_gap_s, 1.5 * dt) or not covered >= s.min_coverage
    checks.append(GATES["gap"].check(gap_ok, gap, s.max_gap_s))
    pixels = float(np.median(seg.pixels[valid])) if valid.any() else 0.0
    checks.append(GATES["skin_size"].check(pixels >= s.min_skin_px, pixels, s.min_skin_px))
    if not valid.any():
        return None, fps
    smooth = max(1, int(round(0.5 * fps)))
    lv = level if level.size < smooth else np.convolve(level, np.ones(smooth) / smooth, "valid")
    change = float(np.ptp(lv) / lvl) if lvl > 0 else 0.0
    checks.append(
        GATES["illumination"].check(change <= s.max_light_change, change, s.max_light_change)
    )
    size = float(np.median(seg.size_px[valid]))
    motion = face_motion(seg, valid, size)
    moved = GATES["face_motion"].check(motion <= s.max_face_motion, motion, s.max_face_motion)
    checks.append(moved)
    checks.append(GATES["camera_motion"].check(not camera_moving, None, "moving"))
    info.update(pixels=pixels, clipped=clipped, level=lvl, light_change=change, motion=motion)
    if not (covered >= s.min_coverage and gap_ok) or ts.size < 16:
        return None, fps
    return valid, fps


Trace = tuple[np.ndarray, np.ndarray]


def read_pulse(
    seg: SkinTrack,
    valid: np.ndarray,
    fps: float,
    end: float,
    rr_bpm: float | None,
    vibration_hz: Sequence[float],
    s: PulseSettings,
    checks: list[GateCheck],
    info: dict,
    whole_trace: bool = False,
) -> tuple[float | None, float, float | None, str, tuple[MethodEstimate, ...], Trace]:
    """The pulse of the skin rows ``valid`` of ``seg`` (at ``fps``): resampled, the
    motion removed, read by each method (module docstring), the reading's gates (peak,
    SQI, agreement, breathing harmonic, vibration) appended to ``checks``. Returns the
    rate (None without an in-band peak), the template share (the window's ``sqi``), the
    SNR, the method(s), every method's estimate and the chosen method's trace
    (``analyse_pulse``)."""
    ts = seg.t[valid]
    fs = min(fps, s.max_fs)
    grid, colour = resample_uniform(ts, seg.colour[valid], fs, ts[0], ts[-1])
    explained = 0.0
    if seg.shift is not None and s.remove_motion:
        shift, key = on_grid(ts, seg.shift[valid], seg.key[valid], grid)
        if shift is not None:
            colour, explained = remove_motion(colour, shift, key, fs, s.band_bpm, s.filter_order)
    info["motion_explained"] = explained
    mono = _mono(colour)
    if mono:
        signals = {"gray": gray_pulse(colour[:, :1], fs)}
    else:
        signals = {m: SIGNALS[m](colour, fs, s.band_bpm) for m in s.methods}
    pairs = [estimate(x, fs, m, s) for m, x in signals.items()]
    ests = tuple(e for e, _ in pairs)
    specs = {e.method: sp for e, sp in pairs}
    rated = [e for e in ests if e.hr_bpm is not None]
    checks.append(GATES["peak"].check(bool(rated), None, f"{s.band_bpm[0]:g}–{s.band_bpm[1]:g}"))
    if not rated:
        return None, 0.0, None, "", ests, (_NO_TRACE, _NO_TRACE)
    best = max(rated, key=lambda e: e.share)
    hr, method, share = float(best.hr_bpm), best.method, best.share  # type: ignore[arg-type]
    threshold = s.snr_min_db_mono if mono else s.snr_min_db
    checks.append(GATES["sqi"].check(best.snr_db >= threshold, best.snr_db, threshold))
    if mono:
        checks.append(GATES["agreement"].check(True, None, "one channel"))
    else:
        others = [e for e in rated if e is not best]
        apart = min((abs(e.hr_bpm - hr) for e in others), default=None)  # type: ignore[operator]
        agree = apart is not None and apart <= s.agree_bpm
        checks.append(GATES["agreement"].check(agree, apart, s.agree_bpm))
        if agree:
            team = [e for e in rated if abs(e.hr_bpm - hr) <= s.agree_bpm]  # type: ignore[operator]
            weights = [e.share + 1e-12 for e in team]
            hr = float(np.average([e.hr_bpm for e in team], weights=weights))
            method = "+".join(e.method for e in team)
    harmonic, ratio = breathing_harmonic(specs[best.method], hr, rr_bpm, s)
    checks.append(GATES["breathing_harmonic"].check(not harmonic, ratio, s.harmonic_share))
    dist = vibration_distance(hr, vibration_hz, fs)
    checks.append(
        GATES["vibration"].check(
            dist is None or dist > s.harmonic_tolerance_bpm, dist, s.harmonic_tolerance_bpm
        )
    )
    trace = pulse_trace(grid, signals[best.method], fs, s, None if whole_trace else end)
    return hr, share, best.snr_db, method, ests, trace


def pulse_trace(
    grid: np.ndarray, x: np.ndarray, fs: float, s: PulseSettings, end: float | None
) -> Trace:
    """A pulse signal ``x`` on ``grid`` band-passed and in units of its standard
    deviation, from ``end − hop_s`` on (all of it for None): a window's stretch of the
    figure's pulse trace."""
    xf = bandpass(np.asarray(x, dtype=np.float64), fs, s.band_bpm, s.filter_order)
    sd = float(np.std(xf))
    y = xf / sd if sd > 0 else xf
    keep = np.ones(grid.size, bool) if end is None else grid > end - s.hop_s - _EPS
    return grid[keep].astype(np.float32), y[keep].astype(np.float32)


def pulse_windows(
    track: SkinTrack,
    *,
    modality: Modality | str = Modality.RGB,
    rr_bpm: float | None = None,
    vibration_hz: Sequence[float] = (),
    settings: PulseSettings = DEFAULT_SETTINGS,
    start: float | None = None,
    end: float | None = None,
) -> list[PulseWindow]:
    """Every window of ``track`` from ``start`` (default: its first sample) to ``end``,
    ``window_s`` long every ``hop_s`` (offline analysis and benchmarks)."""
    if track.t.size == 0:
        return []
    t0 = float(track.t[0]) if start is None else start
    t1 = float(track.t[-1]) if end is None else end
    out = []
    e = t0 + settings.window_s
    while e <= t1 + _EPS:
        out.append(
            analyse_pulse(
                track, e - settings.window_s, e, modality=modality, rr_bpm=rr_bpm,
                vibration_hz=vibration_hz, settings=settings,
            )
        )  # fmt: skip
        e += settings.hop_s
    return out
