"""The engine: frames in, window results out (paper §III, all stages).

One ``Engine`` serves offline analysis, live monitoring and study evaluation. Per frame
it does one vectorised reduction (64 block means of the chest ROI); every ``step_s`` it
analyses the last ``window_s`` seconds:

1. first kept frame: brightness B and pose → chest ROI (§III-A, §III-B); the first
   ``discard_frames`` frames are skipped (§III-C);
2. every frame: one sample row of the block signals, on the source's own clock;
3. every step: resample the window (plus ``history_s`` before it) to a uniform grid,
   band-pass (zero phase), keep the top-k by energy, score the SQI, estimate the rate,
   run the harmonic checks (§III-C…E);
4. every ``redetect_s``: pose again; the ROI moves only when the subject has, and the
   series is re-anchored so the move injects no step.

Filtering each window with its own history (rather than the whole recording at once, as
the paper does) is what lets a live monitor and an offline run give identical windows;
``benchmarks/accuracy.py`` measures how far this departs from whole-signal filtering.
Memory is bounded by the window buffer, not the length of the input.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from rrmon.config import Modality, Profile
from rrmon.extract import (
    MIN_BACKGROUND_BLOCKS,
    BlockGrid,
    background_grid,
    block_grid,
    channel_for,
    outside,
    sample_frame,
)
from rrmon.filtering import bandpass, remove_common, resample_uniform, top_k_by_energy
from rrmon.frames import Box, Frame
from rrmon.pose import KEYPOINTS, Person, PoseEstimator, choose_subject
from rrmon.rate import cross_window_check, window_rate
from rrmon.roi import ChestRoi, RoiFailure, box_iou, chest_roi
from rrmon.sqi import assess_window, znorm
from rrmon.timing import StageTimer

log = logging.getLogger(__name__)

TRACE_FS = 10.0  # Hz at which the strongest signal is kept for figures
NEIGHBOURS = 2  # accepted windows compared by the cross-window check
LOST_AFTER = 3  # consecutive failed re-detections (1 s apart) before the subject is lost


@dataclass(frozen=True, slots=True)
class WindowResult:
    """One analysed window (the report's ``windows`` entries, paper §III-D/E)."""

    index: int
    start_s: float
    end_s: float
    accepted: bool
    rr_bpm: float | None
    sqi: float
    spectral_flatness: float
    peak_prominence: float
    autocorr: float
    coverage: float
    harmonic_correction: str
    reason: str
    fps: float
    trace_t: np.ndarray = field(repr=False, compare=False)
    trace_y: np.ndarray = field(repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready fields (the trace is kept for figures, not written to reports)."""

        def num(v: float | None, nd: int = 4) -> float | None:
            return None if v is None or not math.isfinite(v) else round(float(v), nd)

        return {
            "index": self.index,
            "start_s": num(self.start_s, 3),
            "end_s": num(self.end_s, 3),
            "accepted": self.accepted,
            "rr_bpm": num(self.rr_bpm, 2),
            "sqi": num(self.sqi),
            "spectral_flatness": num(self.spectral_flatness),
            "peak_prominence": num(self.peak_prominence),
            "autocorr": num(self.autocorr),
            "coverage": num(self.coverage),
            "harmonic_correction": self.harmonic_correction or None,
            "reason": self.reason or None,
            "fps": num(self.fps, 2),
        }


@dataclass
class PoseRecord:
    """What the pose stage found, for the report."""

    model: str
    detections: int = 0
    subject: str = ""
    keypoint_conf: dict[str, float] = field(default_factory=dict)
    keypoints_used: tuple[str, ...] = ()
    roi_method: str = ""
    failure: RoiFailure | None = None
    frame_rgb: np.ndarray | None = field(default=None, repr=False)
    person: Person | None = field(default=None, repr=False)
    people: list[Person] = field(default_factory=list, repr=False)  # all in frame_rgb


class Engine:
    """Streaming respiratory-rate analysis of one camera; see the module docstring."""

    def __init__(
        self,
        profile: Profile,
        modality: Modality,
        pose: PoseEstimator | None = None,
        fixed_roi: Box | Callable[[tuple[int, int]], Box] | None = None,
        timer: StageTimer | None = None,
    ) -> None:
        if pose is None and fixed_roi is None:
            raise ValueError("Engine needs a pose estimator or a fixed ROI")
        self.profile = profile
        self.modality = modality
        self.thresholds = profile.thresholds_for(modality)
        self.channel = channel_for(modality)
        self.timer = timer or StageTimer()
        self._pose = pose
        self._fixed_roi = fixed_roi
        self.pose_record = PoseRecord(model=pose.name if pose else "fixed ROI (--roi)")

        self.frames_seen = 0
        self.frames_dropped = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self._t_offset = 0.0
        self.t0: float | None = None  # first kept frame, relative to t_first
        self.brightness: float | None = None
        self.shape: tuple[int, int] | None = None

        self.roi: Box | None = None
        self.roi_changes: list[float] = []
        self._grid: BlockGrid | None = None
        self._background: BlockGrid | None = None  # fixed from the first ROI on
        self._background_ok: np.ndarray | None = None  # its blocks clear of the subject
        self._offset: np.ndarray | None = None
        self._last_row: np.ndarray | None = None
        self._anchor_pending = False
        self._next_detect: float = 0.0
        self._absent: list[list[float]] = []  # [start, end] with end = inf while absent
        self._misses: list[float] = []  # times of consecutive failed re-detections
        self._roi_since: float | None = None  # when the first chest ROI was set

        self._t: list[float] = []
        self._x: list[np.ndarray] = []
        self._next_window = 0
        self.windows: list[WindowResult] = []
        self.warnings: list[str] = []

    # ------------------------------------------------------------------ per frame
    def push(self, frame: Frame) -> list[WindowResult]:
        """Consume one frame; return the windows that this frame completed."""
        t = self._clock(frame.t)
        if t is None:
            return []
        self.frames_seen += 1
        if self.frames_seen <= self.profile.signal.discard_frames:
            return []
        if self.t0 is None:
            self.t0 = t
            self.shape = frame.shape
            self.brightness = frame.brightness()
        if frame.shape != self.shape:
            self._warn(f"frame size changed to {frame.shape} at t={t:.2f} s; frame skipped")
            return []
        if t >= self._next_detect:
            self._detect(frame, t)
        if self._grid is not None:
            with self.timer.stage("signal"):
                row = sample_frame(frame, self._grid, self.channel)
                if self._background is not None:
                    row = np.concatenate([row, sample_frame(frame, self._background, self.channel)])
                if not np.isfinite(row).all():
                    self.frames_dropped += 1
                    self._warn("frames whose chest blocks held only non-finite pixels dropped")
                    return self._due_windows(t)
                if self._anchor_pending:
                    # re-anchor: the new blocks continue from the old blocks' last level
                    self._offset = self._last_row - row
                    self._anchor_pending = False
                if self._offset is not None:
                    row = row + self._offset
                self._last_row = row
                self._t.append(t)
                self._x.append(row)
        return self._due_windows(t)

    def finish(self) -> list[WindowResult]:
        """Flush a last window that ends within half a frame of the final sample."""
        if self.t_last is None or self.t0 is None:
            return []
        t_end = self.t_last - (self.t_first or 0.0)
        slack = 0.5 * self._frame_dt()
        return self._due_windows(t_end + slack)

    # ------------------------------------------------------------------ helpers
    def _clock(self, t_raw: float) -> float | None:
        """Source time → seconds since the first frame; drop repeats, re-base resets."""
        if not math.isfinite(t_raw):
            self.frames_dropped += 1
            return None
        if self.t_first is None:
            self.t_first = t_raw
        t = t_raw + self._t_offset
        if self.t_last is not None and t <= self.t_last:
            back = self.t_last - t
            if back > self.profile.window.max_gap_s:
                # a source clock that restarted: continue the timeline one frame later
                self._t_offset += back + self._frame_dt()
                self._warn(f"timestamps jumped back by {back:.2f} s; clock re-based")
                t = t_raw + self._t_offset
            else:
                self.frames_dropped += 1
                return None
        self.t_last = t
        return t - self.t_first

    def _frame_dt(self) -> float:
        if len(self._t) >= 2:
            return float(np.median(np.diff(self._t[-32:])))
        return 1.0 / 30.0

    def _warn(self, message: str) -> None:
        if message not in self.warnings:
            log.warning(message)
            self.warnings.append(message)

    def _detect(self, frame: Frame, t: float) -> None:
        """Pose → chest ROI; re-anchor the series when the ROI has really moved."""
        cfg = self.profile.pose
        if self._fixed_roi is not None:
            box = self._fixed_roi(frame.shape) if callable(self._fixed_roi) else self._fixed_roi
            self._next_detect = math.inf
            self._set_roi(box, t, person_box=box)
            if self.pose_record.frame_rgb is None:
                self.pose_record.frame_rgb = frame.rgb()
                self.pose_record.roi_method = "fixed (--roi)"
            return
        assert self._pose is not None
        with self.timer.stage("pose"):
            rgb = frame.rgb()
            people = self._pose.detect(rgb)
        rec = self.pose_record
        rec.detections += 1
        person, how = choose_subject(people, frame.shape)
        interval = cfg.redetect_s if cfg.redetect_s > 0 else math.inf
        # until a chest ROI is found, look again every second
        self._next_detect = t + (interval if self.roi is not None else min(interval, 1.0))
        if person is None:
            if self.roi is not None and not (self._absent and self._absent[-1][1] == math.inf):
                # one missed detection in a noisy frame is not a subject who left: look
                # again within a second and declare them gone after LOST_AFTER misses,
                # from the first miss on
                self._misses.append(t)
                self._next_detect = t + min(interval, 1.0)
                if len(self._misses) >= LOST_AFTER:
                    self._absent.append([self._misses[0], math.inf])
                    self._warn(f"subject left the view at t={self._misses[0]:.1f} s")
                    self._misses = []
            if rec.failure is None and self.roi is None:
                rec.failure = RoiFailure("pose_detection", "no person detected")
            return
        self._misses = []
        roi = chest_roi(person, frame.shape, cfg)
        if isinstance(roi, RoiFailure):
            if self.roi is None:
                rec.failure = roi
                rec.person, rec.frame_rgb, rec.subject = person, rgb, how
                rec.people = people
            return
        if self._absent and self._absent[-1][1] == math.inf:
            self._absent[-1][1] = t
        if self.roi is None or box_iou(self.roi, roi.box) < cfg.roi_move_iou:
            self._record_pose(rec, person, roi, rgb, how)
            rec.people = people  # every face in the saved frame gets blurred
            box = tuple(int(round(v)) for v in person.box)
            self._set_roi(roi.box, t, person_box=box)

    def _record_pose(
        self, rec: PoseRecord, person: Person, roi: ChestRoi, rgb: np.ndarray, how: str
    ) -> None:
        rec.failure = None
        rec.subject = how
        rec.person = person
        rec.frame_rgb = rgb
        rec.keypoints_used = roi.keypoints_used
        rec.roi_method = roi.method
        rec.keypoint_conf = {
            k: round(float(person.keypoints[i, 2]), 3) for k, i in KEYPOINTS.items()
        }

    def _set_roi(self, box: Box, t: float, person_box: Box) -> None:
        assert self.shape is not None
        s = self.profile.signal
        if self.roi is not None:
            self.roi_changes.append(round(t, 3))
        else:
            self._roi_since = t
        self.roi = box
        self._grid = block_grid(box, self.shape, s.grid_size, s.block_px)
        self._anchor_pending = self._last_row is not None
        if s.background_components > 0:
            if self._background is None and self._last_row is None:
                margin = s.background_margin
                self._background = background_grid(
                    person_box, self.shape, s.grid_size, s.block_px, margin
                )
            if self._background is not None:
                self._background_ok = outside(self._background, person_box, s.background_margin)

    # ------------------------------------------------------------------ windows
    def _window_bounds(self, k: int) -> tuple[float, float]:
        w = self.profile.window
        assert self.t0 is not None
        start = self.t0 + k * w.step_s
        return start, start + w.window_s

    def _due_windows(self, t: float) -> list[WindowResult]:
        out = []
        while self.t0 is not None:
            start, end = self._window_bounds(self._next_window)
            if t + 1e-9 < end:
                break
            with self.timer.stage("windows"):
                out.append(self._analyse(self._next_window, start, end))
            self._next_window += 1
        if out:
            self._trim(self._window_bounds(self._next_window)[0])
            self.windows.extend(out)
        return out

    def _trim(self, next_start: float) -> None:
        keep_from = next_start - self.profile.window.history_s
        i = 0
        while i < len(self._t) and self._t[i] < keep_from:
            i += 1
        if i:
            del self._t[:i], self._x[:i]

    def _rejected(self, k: int, start: float, end: float, reason: str, fps: float) -> WindowResult:
        empty = np.zeros(0)
        return WindowResult(
            k, start, end, False, None, 0.0, 1.0, 1.0, 0.0, 0.0, "", reason, fps, empty, empty
        )

    def _analyse(self, k: int, start: float, end: float) -> WindowResult:
        p = self.profile
        t = np.asarray(self._t)
        in_win = (t >= start - 1e-9) & (t <= end + 1e-9)
        tw = t[in_win]
        if tw.size < 4:
            reason = "no_person" if self.roi is None else "no_samples"
            if self.pose_record.failure is not None and self.roi is None:
                reason = self.pose_record.failure.stage
            return self._rejected(k, start, end, reason, 0.0)
        dts = np.diff(tw)
        fps = round(1.0 / float(np.median(dts)), 4)  # stable across clock rounding
        gaps = max(float(dts.max()), tw[0] - start, end - tw[-1])
        if fps < p.window.min_fps:
            return self._rejected(k, start, end, "low_frame_rate", fps)
        if gaps > p.window.max_gap_s:
            # a window that began before the chest ROI was found is not a frame gap
            late = self._roi_since is not None and self._roi_since > start
            return self._rejected(k, start, end, "roi_not_ready" if late else "frame_gap", fps)
        if any(a < end and b > start for a, b in self._absent):
            return self._rejected(k, start, end, "subject_lost", fps)
        seg = t >= start - p.window.history_s - 1e-9
        seg &= t <= end + 1e-9
        ts, xs = t[seg], np.asarray(self._x)[seg]
        grid_t, xu = resample_uniform(ts, xs, fps, end - (ts[-1] - ts[0]), end)
        band = p.signal.band_bpm
        filt = bandpass(xu, fps, band, p.signal.filter_order)
        n_win = int(round(p.window.window_s * fps)) + 1
        filt, grid_t = filt[-n_win:], grid_t[-n_win:]
        filt = self._chest_signals(filt)
        top = top_k_by_energy(filt, p.signal.top_k)
        strong = filt[:, top]
        sq, spec = assess_window(
            strong,
            fps,
            band,
            segment_s=p.window.welch_segment_s,
            nfft=p.window.nfft,
            weights=(p.sqi.w_flatness, p.sqi.w_prominence, p.sqi.w_autocorr),
            prominence_scale=p.sqi.prominence_scale,
            sqi_min=self.thresholds.sqi_min,
            flatness_max=self.thresholds.flatness_max,
            prominence_min=self.thresholds.prominence_min,
            spectrum=p.sqi.spectrum,
            min_coverage=p.sqi.min_coverage,
        )
        trace_t, trace_y = self._trace(grid_t, strong[:, 0], fps, first=k == 0 or not self.windows)
        rr, correction, accepted, reason = None, "", sq.accepted, sq.reason
        if accepted:
            est = window_rate(
                strong,
                fps,
                band,
                spec,
                nfft=p.window.nfft,
                harmonic_ratio=p.rate.harmonic_power_ratio,
            )
            if est is None:
                accepted, reason = False, "no_rate"
            else:
                previous = [w.rr_bpm for w in self.windows if w.accepted][-NEIGHBOURS:]
                rr, cross = cross_window_check(
                    est.rr_bpm,
                    previous,
                    spec,
                    tolerance=p.rate.cross_window_tolerance,
                    support=p.rate.cross_window_support,
                    resolution_hz=1.0 / p.window.window_s,
                )
                correction = cross or est.correction
        return WindowResult(
            index=k,
            start_s=start,
            end_s=end,
            accepted=accepted,
            rr_bpm=rr,
            sqi=sq.sqi,
            spectral_flatness=sq.spectral_flatness,
            peak_prominence=sq.peak_prominence,
            autocorr=sq.autocorr,
            coverage=sq.coverage,
            harmonic_correction=correction,
            reason=reason,
            fps=fps,
            trace_t=trace_t,
            trace_y=trace_y,
        )

    def _chest_signals(self, filt: np.ndarray) -> np.ndarray:
        """The chest columns, cleaned of the background's common modes when there are any."""
        n = self.profile.signal.grid_size**2
        chest = filt[:, :n]
        ok = self._background_ok
        if ok is None or ok.sum() < MIN_BACKGROUND_BLOCKS:
            return chest
        return remove_common(chest, filt[:, n:][:, ok], self.profile.signal.background_components)

    def _trace(
        self, grid_t: np.ndarray, y: np.ndarray, fs: float, first: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The newest step of the strongest signal (all of it for the first window)."""
        z = znorm(y)
        keep = grid_t >= (grid_t[0] if first else grid_t[-1] - self.profile.window.step_s)
        stride = max(1, int(round(fs / TRACE_FS)))
        return grid_t[keep][::stride].astype(np.float32), z[keep][::stride].astype(np.float32)


def run(
    frames: Iterable[Frame],
    engine: Engine,
    on_window: Callable[[WindowResult], None] | None = None,
    on_frame: Callable[[float], None] | None = None,
) -> list[WindowResult]:
    """Drive ``engine`` over ``frames``; decoding time is booked to the ``decode`` stage."""
    it = iter(frames)
    while True:
        with engine.timer.stage("decode"):
            frame = next(it, None)
        if frame is None:
            break
        for w in engine.push(frame):
            if on_window:
                on_window(w)
        if on_frame:
            on_frame(frame.t)
    for w in engine.finish():
        if on_window:
            on_window(w)
    return engine.windows
