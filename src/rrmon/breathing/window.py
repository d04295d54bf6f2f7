"""One window through the paper's stages: where a window is judged (paper §III-C…E).

``analyse_window`` is pure: sample times and block signals in, a ``WindowResult`` out.
It takes the window through its stages in order, each a function of its own:

1. ``sample_checks``: enough samples, a usable frame rate, no hole in the samples;
2. ``prepare_measures``: resampling to a uniform grid with ``history_s`` before the
   window, the camera's motion (``rrmon.motion.compensation``) and the amplitude with its
   noise floor (``rrmon.breathing.amplitude.measure_amplitude``) (§III-C);
3. ``rrmon.breathing.verdict.judge_measure``: band-pass and top-k (§III-C), the SQI's hard
   gates and threshold (§III-D, Eq. (3), Table III), the rate with its subharmonic and
   cross-window checks (§III-E), the noise floor, below-the-band and slower-motion gates,
   in each measure; ``choose_measure`` picks the one the rate comes from;
4. ``rrmon.breathing.presence.check_breathing``: the detection limit
   (``rrmon.breathing.detectability``), apnea and hypopnea;
5. ``motion_gates``: the camera's, the robot's or the chest's own motion;
6. ``rrmon.breathing.uncertainty``: an accepted rate's 90 % interval (``rr_ci_bpm``).

Every decision is a gate of ``rrmon.breathing.gates.GATES``; the window's result lists
the gates it reached (``WindowResult.gates``) and its reason is the first failed one's,
in table order. What the window needs from the past is passed in (``WindowHistory``), so
the same call serves the live engine, offline analysis, tests and benchmarks.
``WindowMethod`` holds every setting, built once from the profile.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rrmon.breathing.amplitude import Amplitude, measure_amplitude, signal_to_noise
from rrmon.breathing.detectability import Detectability, detectability, displacement_would_show
from rrmon.breathing.gates import GATES, MIN_WINDOW_SAMPLES, MOVING_CANNOT_CONCLUDE
from rrmon.breathing.method import NEIGHBOURS, WindowHistory, WindowMethod
from rrmon.breathing.presence import (
    PRESENT,
    UNKNOWN,
    BreathingCheck,
    check_breathing,
    reference_blocks,
)
from rrmon.breathing.result import WINDOW_FIELDS as WINDOW_FIELDS  # re-exported
from rrmon.breathing.result import WindowResult
from rrmon.breathing.verdict import Verdict, below_band_for_all, choose_measure, judge_measure
from rrmon.breathing.verdict import judge as judge  # re-exported
from rrmon.config import EgoMotionConfig
from rrmon.motion.chest import fast_motion
from rrmon.motion.compensation import (
    MotionCheck,
    compensate_motion,
    in_proportion,
    motion_check,
    motion_regressors,
)
from rrmon.motion.platform import PlatformCheck
from rrmon.motion.summary import EgoMotionSummary
from rrmon.signal.blocks import INTENSITY, MOTION, BlockSignals
from rrmon.signal.filtering import bandpass, resample_uniform
from rrmon.signal.gates import NOTE, GateCheck
from rrmon.signal.reasons import Reason

TRACE_FS = 10.0  # Hz at which the strongest signal is kept for figures
_EPS = 1e-9  # timestamps on a window's edge belong to it
FRESH = WindowHistory()  # what the first window starts from


def sample_checks(
    t: np.ndarray, start: float, end: float, method: WindowMethod
) -> tuple[float, tuple[GateCheck, ...]]:
    """Frame rate of the samples ``t`` inside ``[start, end]`` and the sample gates.

    The gates ``samples`` (at least ``MIN_WINDOW_SAMPLES``), ``frame_rate``
    (``fps >= min_fps``) and ``frame_gap`` (no hole, between samples or at either edge,
    longer than ``max_gap_s``), in that order, as far as the window passes them.

    Examples
    --------
    >>> from rrmon.config import Modality, load_profile
    >>> m = WindowMethod.from_profile(load_profile(), Modality.RGB)
    >>> fps, checks = sample_checks(np.arange(0, 15.01, 0.5), 0.0, 15.0, m)
    >>> fps, [(c.gate, c.passed, c.value, c.threshold) for c in checks]
    (2.0, [('samples', True, 31.0, 4), ('frame_rate', False, 2.0, 5.0)])
    """
    tw = t[(t >= start - _EPS) & (t <= end + _EPS)]
    enough = GATES["samples"].check(tw.size >= MIN_WINDOW_SAMPLES, tw.size, MIN_WINDOW_SAMPLES)
    if not enough.passed:
        return 0.0, (enough,)
    dts = np.diff(tw)
    fps = round(1.0 / float(np.median(dts)), 4)  # stable across clock rounding
    rate = GATES["frame_rate"].check(not fps < method.min_fps, fps, method.min_fps)
    if not rate.passed:
        return fps, (enough, rate)
    hole = max(float(dts.max()), float(tw[0] - start), float(end - tw[-1]))
    gap = GATES["frame_gap"].check(not hole > method.max_gap_s, hole, method.max_gap_s)
    return fps, (enough, rate, gap)


def sample_gate(
    t: np.ndarray, start: float, end: float, method: WindowMethod
) -> tuple[float, Reason | None]:
    """Frame rate of the samples ``t`` inside ``[start, end]`` and the gate they fail.

    Returns ``(fps, reason)`` with ``reason`` None when the window can be analysed
    (``sample_checks``).

    Examples
    --------
    >>> from rrmon.config import Modality, load_profile
    >>> m = WindowMethod.from_profile(load_profile(), Modality.RGB)
    >>> sample_gate(np.arange(0, 15.01, 0.1), 0.0, 15.0, m)
    (10.0, None)
    >>> sample_gate(np.arange(0, 15.01, 0.5), 0.0, 15.0, m)[1]
    <Reason.LOW_FRAME_RATE: 'low_frame_rate'>
    """
    fps, checks = sample_checks(t, start, end, method)
    reason = GATES.reason(checks)
    return fps, None if reason is None else Reason(reason)


@dataclass(frozen=True, slots=True)
class Measure:
    """One measure's block signals over a window, ready to be judged (paper §III-C).

    ``raw`` (N, c): the chest's blocks on the uniform grid with the history before the
    window, cleaned of the camera's motion where it moved; ``background`` (N, b) the
    same for the blocks away from the subject, or None; ``before`` (n, c) the window's
    chest band-passed before the cleaning; ``amp`` its amplitude and noise floor;
    ``move`` the camera's motion over the window, or None where nothing measured it.
    """

    raw: np.ndarray
    background: np.ndarray | None
    before: np.ndarray
    amp: Amplitude
    move: MotionCheck | None


def prepare_measures(
    t: np.ndarray,
    signals: Mapping[str, BlockSignals],
    *,
    start: float,
    end: float,
    fps: float,
    method: WindowMethod,
    motion: EgoMotionSummary | None = None,
    platform: PlatformCheck | None = None,
) -> tuple[np.ndarray, dict[str, Measure]]:
    """The window's uniform grid (n,) and each measure on it (``Measure``).

    The samples of ``[start - history_s, end]`` are resampled at ``fps``; a measure's
    camera motion is its own ``ego`` or ``motion``, moving also where the robot's own
    motion (``platform``) says so, and a compensated window's blocks are cleaned of it
    (``rrmon.motion.compensation.compensate_motion``) before their amplitude is read.
    """
    seg = (t >= start - method.history_s - _EPS) & (t <= end + _EPS)
    ts = t[seg]
    t_first = end - (ts[-1] - ts[0])
    n_win = int(round(method.window_s * fps)) + 1
    out = {}
    for name, s in signals.items():
        grid_t, xu = resample_uniform(ts, s.chest[seg], fps, t_first, end)
        bu = None
        if s.background is not None:
            bu = resample_uniform(ts, s.background[seg], fps, t_first, end)[1]
        ego = s.ego if s.ego is not None else motion
        mc = None if ego is None else motion_check(ego, start, end, method.ego, method.band_bpm)
        if mc is not None and platform is not None and platform.moving and not mc.moving:
            mc = dataclasses.replace(mc, moving=True, compensated=True)  # the robot says so
        before = bandpass(xu, fps, method.band_bpm, method.filter_order)[-n_win:]
        if mc is not None and mc.compensated:
            assert ego is not None
            regressors = motion_regressors(ego, fps, t_first, end)
            xu = compensate_motion(xu, regressors)
            bu = None if bu is None else compensate_motion(bu, regressors)
        amp = measure_amplitude(
            grid_t[-n_win:],
            xu,
            fps,
            method.band_bpm,
            order=method.filter_order,
            smooth_s=method.breathing.smooth_s,
            background=bu,
        )
        out[name] = Measure(xu, bu, before, amp, mc)
    return grid_t[-n_win:], out


def camera_gates(check: MotionCheck, cfg: EgoMotionConfig) -> tuple[GateCheck, ...]:
    """The camera gates of a moving window: where the compensation cannot vouch for the
    chest signal (``rrmon.breathing.gates``: ``camera_explained``, ``camera_lost``,
    ``camera_zoom``, ``camera_turn``)."""
    explained = check.explained or 0.0
    return (
        GATES["camera_explained"].check(
            not explained >= cfg.max_explained, check.explained, cfg.max_explained
        ),
        GATES["camera_lost"].check(not check.lost > cfg.max_lost, check.lost, cfg.max_lost),
        GATES["camera_zoom"].check(
            not check.scale_pct > cfg.max_zoom_pct, check.scale_pct, cfg.max_zoom_pct
        ),
        GATES["camera_turn"].check(
            not check.rotation_deg > cfg.max_turn_deg, check.rotation_deg, cfg.max_turn_deg
        ),
    )


def motion_gates(
    move: MotionCheck | None,
    platform: PlatformCheck | None,
    chest: Measure | None,
    fps: float,
    method: WindowMethod,
    unmeasured_width_px: int | None,
    px_per_m: float | None = None,
) -> tuple[dict, tuple[GateCheck, ...], bool]:
    """The window's motion: its report fields, its motion gates and whether it moved.

    ``move`` is the camera's motion over the window in the chosen measure (compensated:
    the camera gates apply); the window moved where that motion is more than the
    compensation removes, weighed against the chest's breathing at the subject's scale
    ``px_per_m`` (``rrmon.motion.compensation.in_proportion``), where the robot's own
    motion says so, or where a camera gate failed (the compensation could not vouch for
    the chest signal: more than it removed was left); without it, the robot's own
    motion (``platform``) gives the ``platform_motion`` gate, and without either, where
    the camera's motion was looked for and could not be measured
    (``unmeasured_width_px``), the chest's own fast displacement (``chest``, the
    displacement measure; ``rrmon.motion.chest``) gives ``chest_motion``.
    """
    fields: dict = {}
    if platform is not None:
        fields = dict(
            camera_moving=platform.moving,
            platform_angular_rate_dps=platform.angular_rate_dps,
            platform_speed_mps=platform.speed_mps,
            platform_motion_px=platform.motion_px,
        )
    if move is not None:
        gates = camera_gates(move, method.ego) if move.compensated else ()
        robot_says = platform is not None and platform.moving
        moved = (
            robot_says
            or in_proportion(move, px_per_m, method.breathing.min_excursion_mm)
            or any(not g.passed for g in gates)
        )
        fields |= dict(
            camera_moving=moved,
            motion_rms_px=move.rms_px,
            motion_rotation_deg=move.rotation_deg,
            motion_scale_pct=move.scale_pct,
            motion_residual_px=move.residual_px,
            motion_hz=move.hz,
            motion_explained=move.explained,
            motion_left_px=move.left_px if move.compensated else None,
        )
        return fields, gates, moved
    if platform is not None:
        # where the robot's own motion was read and held still, a fast chest motion is the
        # body's (a shivering casualty), and breathing can still be read beside it
        gate = GATES["platform_motion"]
        check = gate.check(not platform.moving, platform.motion_px, platform.threshold_px)
        return fields, (check,), platform.moving
    if unmeasured_width_px is None or chest is None:
        return fields, (), False
    n = chest.amp.t.size
    back = None if chest.background is None else chest.background[-n:]
    fast = fast_motion(chest.raw[-n:], fps, method.band_bpm, back)
    if fast is None:
        return fields, (), False
    threshold = method.ego.moving_fraction * unmeasured_width_px
    moved = fast.moving(threshold)
    check = GATES["chest_motion"].check(not moved, fast.rms_px, fast.limit_px(threshold))
    return fields | dict(chest_motion_px=fast.rms_px), (check,), moved


def judge_measures(
    measures: Mapping[str, Measure],
    limits: Mapping[str, Detectability | None],
    fs: float,
    method: WindowMethod,
    previous_rr: tuple[float, ...] = (),
) -> tuple[str, dict[str, Verdict], MotionCheck | None]:
    """The measure a window's rate comes from, every measure's verdict and the camera's
    motion in that measure (with the share of the chest's power it explained).

    Each measure is judged on its own (``judge_measure``); breathing slower than the
    band in one is the subject's (``below_band_for_all``); ``choose_measure`` picks the
    measure; an intensity rhythm where the chest's displacement would show breathing
    (``limits``: each measure's detectability) and stays in its noise is sway, shading or
    light (``displacement_noise``).
    """
    verdicts, moves = {}, {}
    for name, m in measures.items():
        verdicts[name], moves[name] = judge_measure(
            m.raw, m.background, m.before, m.amp, m.move, fs, method, previous_rr
        )
    verdicts = below_band_for_all(verdicts)
    measure = choose_measure(verdicts)
    v = verdicts[measure]
    if (
        measure == INTENSITY
        and method.gates != "paper"
        and v.accepted
        and MOTION in measures
        and displacement_would_show(limits.get(MOTION), method.breathing)
    ):
        snr = signal_to_noise(measures[MOTION].amp, method.top_k)
        floor = method.breathing.floor_ratio
        verdicts[measure] = v.passing(GATES["displacement_noise"].check(snr > floor, snr, floor))
    return measure, verdicts, moves[measure]


def decide(
    checks: tuple[GateCheck, ...], moving: tuple[GateCheck, ...], moved: bool
) -> tuple[tuple[GateCheck, ...], bool]:
    """A window's gates in table order, and whether its motion blocked it.

    ``checks`` are the gates the window reached before its motion, ``moving`` its motion
    gates (``motion_gates``) and ``moved`` whether the camera or the chest moved: a
    moving window that its motion did not block concludes no absence
    (``moving_verdict``). The first failed gate gives the window's reason
    (``GATES.reason``).
    """
    blocked = any(not c.passed for c in moving)
    if moved and not blocked:
        passes = GATES.reason(checks) not in MOVING_CANNOT_CONCLUDE
        moving = (*moving, GATES["moving_verdict"].check(passes))
    return GATES.ordered((*checks, *moving)), blocked


def analyse_window(
    t: np.ndarray,
    x: np.ndarray | BlockSignals | Mapping[str, BlockSignals],
    *,
    start: float,
    end: float,
    method: WindowMethod,
    history: WindowHistory = FRESH,
    px_per_m: float | None = None,
    index: int = 0,
    whole_trace: bool = True,
    motion: EgoMotionSummary | None = None,
    platform: PlatformCheck | None = None,
    unmeasured_width_px: int | None = None,
) -> tuple[WindowResult, WindowHistory]:
    """Judge the window ``[start, end]`` and estimate its rate (paper §III-C…E).

    Parameters
    ----------
    t : (n,) increasing sample times in seconds, covering ``[start - history_s, end]``
        (earlier samples are ignored).
    x : the block signals of the chest (paper §III-C), one column per grid block: an
        (n, c) array of intensities, or ``BlockSignals`` per measure (``intensity``,
        ``motion``) with the blocks away from the subject, the blocks' sensitivity to a
        shift and the camera's own motion at the chest (``ego``); with several, the
        window uses the one ``choose_measure`` picks (``judge_measures``).
    start, end : the window's bounds in seconds.
    method : the settings, ``WindowMethod.from_profile``.
    history : what the windows before left (``WindowHistory``); a fresh one for the first.
    px_per_m : the subject's scale (``rrmon.pose.roi.ChestRoi.px_per_m``), or None unknown
        (``rrmon.breathing.detectability.detectability``).
    index : the window's number, carried into the result.
    whole_trace : keep the whole window in the figure trace (the first window of a
        run), or only its newest step.
    motion : the camera's motion for measures that carry none of their own, or None for
        a camera taken as still (``prepare_measures``).
    platform, unmeasured_width_px : the robot's own motion from its IMU or odometry
        (``rrmon.motion.platform.platform_check``), or None; the frame's width where the
        camera's motion was looked for and could not be measured, or None
        (``motion_gates``).

    Returns the window, with the gates it reached (``WindowResult.gates``), and the
    history for the next window.

    Examples
    --------
    Twenty-five seconds of 64 noisy block signals that breathe at 15 BPM:

    >>> from rrmon.config import Modality, load_profile
    >>> m = WindowMethod.from_profile(load_profile(), Modality.RGB)
    >>> t = np.arange(0, 25, 1 / 15)
    >>> rng = np.random.default_rng(0)
    >>> x = np.sin(2 * np.pi * 0.25 * t)[:, None] + 0.3 * rng.standard_normal((t.size, 64))
    >>> w, history = analyse_window(t, x, start=10.0, end=25.0, method=m)
    >>> w.accepted, round(w.rr_bpm), w.breathing, history.rates == (w.rr_bpm,)
    (True, 15, 'present', True)
    >>> [g.gate for g in w.gates][:3], [g.gate for g in w.gates if not g.passed]
    (['samples', 'frame_rate', 'frame_gap'], ['scale'])

    Every gate passed but a note: without the subject's scale, nothing says whether
    breathing would have shown (``rrmon.breathing.gates``).
    """
    fps, samples = sample_checks(t, start, end, method)
    reason = GATES.reason(samples)
    if reason is not None:
        return WindowResult.rejected(index, start, end, reason, fps, samples), history
    if isinstance(x, np.ndarray):
        x = BlockSignals(x)
    signals = {INTENSITY: x} if isinstance(x, BlockSignals) else dict(x)
    # the grid's rate is bounded whatever the timestamps claim (the band ends near 1 Hz)
    fps = min(fps, method.max_fps)
    grid_t, measures = prepare_measures(
        t, signals, start=start, end=end, fps=fps, method=method, motion=motion, platform=platform
    )
    amps = {name: m.amp for name, m in measures.items()}
    limits = {
        name: detectability(amps[name], s.sensitivity, px_per_m, method.breathing, method.top_k)
        for name, s in signals.items()
    }
    measure, verdicts, move = judge_measures(measures, limits, fps, method, history.rates)
    check, breathing = check_breathing(
        amps,
        measure,
        history.breathing,
        method.breathing,
        k=method.top_k,
        accepted={name: verdict.accepted for name, verdict in verdicts.items()},
        settle_s=method.settle_s,
        baseline_windows=method.baseline_windows,
        limits=limits,
    )
    fields, moving, moved = motion_gates(
        move, platform, measures.get(MOTION), fps, method, unmeasured_width_px, px_per_m
    )
    judged = check.gates  # with breathing.gate off, the breathing rule rejects nothing
    if not method.breathing.gate:
        judged = tuple(c for c in check.gates if GATES[c.gate].kind == NOTE)
    v = verdicts[measure]
    gates, blocked = decide((*samples, *v.gates, *judged), moving, moved)
    ref = reference_blocks(history.breathing.baseline_of(measure), amps[measure], method.top_k)
    trace = _trace(grid_t, amps[measure].inband[:, ref], fps, method.step_s, whole_trace)
    result = window_result(
        index, start, end, fps, measure, v, check, limits[measure], gates, moved, blocked, trace
    )
    result = dataclasses.replace(result, **fields)
    if method.error_model is not None and result.rr_bpm is not None:
        ci = method.error_model.window_half_width(result, method.modality, history.rates)
        result = dataclasses.replace(result, rr_ci_bpm=ci)
    rr = result.rr_bpm
    rates = (*history.rates, rr)[-NEIGHBOURS:] if rr is not None else history.rates
    return result, WindowHistory(rates, history.breathing if moved else breathing)


def window_result(
    index: int,
    start: float,
    end: float,
    fps: float,
    measure: str,
    v: Verdict,
    check: BreathingCheck,
    limit: Detectability | None,
    gates: tuple[GateCheck, ...],
    moved: bool,
    blocked: bool,
    trace: tuple[np.ndarray, np.ndarray],
) -> WindowResult:
    """The analysed window from its measure's verdict ``v``, its breathing ``check``,
    the chosen measure's detection ``limit`` and its ``gates`` (``decide``): the rate
    where no gate failed, else the first failed gate's reason. A window that ``moved``
    concludes no absence: its verdict is ``unknown`` unless ``present`` (and not
    ``blocked`` by its motion), and it confirms or ends no event."""
    reason = GATES.reason(gates)
    sq = v.quality
    present = check.state == PRESENT and not blocked
    return WindowResult(
        index=index,
        start_s=start,
        end_s=end,
        accepted=reason is None,
        rr_bpm=v.rr_bpm if reason is None else None,
        sqi=sq.sqi,
        spectral_flatness=sq.spectral_flatness,
        peak_prominence=sq.peak_prominence,
        autocorr=sq.autocorr,
        coverage=sq.coverage,
        harmonic_correction=v.correction if reason is None else "",
        reason=reason or "",
        fps=fps,
        measure=measure,
        breathing=check.state if not moved or present else UNKNOWN,
        breathing_note=check.note,
        amplitude=check.amplitude,
        noise_floor=check.noise_floor,
        amplitude_ratio=check.ratio,
        snr=check.snr,
        expected_excursion=None if limit is None else limit.expected,
        expected_snr=None if limit is None else limit.snr,
        events=() if moved else check.events,
        trace_t=trace[0],
        trace_y=trace[1],
        gates=gates,
    )


def _trace(
    grid_t: np.ndarray, x: np.ndarray, fs: float, step_s: float, whole: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The breathing signal in its own units: the sign-aligned mean of the blocks ``x``.

    Blocks on opposite edges of the chest brighten and darken in antiphase; each is
    flipped to agree with the first before averaging. Only the newest step is kept (all
    of it when ``whole``), at ``TRACE_FS``.
    """
    sign = np.sign(x.T @ x[:, 0])
    y = (x * np.where(sign == 0, 1.0, sign)).mean(axis=1)
    keep = grid_t >= (grid_t[0] if whole else grid_t[-1] - step_s)
    stride = max(1, int(round(fs / TRACE_FS)))
    return grid_t[keep][::stride].astype(np.float32), y[keep][::stride].astype(np.float32)
