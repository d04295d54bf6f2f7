"""The engine: frames in, window results out; it keeps time and nothing else (paper §III).

One ``Engine`` serves offline analysis, live monitoring and study evaluation:

1. every frame: the source's timestamp becomes engine time (``Clock``); the first
   ``discard_frames`` frames (at most ``discard_max_s`` seconds) are skipped (§III-C);
   the first kept frame gives the brightness B (§III-A);
2. every frame: the ``Tracker`` detects or re-detects the subject when due (§III-B); the
   camera's own motion is measured outside the people (``rrmon.motion.camera``, beyond the
   paper), the chest blocks follow it by whole pixels, and the subject's block means
   become one sample row of a bounded buffer, with the camera's pose;
3. every ``step_s``: ``rrmon.breathing.window.analyse_window`` judges the last ``window_s`` seconds
   (with ``history_s`` before them), given the rates of the last accepted windows and
   the camera's motion at the chest over them, and the robot's own motion over the
   window where it publishes it (``platform_motion``: IMU, odometry; ``rrmon.motion.platform``);
4. heart rate (issue 32; ``profile.pulse``, on by default): every frame, each tracked
   subject's face, from its pose keypoints, or the fixed ROI, is measured as skin on a
   crop of the frame (``rrmon.pulse.stream.measure_skin_crop``); every ``pulse.hop_s``
   ``rrmon.pulse.window.analyse_pulse`` judges the last ``pulse.window_s`` seconds,
   given the subject's last accepted breathing rate (breathing harmonics), the camera's
   motion verdict of the breathing windows over it and the robot's own motion there,
   and the vibration frequencies (the profile's, and the camera motion's measured
   frequency). The windows wait in ``take_pulse`` for the caller. Heart rate reads
   the breathing results and never writes them.

Memory is bounded: the buffer holds one window and its history, the engine the
``WindowHistory`` the next window needs (the last accepted rates, the breathing
baseline). The bounds hold whatever the timestamps say: a sample closer than
``1/window.max_fps`` to the one before is left out (timestamps 10 µs apart fill no
buffer), and a jump forward by hours yields at most ``MAX_HOLE_WINDOWS`` empty windows.
Results go to the caller (``push`` returns them); who keeps them is the
caller's choice (``run`` logs them all in a ``WindowLog``).
"""

from __future__ import annotations

import bisect
import logging
import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from rrmon.breathing.aggregate import WindowLog
from rrmon.breathing.gates import GATES
from rrmon.breathing.window import (
    WindowHistory,
    WindowMethod,
    WindowResult,
    analyse_window,
    sample_checks,
)
from rrmon.config import Modality, Profile
from rrmon.frames import Box, Frame, resized
from rrmon.motion.camera import EgoTracker, PacedTracker
from rrmon.motion.platform import PlatformCheck, PlatformFeed, platform_check
from rrmon.motion.registration import Chest, EgoSample, Follow, Registration, window_motion
from rrmon.pose import PoseEstimator
from rrmon.pose.subject import Subject
from rrmon.pose.tracker import Tracker
from rrmon.pulse.stream import SkinBuffer, measure_skin_crop
from rrmon.pulse.window import PulseSettings, PulseWindow, analyse_pulse
from rrmon.signal.blocks import MEASURES, channel_for
from rrmon.timing import StageTimer

log = logging.getLogger(__name__)

_DT_SAMPLES = 32  # recent samples whose median interval is the frame interval
MAX_HOLE_WINDOWS = 120  # windows reported inside one forward jump of the timestamps, at most


class Clock:
    """Source time → seconds since the first frame: drops repeats, re-bases resets.

    A timestamp that goes back by less than ``max_gap_s`` is a repeat (dropped); one that
    goes back further is a source clock that restarted: the timeline continues one frame
    later, with a warning.
    """

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self.t_first: float | None = None
        self.t_last: float | None = None
        self._offset = 0.0
        self.rebased: float | None = None  # the size of the last jump back, for a warning

    def __call__(self, t_raw: float, frame_dt: float) -> float | None:
        """Engine time of a frame stamped ``t_raw``, or None for a frame to drop."""
        if not math.isfinite(t_raw):
            return None
        if self.t_first is None:
            self.t_first = t_raw
        t = t_raw + self._offset
        if self.t_last is not None and t <= self.t_last:
            back = self.t_last - t
            if back <= self.max_gap_s:
                return None
            self._offset += back + frame_dt
            self.rebased = back
            t = t_raw + self._offset
        self.t_last = t
        return t - self.t_first

    def source_time(self, t: float) -> float:
        """The source's timestamp of engine time ``t`` (on the timeline since the last
        re-base)."""
        return t + (self.t_first or 0.0) - self._offset


@dataclass
class Series:
    """One subject's bounded sample buffer and what its next window needs from the past.

    With the camera's motion measured, each sample also keeps the camera's pose
    (``rrmon.motion.camera.EgoTracker.pose``), whether it was measured, the fit's residual,
    the displacement at the chest that the signals still carry, whether the blocks'
    shift changed at that sample (a step in block means that only the fit removes) and
    the estimate's precision.
    """

    min_dt: float = 0.0  # samples closer than this to the previous one are left out
    t: list[float] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    history: WindowHistory = field(default_factory=WindowHistory)
    analysed: int = 0  # windows analysed so far (the first keeps its whole trace)
    ego: list[EgoSample | None] = field(default_factory=list)

    def add(self, t: float, row: np.ndarray, ego=None) -> bool:
        """Keep the sample unless it follows the previous one within ``min_dt``."""
        if self.t and t - self.t[-1] < self.min_dt:
            return False
        self.t.append(t)
        self.x.append(row)
        self.ego.append(ego)
        return True

    def trim(self, keep_from: float) -> None:
        """Drop the samples before ``keep_from`` (no later window needs them)."""
        i = bisect.bisect_left(self.t, keep_from)
        if i:
            del self.t[:i], self.x[:i], self.ego[:i]


_Seen = tuple[float, float, bool | None, float | None]  # start, end, camera blocked, motion Hz
CAMERA_GATES = ("camera_explained", "camera_lost", "camera_zoom", "camera_turn", "platform_motion")


@dataclass
class Breath:
    """What a subject's heart-rate windows read of its breathing windows: the last
    accepted rate (its harmonics are no pulse), and the recent windows' camera-motion
    verdicts and measured motion frequencies.

    The pulse's ``camera_motion`` gate is a camera that moved more than the breathing
    window's compensation can vouch for (one of ``CAMERA_GATES`` failed), or the robot
    moving (``rrmon.motion.platform``): a standing robot's vibration, which moves a
    1080p chest by more than the breathing window's ``moving_fraction``, is for the
    skin's own alignment and the ``face_motion`` gate to judge (``rrmon.pulse.skin``).
    """

    rr_bpm: float | None = None
    recent: deque[_Seen] = field(default_factory=lambda: deque(maxlen=8))

    def update(self, w: WindowResult) -> None:
        if w.accepted and w.rr_bpm is not None:
            self.rr_bpm = w.rr_bpm
        blocked = None
        if w.camera_moving is not None or w.platform_motion_px is not None:
            blocked = any(not g.passed and g.gate in CAMERA_GATES for g in w.gates)
        self.recent.append((w.start_s, w.end_s, blocked, w.motion_hz))

    def _over(self, start: float, end: float) -> list[_Seen]:
        return [r for r in self.recent if r[0] < end and r[1] > start]

    def moving(self, start: float, end: float) -> bool | None:
        """Whether a breathing window over ``[start, end]`` found the camera moving
        beyond its compensation (None: none measured it)."""
        seen = [r[2] for r in self._over(start, end) if r[2] is not None]
        return any(seen) if seen else None

    @property
    def vibration_hz(self) -> tuple[float, ...]:
        """The camera motion's measured frequency of the last breathing window."""
        hz = self.recent[-1][3] if self.recent else None
        return (hz,) if hz is not None and hz > 0 else ()


class Engine:
    """Streaming respiratory-rate analysis of one camera; see the module docstring."""

    def __init__(
        self,
        profile: Profile,
        modality: Modality,
        pose: PoseEstimator | None = None,
        fixed_roi: Box | Callable[[tuple[int, int]], Box] | None = None,
        timer: StageTimer | None = None,
        platform_motion: PlatformFeed | None = None,
    ) -> None:
        self.profile = profile
        self.platform_motion = (
            platform_motion  # the robot's IMU / odometry samples, on the source's clock
        )
        self.modality = modality
        self.method = WindowMethod.from_profile(profile, modality)
        self.channel = channel_for(modality)
        self.timer = timer or StageTimer()
        self.warnings: list[str] = []
        self.tracker = Tracker(
            profile.pose,
            profile.signal,
            pose,
            fixed_roi,
            self.timer,
            self._warn,
            measures=MEASURES[profile.signal.measure],
            average_s=profile.pose.average_s[modality],
        )
        self.clock = Clock(profile.window.max_gap_s)
        self.frames_seen = 0
        self.frames_dropped = 0
        self.t0: float | None = None  # first kept frame, engine time
        self.brightness: float | None = None
        self.shape: tuple[int, int] | None = None
        self._series: dict[int, Series] = {}  # by id() of each tracked subject
        self._dt: deque[float] = deque(maxlen=_DT_SAMPLES)  # recent sample times
        self._dt_median: float | None = None  # their median interval (``_frame_dt``)
        self._next_window = 0
        self._min_dt = 0.999 / profile.window.max_fps  # every other frame of 2 × max_fps
        self.on_sample: Callable[[float, np.ndarray], None] | None = None  # taps every row
        e = profile.ego
        self.ego = (
            PacedTracker(EgoTracker(e.width_px, e.max_features, e.mask_margin), e.max_fps)
            if e.enabled
            else None
        )
        self.registration = Registration(e)  # the blocks follow the camera and the torso
        pc = profile.pulse
        self.pulse = PulseSettings(window_s=pc.window_s, hop_s=pc.hop_s) if pc.enabled else None
        self._fixed = fixed_roi is not None
        self._skin: dict[int, SkinBuffer] = {}  # by id() of each tracked subject
        self._breath: dict[int, Breath] = {}  # what each subject's pulse reads of breathing
        self._next_pulse = 0
        self._pulse_out: list[tuple[int | None, PulseWindow]] = []

    @property
    def subject(self) -> Subject | None:
        """The tracked subject (None before the first kept frame)."""
        return self.tracker.subject

    # ------------------------------------------------------------------ per frame
    def push(self, frame: Frame) -> list[WindowResult]:
        """Consume one frame; return the windows that this frame completed."""
        t = self.clock(frame.t, self._frame_dt())
        if self.clock.rebased is not None:
            self._warn(f"timestamps jumped back by {self.clock.rebased:.2f} s; clock re-based")
            self.clock.rebased = None
        if t is None:
            self.frames_dropped += 1
            return []
        self.frames_seen += 1
        if self._discarding(t):
            self.tracker.remember(frame)  # for a detection on the mean of recent frames
            return []
        if self.t0 is None:
            self.t0, self.shape, self.brightness = t, frame.shape, frame.brightness()
        if frame.shape != self.shape:
            self._warn(
                f"frame size changed from {self.shape[1]}×{self.shape[0]} to "
                f"{frame.shape[1]}×{frame.shape[0]}; frames are scaled to the first size"
            )
            frame = resized(frame, self.shape)
        primary = self.tracker.observe(frame, t, self.channel)
        moved = self._egomotion(frame, t)
        with self.timer.stage("signal"):
            for subject in self.tracker.subjects():
                f = self._follow(subject, frame, t, moved)
                row = subject.sample(frame, self.channel, f.chest, f.background)
                if row is None:
                    continue
                if not np.isfinite(row).all():
                    self.frames_dropped += subject is primary
                    self._warn("frames whose chest blocks held only non-finite pixels dropped")
                    continue
                series = self._series.setdefault(id(subject), Series(self._min_dt))
                if not series.add(t, row, f.ego):
                    continue
                if subject is primary:
                    self._dt.append(t)
                    self._dt_median = None
                    if self.on_sample is not None:
                        self.on_sample(t, row)
        if self.pulse is not None and self.modality != Modality.THERMAL:
            with self.timer.stage("pulse"):
                self._measure_skin(frame, t)
        out = self._due_windows(t)
        self._due_pulse(t)
        return out

    # ------------------------------------------------------------------ heart rate
    def _measure_skin(self, frame: Frame, t: float) -> None:
        """One sample of each tracked subject's skin (module docstring, step 4): the
        fixed ROI as skin, or the face of the subject's pose keypoints (given once per
        detection; between detections the held mask follows the skin)."""
        gray = self.modality == Modality.NIR

        def crop(box: Box) -> np.ndarray:
            return frame.crop(box, gray=gray)

        for subject in self.tracker.subjects():
            buf = self._skin.setdefault(id(subject), SkinBuffer(channels=1 if gray else 3))
            if subject.roi is None:  # lost, or not yet found: no skin this frame
                buf.add(t, None)
                continue
            if self._fixed:
                sample, buf.state = measure_skin_crop(
                    crop, frame.shape, roi=subject.roi, state=buf.state
                )
            else:
                person = subject.record.person
                fresh = person is not None and person is not buf.person
                buf.person = person
                keypoints = person.keypoints if fresh else None  # type: ignore[union-attr]
                if person is None:
                    sample = None
                else:
                    sample, buf.state = measure_skin_crop(
                        crop, frame.shape, keypoints=keypoints, state=buf.state
                    )
            buf.add(t, sample)

    def take_pulse(self) -> list[tuple[int | None, PulseWindow]]:
        """The heart-rate windows completed since the last call, each with its person's
        identity (None: the single subject), in time order."""
        out, self._pulse_out = self._pulse_out, []
        return out

    def _pulse_bounds(self, k: int) -> tuple[float, float]:
        assert self.t0 is not None and self.pulse is not None
        end = self.t0 + self.pulse.window_s + k * self.pulse.hop_s
        return end - self.pulse.window_s, end

    def _due_pulse(self, t: float) -> None:
        """Judge every heart-rate window that ends by ``t`` (at most
        ``MAX_HOLE_WINDOWS`` of those a jump of time leaves due)."""
        s = self.pulse
        if s is None or self.t0 is None:
            return
        due = math.floor((t + 1e-9 - self.t0 - s.window_s) / s.hop_s) + 1
        if due - self._next_pulse > MAX_HOLE_WINDOWS:
            self._next_pulse = due - MAX_HOLE_WINDOWS
        done = False
        while self._next_pulse < due:
            start, end = self._pulse_bounds(self._next_pulse)
            with self.timer.stage("pulse"):
                for subject in self.tracker.subjects():
                    w = self._analyse_pulse(subject, start, end)
                    if w is not None:
                        self._pulse_out.append((subject.track_id, w))
            self._next_pulse += 1
            done = True
        if done:
            keep_from = self._pulse_bounds(self._next_pulse)[0]
            for buf in self._skin.values():
                buf.trim(keep_from)

    def _analyse_pulse(self, subject: Subject, start: float, end: float) -> PulseWindow | None:
        """One subject's heart-rate window; None for a person who appeared after it began."""
        assert self.pulse is not None
        if subject is not self.tracker.subject and (
            subject.roi_since is None or subject.roi_since > start
        ):
            return None
        buf = self._skin.get(id(subject))
        breath = self._breath.get(id(subject), Breath())
        moving = breath.moving(start, end)
        platform = self._platform_check(subject, start, end)
        if platform is not None:
            moving = bool(moving) or platform.moving
        channels = buf.channels if buf is not None else 3
        track = buf.track() if buf is not None else SkinBuffer(channels).track()
        vibration = (*self.profile.pulse.vibration_hz, *breath.vibration_hz)
        w = analyse_pulse(
            track,
            start,
            end,
            modality=self.modality,
            rr_bpm=breath.rr_bpm,
            vibration_hz=vibration,
            camera_moving=moving,
            settings=self.pulse,
            whole_trace=buf is None or buf.analysed == 0,
        )
        if buf is not None:
            buf.analysed += 1
        return w

    def _egomotion(self, frame: Frame, t: float) -> tuple[bool, float, float] | None:
        """Measure the camera's motion up to ``frame`` outside everyone's boxes: whether it
        was measured, the fit's residual and its precision; None without ego-motion or
        where it is not measurable (``rrmon.motion.camera.EgoTracker.step``: too little scene,
        too few corners above the noise): a window holding such a frame is judged as
        from a still camera, as without ego-motion."""
        if self.ego is None:
            return None
        boxes = []
        for subject in self.tracker.subjects():
            rec = subject.record
            people = rec.people or ([rec.person] if rec.person is not None else [])
            boxes += [tuple(int(round(v)) for v in p.box) for p in people]
            if subject.roi is not None:
                boxes.append(subject.roi)
        with self.timer.stage("egomotion"):
            m = self.ego.step(frame, boxes, t, self._frame_dt())
        return (m.ok, m.residual_px, m.precision_px) if self.ego.measurable else None

    def _follow(
        self, subject: Subject, frame: Frame, t: float, moved: tuple[bool, float, float] | None
    ) -> Follow:
        """``subject``'s blocks registered to the camera's motion up to ``frame``
        (``rrmon.motion.registration``); a redrawn ROI is set on the subject."""
        if moved is None or self.ego is None or subject.roi is None:
            return self.registration.still(id(subject), subject.roi)
        person = subject.record.person
        grid = subject.background
        chest = Chest(
            subject.roi,
            person.box if person is not None else None,
            grid.centres if grid is not None else None,
        )

        def reframe(roi: Box, person_box: Box) -> None:
            subject.set_roi(roi, t, person_box=person_box)

        pose = self.ego.pose.copy()
        return self.registration.follow(id(subject), chest, frame, t, pose, moved, reframe)

    def _discarding(self, t: float) -> bool:
        """Whether a frame at ``t`` falls in the paper's discarded start (§III-C).

        The paper drops the first 30 frames against exposure transients: one second at
        30 fps. At a low frame rate that would be many seconds, so the discard also ends
        ``discard_max_s`` after the first frame (10 fps and faster are unaffected).
        """
        if self.t0 is not None:
            return False
        s = self.profile.signal
        if self.frames_seen > s.discard_frames:
            return False
        if t < s.discard_max_s:
            return True
        if self.frames_seen <= s.discard_frames:
            self._warn(
                f"low frame rate: discarded the first {self.frames_seen - 1} frames "
                f"({s.discard_max_s:g} s) rather than {s.discard_frames}"
            )
        return False

    def finish(self) -> list[WindowResult]:
        """Flush a last window that ends within half a frame of the final sample."""
        if self.clock.t_last is None or self.t0 is None:
            return []
        t_end = self.clock.t_last - (self.clock.t_first or 0.0)
        out = self._due_windows(t_end + 0.5 * self._frame_dt())
        self._due_pulse(t_end + 0.5 * self._frame_dt())
        return out

    def _frame_dt(self) -> float:
        """The median interval of the recent samples (1/30 s before two), computed once
        per new sample: the clock and ego-motion ask for it every frame."""
        if self._dt_median is None:
            dt = float(np.median(np.diff(self._dt))) if len(self._dt) >= 2 else 1.0 / 30.0
            self._dt_median = dt
        return self._dt_median

    def _warn(self, message: str) -> None:
        if message not in self.warnings:
            log.warning(message)
            self.warnings.append(message)

    # ------------------------------------------------------------------ windows
    def _window_bounds(self, k: int) -> tuple[float, float]:
        w = self.profile.window
        assert self.t0 is not None
        start = self.t0 + k * w.step_s
        return start, start + w.window_s

    def _due_windows(self, t: float) -> list[WindowResult]:
        out = []
        self._skip_hole(t)
        while self.t0 is not None:
            start, end = self._window_bounds(self._next_window)
            if t + 1e-9 < end:
                break
            with self.timer.stage("windows"):
                for subject in self.tracker.subjects():
                    w = self._analyse(subject, self._next_window, start, end)
                    if w is not None:
                        out.append(w)
            self._next_window += 1
        if out:
            keep_from = self._window_bounds(self._next_window)[0] - self.profile.window.history_s
            for series in self._series.values():
                series.trim(keep_from)
        return out

    def _skip_hole(self, t: float) -> None:
        """Pass over all but ``MAX_HOLE_WINDOWS`` of the windows a jump of time leaves due.

        Windows that lie inside a hole of the timestamps have no samples; a jump forward
        by a day would otherwise make thousands of them, one per ``step_s``.
        """
        if self.t0 is None:
            return
        w = self.profile.window
        due = math.floor((t + 1e-9 - self.t0 - w.window_s) / w.step_s) + 1
        if due - self._next_window <= MAX_HOLE_WINDOWS:
            return
        skipped = due - MAX_HOLE_WINDOWS - self._next_window
        self._next_window += skipped
        self._warn(
            f"timestamps jump forward to t={t:.1f} s: {skipped} windows with no samples "
            "left out of the report"
        )

    def _analyse(self, subject: Subject, k: int, start: float, end: float) -> WindowResult | None:
        """Window ``k`` of one subject; None for a person who appeared after it began."""
        others = subject is not self.tracker.subject
        if others and (subject.roi_since is None or subject.roi_since > start):
            return None  # a person found later starts with their first full window
        series = self._series.get(id(subject), Series())
        t = np.asarray(series.t)
        fps, checks = sample_checks(t, start, end, self.method)
        gate = GATES.reason(checks)
        reason = subject.explain(gate, start, end)
        if reason is not None:
            w = WindowResult.rejected(k, start, end, reason, fps, checks)
            return replace(w, person_id=subject.track_id)
        signals = subject.signals(np.asarray(series.x))
        unmeasured, subject_px = None, None
        if self.ego is not None and subject.roi is not None and None in series.ego:
            assert self.shape is not None
            unmeasured = self.shape[1]  # the chest's own fast motion stands witness
        elif self.ego is not None and subject.roi is not None:
            assert self.shape is not None
            motion, subject_px = window_motion(
                t, series.ego, subject.roi, self.shape, start, end, tuple(signals)
            )
            signals = {n: replace(s, ego=motion.get(n, s.ego)) for n, s in signals.items()}
        w, series.history = analyse_window(
            t,
            signals,
            start=start,
            end=end,
            method=self.method,
            history=series.history,
            px_per_m=subject.px_per_m,
            index=k,
            whole_trace=series.analysed == 0,
            platform=self._platform_check(subject, start, end),
            unmeasured_width_px=unmeasured,
        )
        series.analysed += 1
        if self.pulse is not None:
            self._breath.setdefault(id(subject), Breath()).update(w)
        return replace(w, person_id=subject.track_id, subject_motion_px=subject_px)

    def _platform_check(self, subject: Subject, start: float, end: float) -> PlatformCheck | None:
        """The robot's own motion over ``[start, end]`` (``rrmon.motion.platform``) at
        ``subject``'s chest, or None without samples covering it."""
        feed = self.platform_motion
        if feed is None or self.shape is None:
            return None
        width, e = self.shape[1], self.profile.ego
        a, b = self.clock.source_time(start), self.clock.source_time(end)
        check = platform_check(
            feed.samples(a, b),
            a,
            b,
            focal_px=feed.focal_px(width, e.hfov_deg),
            threshold_px=e.moving_fraction * width,
            max_gap_s=self.profile.window.max_gap_s,
            px_per_m=subject.px_per_m,
        )
        if check is None:
            self._warn(
                "the robot's IMU/odometry samples do not cover some windows (their stamps "
                "must be on the camera's clock); those are judged by the image alone"
            )
        return check


def run(
    frames: Iterable[Frame],
    engine: Engine,
    on_window: Callable[[WindowResult], None] | None = None,
    on_frame: Callable[[float], None] | None = None,
) -> WindowLog:
    """Drive ``engine`` over ``frames``; returns the log of every window it produced.

    Decoding time is booked to the ``decode`` stage.
    """
    log = WindowLog()

    def emit(w: WindowResult) -> None:
        log.add(w)
        if on_window:
            on_window(w)

    it = iter(frames)
    while True:
        with engine.timer.stage("decode"):
            frame = next(it, None)
        if frame is None:
            break
        for w in engine.push(frame):
            emit(w)
        for person_id, pw in engine.take_pulse():
            log.add_pulse(person_id, pw)
        if on_frame:
            on_frame(frame.t)
    for w in engine.finish():
        emit(w)
    for person_id, pw in engine.take_pulse():
        log.add_pulse(person_id, pw)
    return log
