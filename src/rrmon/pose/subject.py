"""One tracked person: what pose found, the chest ROI, its block grids and absences.

A ``Subject`` holds one tracked person's state for the ``Tracker``
(``rrmon.pose.tracker``): the chest ROI (paper §III-B) and its 8×8 grid of blocks
(§III-C), the background blocks away from the subject, the re-anchoring offset that keeps
the series without a step when the ROI moves, the absences, and what the pose stage found
(``PoseRecord``, for the report).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from rrmon.config import SignalConfig
from rrmon.frames import Box, Channel, Frame
from rrmon.motion.map import (
    MotionMap,
)
from rrmon.pose.appearance import Appearance, snapshot, unchanged
from rrmon.pose.passes import UPRIGHT
from rrmon.pose.roi import ChestRoi, RoiFailure, box_iou
from rrmon.pose.types import KEYPOINTS, Person
from rrmon.signal.blocks import (
    INTENSITY,
    MIN_BACKGROUND_BLOCKS,
    MOTION,
    BlockGrid,
    BlockMotion,
    BlockSignals,
    Shift,
    background_grid,
    chest_grid,
    outside,
    sample_frame,
    shift_sensitivity,
)
from rrmon.signal.reasons import Reason

log = logging.getLogger(__name__)

LOST_AFTER = 3  # consecutive failed re-detections (1 s apart) before the subject is lost
MOTION_MAP = "motion_map"  # roi.method of a chest ROI placed by the motion map


@dataclass
class PoseRecord:
    """What the pose stage found, for the report."""

    model: str
    detections: int = 0
    inferences: int = 0  # pose model calls, every pass of every detection
    subject: str = ""
    keypoint_conf: dict[str, float] = field(default_factory=dict)
    keypoints_used: tuple[str, ...] = ()
    roi_method: str = ""
    roi_confidence: float | None = None
    pose_pass: str = ""  # the detection pass that found the subject (rrmon.pose.passes)
    motion: MotionMap | None = field(default=None, repr=False)
    failure: RoiFailure | None = None
    misses_kept: int = 0  # missed detections the unchanged view overruled (``Subject.missed``)
    frame_rgb: np.ndarray | None = field(default=None, repr=False)
    person: Person | None = field(default=None, repr=False)
    people: list[Person] = field(default_factory=list, repr=False)  # all in frame_rgb

    def found(
        self, person: Person, roi: ChestRoi, rgb: np.ndarray, how: str, pose_pass: str = UPRIGHT
    ) -> None:
        """Record the person and chest ROI that the subject's signals now come from.

        The ROI's confidence is the mean confidence of the keypoints it was built from.
        """
        self.failure = None
        self.subject = how
        self.person = person
        self.frame_rgb = rgb
        self.keypoints_used = roi.keypoints_used
        self.roi_method = roi.method
        self.pose_pass = pose_pass
        self.motion = None
        conf = [float(person.keypoints[KEYPOINTS[k], 2]) for k in roi.keypoints_used]
        self.roi_confidence = round(float(np.mean(conf)), 3) if conf else None
        self.keypoint_conf = {
            k: round(float(person.keypoints[i, 2]), 3) for k, i in KEYPOINTS.items()
        }

    def mapped(self, found: MotionMap, rgb: np.ndarray) -> None:
        """Record a chest ROI proposed by the motion map (pose found no usable torso)."""
        self.roi_method = MOTION_MAP
        self.roi_confidence = round(found.confidence, 3)
        self.keypoints_used = ()
        self.pose_pass = ""
        self.motion = found
        self.frame_rgb = rgb


class Subject:
    """One tracked person: chest ROI, block grids, re-anchoring and absences."""

    def __init__(
        self,
        signal: SignalConfig,
        shape: tuple[int, int],
        model: str,
        measures: tuple[str, ...] = (INTENSITY,),
        track_id: int | None = None,
    ) -> None:
        self.signal = signal
        self.measures = measures
        self.shape = shape
        self.track_id = track_id  # the person's identity with several people, else None
        self.record = PoseRecord(model=model)
        self.roi: Box | None = None
        self.roi_changes: list[float] = []
        self.roi_since: float | None = None  # when the first chest ROI was set
        self.absent: list[list[float]] = []  # [start, end] with end = inf while absent
        self.misses: list[float] = []  # times of consecutive failed re-detections
        self.appearance: Appearance | None = None  # the person's box when pose last found them
        self._grid: BlockGrid | None = None
        self._background: BlockGrid | None = None  # fixed from the first ROI on
        self._background_ok: np.ndarray | None = None  # its blocks clear of the subject
        self._offset: np.ndarray | None = None
        self._last_row: np.ndarray | None = None
        self._anchor_pending = False
        self._motion = (BlockMotion(), BlockMotion()) if MOTION in measures else None
        self._sensitivity_pending = False
        self.sensitivity: np.ndarray | None = None  # intensity per pixel of vertical shift
        self.px_per_m: float | None = None  # the subject's scale, from the torso keypoints
        # a pose-found subject counts as a person once a second detection has seen them
        # at the same place (``rrmon.pose.tracker``: persistence); a fixed ROI, the motion
        # map's agreeing maps and a ByteTrack identity are confirmed by their own rules
        self.confirmed = track_id is not None

    @property
    def counted(self) -> bool:
        """Whether this subject counts as a person: a chest ROI, and a detection that
        persisted (``confirmed``); a one-off detection is no one (issue 31, item 5)."""
        return self.roi is not None and self.confirmed

    @property
    def n_chest(self) -> int:
        """Chest columns at the start of each measure's part of a sample row."""
        return self._grid.size if self._grid is not None else 0

    @property
    def n_background(self) -> int:
        """Background columns after the chest columns of each measure's part."""
        return self._background.size if self._background is not None else 0

    @property
    def background(self) -> BlockGrid | None:
        """The background blocks (None without enough of them)."""
        return self._background

    @property
    def roi_px(self) -> int | None:
        """The smaller side of the chest ROI in pixels (None before there is one)."""
        if self.roi is None:
            return None
        x0, y0, x1, y1 = self.roi
        return min(x1 - x0, y1 - y0)

    @property
    def gone(self) -> bool:
        """Whether the subject is absent now (left the view and not seen since)."""
        return bool(self.absent) and self.absent[-1][1] == math.inf

    def set_roi(self, box: Box, t: float, person_box: Box) -> None:
        """Measure from ``box`` from now on; the series continues without a step."""
        s = self.signal
        if self.roi is not None:
            self.roi_changes.append(round(t, 3))
        else:
            self.roi_since = t
        self.roi = box
        self._grid = chest_grid(box, self.shape, s)
        self._sensitivity_pending = True
        self._anchor_pending = self._last_row is not None
        if self._background is None and self._last_row is None:
            self._background = background_grid(
                person_box, self.shape, s.grid_size, s.block_px, s.background_margin
            )
        if self._background is not None:
            self._background_ok = outside(self._background, person_box, s.background_margin)
        if self._motion is not None:
            self._motion[0].regrid(self._grid)
            if self._background is not None:
                self._motion[1].regrid(self._background)

    def sample(
        self, frame: Frame, channel: Channel, shift: Shift = (0, 0), back_shift: Shift = (0, 0)
    ) -> np.ndarray | None:
        """One sample row, or None without an ROI: for each of ``measures`` in turn, the
        chest blocks then the background blocks.

        ``intensity`` is the blocks' mean ``channel`` (paper §III-C), re-anchored after an
        ROI move so that the series continues without a step; ``motion`` their cumulative
        vertical displacement (``rrmon.signal.blocks.BlockMotion``), continuous by construction.
        The chest blocks are moved by the whole pixels ``shift`` and the background's by
        ``back_shift`` (the camera's motion since the ROI was set, ``rrmon.motion.camera``).
        A row holding non-finite values is returned as it is, for the caller to drop.
        """
        if self._grid is None:
            return None
        if self._sensitivity_pending:
            self.sensitivity = shift_sensitivity(frame, self._grid, channel)
            self._sensitivity_pending = False
        parts = []
        if INTENSITY in self.measures:
            parts.append(self._intensity(frame, channel, shift, back_shift))
        if self._motion is not None:
            chest, back = self._motion
            parts.append(chest.step(frame, shift))
            if self._background is not None:
                parts.append(back.step(frame, back_shift))
        return np.concatenate(parts)

    def _intensity(
        self, frame: Frame, channel: Channel, shift: Shift, back_shift: Shift
    ) -> np.ndarray:
        assert self._grid is not None
        row = sample_frame(frame, self._grid, channel, shift)
        if self._background is not None:
            row = np.concatenate([row, sample_frame(frame, self._background, channel, back_shift)])
        if not np.isfinite(row).all():
            return row
        if self._anchor_pending:
            # re-anchor: the new blocks continue from the old blocks' last level
            self._offset = self._last_row - row
            self._anchor_pending = False
        if self._offset is not None:
            row = row + self._offset
        self._last_row = row
        return row

    def signals(self, x: np.ndarray) -> dict[str, BlockSignals]:
        """Sample rows ``x`` split by measure: the chest columns, the background columns
        clear of the subject (None where too few are) and each chest block's response to
        a one-pixel vertical shift in that measure (``rrmon.breathing.detectability``)."""
        n, m = self.n_chest, self.n_background
        ok = self._background_ok
        out = {}
        for i, measure in enumerate(self.measures):
            part = x[:, i * (n + m) : (i + 1) * (n + m)]
            ref = None
            if ok is not None and ok.sum() >= MIN_BACKGROUND_BLOCKS:
                ref = part[:, n:][:, ok]
            sens = self.sensitivity if measure == INTENSITY else np.ones(n)
            out[measure] = BlockSignals(part[:, :n], ref, sens)
        return out

    def found(
        self,
        person: Person,
        roi: ChestRoi,
        rgb: np.ndarray,
        how: str,
        pose_pass: str,
        people: list[Person],
        t: float,
        move_iou: float,
        force: bool = False,
        frame: Frame | None = None,
    ) -> None:
        """A detection placed the subject: the ROI moves only when they really have.

        ``frame`` (the frame pose looked at, given for a detection in the upright view
        of the frame itself) keeps how the person's box looks, for ``missed`` to compare
        with (``rrmon.pose.appearance``). The turned and cropped passes are where a pose
        model's phantoms come from (issue 31, item 5), and the mean of the last frames
        still shows a person who left within it: a snapshot of either could keep an
        empty room's "person" in view, so such a detection keeps the last direct
        snapshot, and drops it where it moves the ROI (the snapshot's place is not
        theirs).
        """
        self.seen(t)
        if frame is not None:
            self.appearance = snapshot(frame, person.box)
        if force or self.roi is None or box_iou(self.roi, roi.box) < move_iou:
            if frame is None:
                self.appearance = None
            self.record.found(person, roi, rgb, how, pose_pass)
            self.px_per_m = roi.px_per_m
            self.record.people = people  # every face in the saved frame gets blurred
            box = tuple(int(round(v)) for v in person.box)
            self.set_roi(roi.box, t, person_box=box)

    def missed(self, t: float, frame: Frame | None = None) -> bool:
        """Count a failed re-detection at ``t``; True when it confirms a departure.

        Where ``frame`` still shows the person's box as pose last saw it
        (``rrmon.pose.appearance.unchanged``), the detector missed a person who stayed:
        no miss is counted, and those before it are no longer consecutive.
        """
        if frame is not None and unchanged(self.appearance, frame):
            self.misses = []
            self.record.misses_kept += 1
            return False
        self.misses.append(t)
        if len(self.misses) < LOST_AFTER:
            return False
        self.absent.append([self.misses[0], math.inf])
        self.misses = []
        return True

    def seen(self, t: float) -> None:
        """The subject is in view at ``t``: an ongoing absence ends."""
        self.misses = []
        if self.gone:
            self.absent[-1][1] = t

    def explain(self, reason: Reason | None, start: float, end: float) -> Reason | None:
        """The reason a window ``[start, end]`` gets, given its sample gate's ``reason``.

        No samples before any ROI is the pose stage's failure; a hole at the start of a
        window that began before the first ROI is not a frame gap; a window overlapping
        an absence is ``subject_lost``.
        """
        if reason == Reason.NO_SAMPLES and self.roi is None:
            failure = self.record.failure
            return Reason(failure.stage) if failure is not None else Reason.NO_PERSON
        if reason == Reason.FRAME_GAP and self.roi_since is not None and self.roi_since > start:
            return Reason.ROI_NOT_READY
        if reason is None and any(a < end and b > start for a, b in self.absent):
            return Reason.SUBJECT_LOST
        return reason
