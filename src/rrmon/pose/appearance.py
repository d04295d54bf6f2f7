"""Is the person still where pose last saw them? The view's own evidence (beyond the paper).

A pose model misses people it found a second before: a thermal or NIR subject, a far
one, a casualty in a posture the model was not trained on. The ``Tracker`` used to count
every miss toward a departure (``rrmon.pose.subject.LOST_AFTER`` in a row), so a person
who never moved was called gone and every window after it ``subject_lost``. Over the
held-out simulator videos (4 seeds of every cell) that happened to 14 of 92 subjects,
none of whom left. A departure changes what the camera sees at the person's place; a
missed detection of a person who stayed does not. So the tracker counts a miss only where
the person's box no longer looks as it did when pose last found them (``unchanged``).

The comparison is the zero-mean normalised cross-correlation (OpenCV's
``TM_CCOEFF_NORMED``) of the box's luma, both reduced to the means of squares of pixels
so that the box's longer side is at most ``APPEARANCE_PX`` of them (the sensor noise of a
small or dark person averages out, while a body against a background keeps its shape),
searched over a margin
of ``SEARCH_MARGIN`` of the box on every side (sway, the robot's shake). The zero mean and
unit variance take out a change of exposure or gain. The person counts as still there
where the best match reaches ``SAME_VIEW_NCC``: the two views then share more than
three quarters of their variance (r² ≥ 0.75), which a body and the wall behind it where
it stood do not. A view the comparison cannot judge (a box under 4 pixels, a flat patch)
is no evidence either way, and the miss counts as before.

Only a detection in the upright view of the frame itself leaves a snapshot
(``Subject.found``): the turned and cropped passes are where phantoms come from, and the
mean of recent frames still shows a person who just left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from rrmon.frames import Box, Frame, clip_box

APPEARANCE_PX = 32  # the reduced box's longer side, pixels
SEARCH_MARGIN = 0.15  # the search margin around the box, a share of its width and height
SAME_VIEW_NCC = 0.87  # r ≥ 0.87: r² ≥ 0.75 of the views' variance shared
MIN_BOX_PX = 4  # a smaller box cannot be compared
FLAT_STD = 1.0  # a reduced patch with less luma spread (code values) is flat


@dataclass(frozen=True, slots=True)
class Appearance:
    """The person's box as pose last saw it: ``patch`` its luma reduced by ``factor``
    (the means of ``factor`` × ``factor`` pixels, float32) and ``box`` the box in frame
    pixels."""

    patch: np.ndarray
    box: Box
    factor: int


def reduced(gray: np.ndarray, factor: int) -> np.ndarray:
    """``gray`` (h, w) as the means of its ``factor`` × ``factor`` pixel squares (float32),
    the last rows and columns that fill no square left out.

    >>> reduced(np.arange(16, dtype=np.uint8).reshape(4, 4), 2)
    array([[ 2.5,  4.5],
           [10.5, 12.5]], dtype=float32)
    """
    h, w = (gray.shape[0] // factor) * factor, (gray.shape[1] // factor) * factor
    squares = gray[:h, :w].reshape(h // factor, factor, w // factor, factor)
    return squares.mean(axis=(1, 3), dtype=np.float32)


def snapshot(frame: Frame, box: Box) -> Appearance | None:
    """The reduced luma of ``box`` in ``frame``, or None where it cannot be compared (a box
    under ``MIN_BOX_PX``, or flat)."""
    x0, y0, x1, y1 = clip_box(box, frame.shape)
    w, h = x1 - x0, y1 - y0
    if min(w, h) < MIN_BOX_PX:
        return None
    factor = max(1, math.ceil(max(w, h) / APPEARANCE_PX))
    patch = reduced(frame.crop((x0, y0, x1, y1), gray=True), factor)
    if min(patch.shape) < 2 or float(patch.std()) < FLAT_STD:
        return None
    return Appearance(patch, (x0, y0, x1, y1), factor)


def similarity(seen: Appearance, frame: Frame) -> float | None:
    """The best normalised cross-correlation of ``seen`` over ``frame`` around its box,
    searched within ``SEARCH_MARGIN``; None where the frame's view there is flat.

    The search region starts a whole number of squares before the box, so that one of
    its placements is the box itself on the snapshot's own grid of squares."""
    x0, y0, x1, y1 = seen.box
    k = seen.factor
    h, w = frame.shape
    mx, my = math.ceil(SEARCH_MARGIN * (x1 - x0)), math.ceil(SEARCH_MARGIN * (y1 - y0))
    left, top = (min(mx, x0) // k) * k, (min(my, y0) // k) * k
    region = (x0 - left, y0 - top, min(w, x1 + mx), min(h, y1 + my))
    view = reduced(frame.crop(region, gray=True), k)
    ph, pw = seen.patch.shape
    if view.shape[0] < ph or view.shape[1] < pw or float(view.std()) < FLAT_STD:
        return None
    score = cv2.matchTemplate(view, seen.patch, cv2.TM_CCOEFF_NORMED)
    return float(np.nanmax(score)) if np.isfinite(score).any() else None


def unchanged(seen: Appearance | None, frame: Frame) -> bool:
    """Whether ``frame`` still shows the person's box as ``seen`` (module docstring):
    False where either view cannot be judged, so a miss then counts as it always did."""
    if seen is None:
        return False
    score = similarity(seen, frame)
    return score is not None and score >= SAME_VIEW_NCC
