"""Subject tracking: who is measured, where their chest is, and when they are gone.

Paper §III-B finds the subject and the chest ROI once. A robot's view changes, so beyond
the paper the ``Tracker`` runs pose again every ``pose.redetect_s`` seconds:

* until a chest ROI is found it looks again every second;
* the ROI moves only when the subject has (IoU below ``pose.roi_move_iou``), and the
  block signals are re-anchored so that the move injects no step;
* a subject counts as gone after ``rrmon.pose.subject.LOST_AFTER`` consecutive missed
  detections a second apart (one miss in a noisy low-light frame is not a departure),
  from the first miss on;
  windows overlapping an absence are rejected with ``subject_lost``;
* each detection runs the passes of ``pose.passes`` (``rrmon.pose.passes``: the frame
  turned by 90° and 270°, an enlarged crop) until one gives a chest ROI; while nothing is
  found the extra passes run at most every ``PASSES_EVERY_S``, the upright one every
  second; where the frame shows nobody and ``pose.average_s`` is set for the modality
  (NIR, low-light), the same passes run again on the mean of the last frames (``pose.pass``
  then ends in ``_mean``);
* while pose gives no chest ROI, the means of a dense whole-frame grid are collected;
  from ``pose.motion_map_s`` seconds on, the motion map (``rrmon.motion.map``) is judged
  every ``MAP_EVERY_S`` and two maps in a row that agree place the chest ROI
  (``roi.method`` "motion_map"); pose keeps looking every ``redetect_s``, with an
  enlarged crop around the map's box, and a keypoint ROI replaces the map's as soon as
  one is found.

A detection by an extra pass (the frame turned, or cropped and enlarged: views the model
was not trained on) counts as a person only when it persists (issue 31, item 5: an empty
room must be ``no_person``, and its phantom came from the rotated passes): a pose model's
false positives there are one-off, a casualty is still. A detection in the upright view
counts at once, as it always did: a person found once in the upright frame and then lost
(a thermal subject the detector sees only now and then) is not called ``no_person``,
the claim that nobody is there, but stays a person without a reliable signal.
This is the tentative-track rule of multi-object trackers (SORT, Bewley et al. 2016,
``min_hits``; DeepSORT, Wojke et al. 2017, ``n_init``; ByteTrack, Zhang et al. 2022,
whose new tracks are activated by the next frame that matches them), at the
re-detection rate: a person whose torso gives a chest ROI (the keypoint plausibility of
``rrmon.pose.roi.chest_roi``: shoulders and hips or their stand-ins, a torso that does
not collapse to a point) is tracked at once, so a real subject loses no samples, but
counts as a person (``Subject.confirmed``, ``Subject.counted``) only once another
detection within ``PERSIST_S`` seconds has found a person at the same place (boxes
overlapping by IoU ≥ ``PERSIST_IOU``, the re-finding rule of ``rrmon.pose.identity``).
Likewise a person those passes find whose keypoints give no chest ROI is reported as a
keypoint failure only when seen twice. An unconfirmed subject without a rate is ``no_person``. With
``pose.redetect_s`` 0 (never look again) there is nothing to persist over: the first
detection counts.

A ``Subject`` (``rrmon.pose.subject``) holds one tracked person's state. A fixed ROI
(``fixed_roi``) replaces pose detection altogether.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from rrmon.config import MAX_AVERAGE_FRAMES, PoseConfig, SignalConfig
from rrmon.frames import Box, Channel, Frame
from rrmon.motion.map import (
    MAP_FS,
    MotionBuffer,
    MotionGrid,
    MotionMap,
    agree,
    cell_gradients,
    motion_grid,
    motion_map,
)
from rrmon.pose.passes import UPRIGHT, PassOutcome, chain, find_subject
from rrmon.pose.roi import ChestRoi, RoiFailure, box_iou, chest_roi
from rrmon.pose.subject import MOTION_MAP, Subject
from rrmon.pose.types import Person, PoseEstimator
from rrmon.signal.blocks import (
    INTENSITY,
    expand,
    sample_frame,
)
from rrmon.timing import StageTimer

log = logging.getLogger(__name__)

RETRY_S = 1.0  # re-detection interval while no chest ROI is known or after a miss
FIXED_ROI = "fixed ROI"
MEAN = "mean"  # suffix of pose.pass for a subject found on the mean of recent frames
PASSES_EVERY_S = 5.0  # while nothing is found, the extra detection passes run this often
MAP_EVERY_S = 5.0  # how often the motion map is judged while it is collecting
PERSIST_S = 30.0  # a detection is confirmed by another this recent at the same place
PERSIST_IOU = 0.3  # "the same place": person boxes this close (rrmon.pose.identity)


class Tracker:
    """Detection and re-detection of the subject; see the module docstring."""

    def __init__(
        self,
        cfg: PoseConfig,
        signal: SignalConfig,
        pose: PoseEstimator | None = None,
        fixed_roi: Box | Callable[[tuple[int, int]], Box] | None = None,
        timer: StageTimer | None = None,
        warn: Callable[[str], None] = log.warning,
        measures: tuple[str, ...] = (INTENSITY,),
        average_s: float = 0.0,
    ) -> None:
        if pose is None and fixed_roi is None:
            raise ValueError("Tracker needs a pose estimator or a fixed ROI")
        self.timer = timer or StageTimer()
        self._warn = warn
        self._measures = measures
        self.cfg = cfg
        self.signal = signal
        self._pose = pose
        self._fixed_roi = fixed_roi
        self.model = pose.name if pose is not None else FIXED_ROI
        self.subject: Subject | None = None  # the primary subject: the report's top level
        self.others: dict[int, Subject] = {}  # everyone else, by identity (--people all)
        self._identities = None
        if cfg.people == "all" and pose is not None:
            from rrmon.pose.identity import Identities

            self._identities = Identities(cfg)
        self._next_detect = 0.0
        self._next_passes = 0.0  # when the extra passes may run again while nothing is found
        self._last_pass: str | None = None
        self._motion_grid: MotionGrid | None = None
        self._motion: MotionBuffer | None = None
        self._next_map = 0.0
        self._last_map: MotionMap | None = None
        self._average_s = average_s if pose is not None else 0.0
        self._recent: deque[Frame] = deque(maxlen=MAX_AVERAGE_FRAMES)
        self._sightings: deque[tuple[float, Box]] = deque()  # (t, person box), PERSIST_S

    def _persists(self, person: Person, t: float) -> bool:
        """Record a sighting of ``person`` at ``t``; whether an earlier one within
        ``PERSIST_S`` saw a person at the same place (see the module docstring)."""
        while self._sightings and t - self._sightings[0][0] > PERSIST_S:
            self._sightings.popleft()
        box = tuple(int(round(v)) for v in person.box)
        again = any(box_iou(b, box) >= PERSIST_IOU for _, b in self._sightings)
        self._sightings.append((t, box))
        return again or self.cfg.redetect_s <= 0

    def observe(self, frame: Frame, t: float, channel: Channel = "gray") -> Subject:
        """Look at a frame (``t`` on the engine's clock); detects when it is due.

        ``channel`` is the one the signals are measured in (the motion map uses it too).
        """
        if self.subject is None:
            self.subject = Subject(self.signal, frame.shape, self.model, self._measures)
        self.remember(frame)
        if t >= self._next_detect:
            self._detect(frame, t)
        if self._mapping():
            self._map(frame, t, channel)
        return self.subject

    def remember(self, frame: Frame) -> None:
        """Keep ``frame`` for the detection mean (``pose.average_s``), where there is one."""
        if self._average_s > 0:
            if self._recent and self._recent[-1].shape != frame.shape:
                self._recent.clear()
            self._recent.append(frame)
            while frame.t - self._recent[0].t >= self._average_s:
                self._recent.popleft()  # only the last average_s seconds are kept

    def subjects(self) -> list[Subject]:
        """The primary subject, then everyone else by identity."""
        first = [self.subject] if self.subject is not None else []
        return first + [self.others[k] for k in sorted(self.others)]

    def _mapping(self) -> bool:
        """Whether the motion map is collecting: pose tried and found no chest ROI."""
        subject = self.subject
        return (
            self.cfg.motion_map_s > 0
            and self._pose is not None
            and subject is not None
            and subject.roi is None
            and subject.record.failure is not None
        )

    def _map(self, frame: Frame, t: float, channel: Channel) -> None:
        """Collect one frame's dense-grid means; judge the map when it is due."""
        subject = self.subject
        assert subject is not None
        rec = subject.record
        with self.timer.stage("motion_map"):
            if self._motion_grid is None or self._motion is None:
                self._motion_grid = motion_grid(frame.shape)
                self._motion = MotionBuffer(self.cfg.motion_map_s)
            grid, buf = self._motion_grid, self._motion
            row = sample_frame(frame, grid.blocks, channel)
            if not np.isfinite(row).all():
                return
            buf.add(t, row)
            if buf.seconds + 1.0 / MAP_FS < self.cfg.motion_map_s or t < self._next_map:
                return
            self._next_map = t + MAP_EVERY_S
            person = rec.person
            where = grid.inside(expand(person.box, 0.1)) if person is not None else None
            slopes = cell_gradients(frame, grid, channel)
            found = motion_map(buf.signals(), MAP_FS, grid, self.signal.band_bpm, where, slopes)
        previous, self._last_map = self._last_map, found if found.found else None
        if not found.found:
            log.debug("motion map: %s", found.detail)
            return
        if previous is None or not agree(previous, found):
            return  # acted on only when the next map, MAP_EVERY_S later, agrees
        assert found.box is not None
        rec.mapped(found, frame.rgb())
        subject.confirmed = True  # two agreeing maps, MAP_EVERY_S apart, persisted
        subject.px_per_m = None  # no keypoints: the map's subject has no known scale
        person_box = tuple(int(round(v)) for v in person.box) if person is not None else found.box
        subject.set_roi(found.box, t, person_box=person_box)
        self._next_detect = t + (self.cfg.redetect_s if self.cfg.redetect_s > 0 else math.inf)
        buf.clear()

    def _detect(self, frame: Frame, t: float) -> None:
        """Pose → chest ROI; the ROI moves only when the subject really has."""
        subject = self.subject
        assert subject is not None
        rec = subject.record
        if self._fixed_roi is not None:
            fixed = self._fixed_roi
            box = fixed(frame.shape) if callable(fixed) else fixed
            self._next_detect = math.inf
            subject.set_roi(box, t, person_box=box)
            subject.confirmed = True  # the user's ROI: no detection to doubt
            if rec.frame_rgb is None:
                rec.frame_rgb = frame.rgb()
                rec.roi_method = "fixed"
            return
        assert self._pose is not None
        mapped = rec.roi_method == MOTION_MAP
        full = subject.roi is not None or t >= self._next_passes
        # nothing found: the extra passes ran less than PASSES_EVERY_S ago
        passes = self.cfg.passes if full else chain(self._last_pass or self.cfg.passes[0])
        hint = rec.person.box if rec.person is not None else (subject.roi if mapped else None)
        with self.timer.stage("pose"):
            rgb = frame.rgb()
            outcome = find_subject(self._pose, rgb, self.cfg, passes, self._last_pass, hint)
            label = ""  # how pose.pass names the pass: "upright", or "upright_mean" …
            mean = self._mean_image(frame) if outcome.person is None else None
            if mean is not None:
                again = find_subject(self._pose, mean, self.cfg, passes, self._last_pass, hint)
                spent = outcome.inferences + again.inferences
                if again.person is not None:
                    rgb, outcome, label = mean, again, f"{again.pass_name}_{MEAN}"
                outcome = replace(outcome, inferences=spent)
        if full:
            self._next_passes = t + PASSES_EVERY_S
        rec.detections += 1
        rec.inferences += outcome.inferences
        person, how, roi = outcome.person, outcome.how, outcome.roi
        # a snapshot only from the upright view of the frame itself (Subject.found)
        direct = frame if outcome.pass_name == UPRIGHT and not label else None
        if self._identities is not None:
            person, roi = self._everyone(outcome, rgb, frame, t, direct)
        interval = self.cfg.redetect_s if self.cfg.redetect_s > 0 else math.inf
        self._next_detect = t + (interval if subject.roi is not None else min(interval, RETRY_S))
        if person is None:
            if subject.roi is not None and not subject.gone and not mapped:
                # the motion map's subject was never seen by pose: no miss to count
                self._next_detect = t + min(interval, RETRY_S)
                if subject.missed(t, frame):
                    self._warn(f"subject left the view at t={subject.absent[-1][0]:.1f} s")
            if rec.failure is None and subject.roi is None:
                rec.failure = RoiFailure("pose_detection", "no person detected")
            return
        subject.misses = []
        persists = self._persists(person, t) or outcome.pass_name == UPRIGHT
        if isinstance(roi, RoiFailure):
            if subject.roi is None and persists:  # a one-off box is nobody's keypoints
                rec.failure = roi
                rec.person, rec.frame_rgb, rec.subject = person, rgb, how
                rec.people = outcome.people
            return
        self._last_pass = outcome.pass_name
        subject.found(
            person, roi, rgb, how, label or outcome.pass_name, outcome.people, t,
            self.cfg.roi_move_iou, force=mapped, frame=direct,
        )  # fmt: skip
        subject.confirmed = subject.confirmed or persists

    def _mean_image(self, frame: Frame) -> np.ndarray | None:
        """The mean of the frames of the last ``average_s`` seconds up to ``frame``
        (``pose.average_s``: sensor noise averages out, a nearly still person stays), for
        the passes to try again where the frame itself showed nobody; None without one."""
        if len(self._recent) < 2:
            return None
        total = np.zeros((*frame.shape, 3), np.float32)
        for f in self._recent:
            total += f.rgb()
        return np.clip(total / len(self._recent) + 0.5, 0, 255).astype(np.uint8)

    def _everyone(
        self,
        outcome: PassOutcome,
        rgb: np.ndarray,
        frame: Frame,
        t: float,
        direct: Frame | None,
    ) -> tuple[Person | None, ChestRoi | RoiFailure]:
        """Identities for everyone the pass found (``pose.people: all``); the primary's.

        The primary subject keeps the identity it was first chosen with (largest box ×
        confidence); each other person gets a subject of their own, up to
        ``pose.max_people``; a subject not in this pass counts a missed detection.
        Returns the primary's person and ROI for the single-subject logic.
        """
        assert self._identities is not None and self.subject is not None
        shape = frame.shape
        people = sorted(outcome.people, key=lambda p: -p.area * p.score)[: self.cfg.max_people]
        ids = self._identities.assign(people)
        primary = self.subject
        if primary.track_id is None and outcome.person is not None:
            picked = [i for p, i in zip(people, ids, strict=True) if p is outcome.person]
            primary.track_id = picked[0] if picked else None
        person: Person | None = None
        roi: ChestRoi | RoiFailure = RoiFailure("pose_detection", "the subject is not in view")
        seen = set()
        for p, pid in zip(people, ids, strict=True):
            if pid is None:
                continue  # not confirmed yet: the next pass that sees them again will
            seen.add(pid)
            if pid == primary.track_id:
                person = p
                roi = outcome.roi if p is outcome.person else chest_roi(p, shape, self.cfg)
                continue
            other = self.others.get(pid)
            if other is None:
                if len(self.others) + 1 >= self.cfg.max_people:
                    continue
                other = Subject(self.signal, shape, self.model, self._measures, track_id=pid)
                self.others[pid] = other
            other.record.detections += 1
            got = chest_roi(p, shape, self.cfg)
            if isinstance(got, ChestRoi):
                other.misses = []
                other.found(p, got, rgb, "tracked identity", outcome.pass_name, people, t,
                            self.cfg.roi_move_iou, frame=direct)  # fmt: skip
        for pid, other in self.others.items():
            if (
                pid not in seen
                and other.roi is not None
                and not other.gone
                and other.missed(t, frame)
            ):
                self._warn(f"person {pid} left the view at t={other.absent[-1][0]:.1f} s")
        if primary.track_id is None:
            return outcome.person, outcome.roi
        return person, roi
