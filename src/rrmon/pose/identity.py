"""Who is who across re-detections: ByteTrack, run at the re-detection rate.

With ``--people all`` every person gets an identity that persists while they stay in
view, move a little, or are missed for a few detections (issue 14). The association is
ByteTrack (Zhang et al., ECCV 2022: Kalman-predicted boxes matched by IoU, low-confidence
detections kept for a second pass) as ``supervision`` 0.30 ports it from the authors'
code, step for step as ultralytics' ``BYTETracker`` does (which needs torch), not a
hand-written tracker; each pose pass is one tracker update. (supervision deprecates its
port in favour of the ``trackers`` package, whose ``ByteTrackTracker`` is a different,
SORT-style re-implementation that also pulls the GUI build of OpenCV; the pin is
``supervision<0.31``.) At the re-detection rate (a pass every few seconds) its motion
model cannot carry a person who leaves the view for a while: their lost track's
prediction drifts off, and they come back under a new track. So a new track that
appears where an identity not in view was last seen (IoU ≥ ``REFIND_IOU``) takes that
identity back; a casualty does not walk far.
"""

from __future__ import annotations

import warnings

import numpy as np
from supervision import ByteTrack, Detections

from rrmon.config import PoseConfig
from rrmon.pose.roi import box_iou
from rrmon.pose.types import Person

TRACK_BUFFER = 30  # tracker updates a lost person's identity is kept for re-finding
REFIND_IOU = 0.3  # a new track this close to where an absent identity was is that person
MATCH_THRESH = 0.8  # ByteTrack's first-association cost limit (1 - IoU, score-fused)


class Identities:
    """Track identities (1, 2, …) for the people of successive pose passes."""

    def __init__(self, cfg: PoseConfig) -> None:
        with warnings.catch_warnings():  # supervision's deprecation notice (module docstring)
            warnings.simplefilter("ignore")
            self._tracker = ByteTrack(
                track_activation_threshold=cfg.min_person_conf,
                lost_track_buffer=TRACK_BUFFER,
                minimum_matching_threshold=MATCH_THRESH,
                frame_rate=30,  # lost_track_buffer counts updates, as at 30 fps
            )
        # a new track starts at the person threshold, as ultralytics' new_track_thresh
        # (supervision's default adds 0.1 to it)
        self._tracker.det_thresh = cfg.min_person_conf
        self._identity: dict[int, int] = {}  # ByteTrack's track id → the person's identity
        self._last_box: dict[int, tuple[float, ...]] = {}  # identity → where last seen
        self._next = 1

    def _identify(self, track: int, box: tuple[float, ...], present: set[int]) -> int:
        """The identity of ByteTrack's ``track``: known, re-found, or a new one."""
        if track in self._identity:
            return self._identity[track]
        absent = [i for i in self._last_box if i not in present]
        near = max(absent, key=lambda i: box_iou(self._last_box[i], box), default=None)
        if near is not None and box_iou(self._last_box[near], box) >= REFIND_IOU:
            self._identity[track] = near
        else:
            self._identity[track] = self._next
            self._next += 1
        return self._identity[track]

    def assign(self, people: list[Person]) -> list[int | None]:
        """The identity of each person of one pose pass (None while not yet confirmed).

        A person seen for the first time after the first pass is confirmed by the next
        pass that sees them again (ByteTrack's rule against one-off false detections).
        """
        boxes = np.array([p.box for p in people], dtype=np.float64).reshape(-1, 4)
        scores = np.array([p.score for p in people], dtype=np.float64)
        out = self._tracker.update_with_detections(
            Detections(xyxy=boxes, confidence=scores, data={"index": np.arange(len(people))})
        )
        ids: list[int | None] = [None] * len(people)
        if not len(out):
            return ids
        tracked = [(int(t), int(i)) for t, i in zip(out.tracker_id, out.data["index"], strict=True)]
        present = {self._identity[t] for t, _ in tracked if t in self._identity}
        for track, i in sorted(tracked, key=lambda ti: ti[0] not in self._identity):
            ids[i] = self._identify(track, people[i].box, present)
            present.add(ids[i])
            self._last_box[ids[i]] = people[i].box
        return ids
