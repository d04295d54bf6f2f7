"""The subject's own motion against the scene's: torso following (beyond the paper).

The paper's chest ROI is set on a detection and held still. Where the robot moves, the
engine makes the chest's blocks follow the camera's motion, measured on the scene
(``rrmon.egomotion``), between detections. The scene's motion is not the subject's
where the subject stands nearer than the scene and the robot translates (parallax: a
sidestep of 0.3 m at 3 m slides a scene 3 m farther back by 23 px on a 640-px frame
while the subject stays put) or where the subject shifts: the blocks then slide across
the chest and off it, and their signals carry the slide's slow rhythm (issue 22, item
2). This stage measures what the camera model leaves at the subject:

1. when the ROI is set (the anchor), corners (``cv2.goodFeaturesToTrack``) of the
   person's box outside the chest ROI grown by ``CHEST_MARGIN`` — breathing moves the
   chest and the belly below it by a pixel or two, the head, the arms' outline and the
   legs it does not — at the frame's full resolution (the scene's gray copy, 320 px
   wide, leaves a chest 37 px wide at 3 m on a 640-px frame a dozen corners), kept
   where their structure stands above the noise (``rrmon.egomotion.trackable``);
2. on each later frame, where the camera's motion since the anchor puts them, tracked
   from there (``rrmon.egomotion.track_corners``): the median of tracked minus
   predicted is the subject's displacement the camera model does not explain;
3. nothing where fewer than ``MIN_FEATURES`` tracks hold (the engine keeps the last
   displacement; the next detection sets a new anchor).

Measured against the simulator's truth on sidesteps (seeds 4–10): 0.2–0.4 px rms
error, of which 0.01–0.05 px inside the respiratory band in y (breathing does not leak
into the displacement the blocks follow).
"""

from __future__ import annotations

import cv2
import numpy as np

from rrmon.egomotion import LK_WINDOW, MIN_FEATURES, gray_plane, track_corners, trackable
from rrmon.frames import Box, Frame

MAX_CORNERS = 100
CHEST_MARGIN = 0.25  # the chest ROI grown by this share of its size on each side is left out
SEARCH_PX = 24  # the key's crop reaches this far beyond the person's box


class TorsoTracker:
    """The subject's displacement beyond the camera's motion since ``frame`` (see the
    module docstring): keyed on the corners of ``person`` (full-frame box) outside
    ``chest`` (the chest ROI)."""

    def __init__(self, frame: Frame, person: Box, chest: Box) -> None:
        gray = gray_plane(frame)
        h, w = gray.shape
        x0, y0, x1, y1 = (int(round(v)) for v in person)
        cx0, cy0 = max(0, x0 - SEARCH_PX), max(0, y0 - SEARCH_PX)
        cx1, cy1 = min(w, x1 + SEARCH_PX), min(h, y1 + SEARCH_PX)
        self.origin = np.array([cx0, cy0], np.float64)
        self.key = np.ascontiguousarray(gray[cy0:cy1, cx0:cx1])
        mask = np.zeros(self.key.shape, np.uint8)
        mask[max(0, y0 - cy0) : max(0, y1 - cy0), max(0, x0 - cx0) : max(0, x1 - cx0)] = 255
        qx0, qy0, qx1, qy1 = chest
        mx, my = CHEST_MARGIN * (qx1 - qx0), CHEST_MARGIN * (qy1 - qy0)
        r0, r1 = max(0, int(qy0 - my) - cy0), max(0, int(np.ceil(qy1 + my)) - cy0)
        c0, c1 = max(0, int(qx0 - mx) - cx0), max(0, int(np.ceil(qx1 + mx)) - cx0)
        mask[r0:r1, c0:c1] = 0
        pts = None
        if self.key.size and mask.any():
            pts = cv2.goodFeaturesToTrack(
                self.key, MAX_CORNERS, qualityLevel=0.01, minDistance=3, mask=mask, blockSize=5
            )
        pts = np.zeros((0, 2), np.float32) if pts is None else pts.reshape(-1, 2)
        self.pts = pts[trackable(self.key, pts, LK_WINDOW)].astype(np.float32)  # key-crop px
        self.offset = np.zeros(2)

    def step(self, frame: Frame, rel: np.ndarray) -> np.ndarray | None:
        """The subject's displacement (x, y) in full-frame px that the camera's motion
        ``rel`` (3×3, the key frame → ``frame``) does not explain, or None where fewer
        than ``MIN_FEATURES`` corners track."""
        if len(self.pts) < MIN_FEATURES:
            return None
        gray = gray_plane(frame)
        if gray.shape[0] < self.key.shape[0] or gray.shape[1] < self.key.shape[1]:
            return None
        full = self.pts + self.origin
        predicted = full @ rel[:2, :2].T + rel[:2, 2]
        guess = predicted + self.offset
        # the current crop: the key's size (Lucas–Kanade pairs equal images), moved with
        # the corners and kept inside the frame
        h, w = self.key.shape
        move = np.rint(np.median(guess - full, axis=0))
        ox = int(np.clip(self.origin[0] + move[0], 0, gray.shape[1] - w))
        oy = int(np.clip(self.origin[1] + move[1], 0, gray.shape[0] - h))
        at = np.array([ox, oy], np.float64)
        current = np.ascontiguousarray(gray[oy : oy + h, ox : ox + w])
        nxt, good = track_corners(self.key, current, self.pts, (guess - at).astype(np.float32))
        if int(good.sum()) < MIN_FEATURES:
            return None
        self.offset = np.median(nxt[good] + at - predicted[good], axis=0)
        return self.offset.copy()
