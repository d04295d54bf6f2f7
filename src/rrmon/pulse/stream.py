"""A subject's skin frame by frame, for the engine: the face's crop, its sample, a bounded
buffer of samples (issue 32).

``measure_skin`` reads an image in frame coordinates; a 1080p frame converted whole to
RGB for one face would cost more than the rest of a frame's analysis.
``measure_skin_crop`` asks the frame for the pixels the measurement reads (the face's
box, or the fixed ROI, and the held mask's motion region, grown by
``rrmon.pulse.skin.MOTION_PAD``), runs ``measure_skin`` on that crop and hands the sample
and the state back in frame coordinates: the same numbers as on the whole frame (a test
checks it), at the cost of the face's pixels.

``SkinBuffer`` holds one subject's samples for the windows still to come (state in,
state out: the mask's ``SkinState`` travels with it) and nothing older.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from rrmon.frames import Box, clip_box
from rrmon.pulse.skin import MOTION_PAD, SkinSample, SkinState, face_box, measure_skin
from rrmon.pulse.window import SkinTrack

Crop = Callable[[Box], np.ndarray]  # the frame's pixels of a box, as h×w×3 RGB or h×w gray


def _moved_state(state: SkinState, dx: int, dy: int) -> SkinState:
    """``state`` with its boxes moved by (dx, dy) pixels (a change of origin)."""
    b, r = state.box, state.region
    return replace(
        state,
        box=(b[0] + dx, b[1] + dy, b[2] + dx, b[3] + dy),
        region=(r[0] + dx, r[1] + dy, r[2] + dx, r[3] + dy),
    )


def skin_crop_box(
    shape: tuple[int, int],
    *,
    keypoints: np.ndarray | None = None,
    roi: Box | None = None,
    state: SkinState | None = None,
    min_conf: float = 0.3,
) -> Box | None:
    """The frame's box that ``measure_skin`` reads for this call (frame pixels,
    clipped): the ROI, or the face of ``keypoints``, and the held mask's motion region,
    grown by ``MOTION_PAD``; None where it reads nothing (keypoints without a face, or
    nothing given and nothing held).

    Examples
    --------
    >>> skin_crop_box((480, 640), roi=(100, 50, 140, 90))
    (96, 46, 144, 94)
    >>> skin_crop_box((480, 640)) is None
    True
    """
    boxes: list[Box] = []
    if roi is not None:
        boxes.append(clip_box(roi, shape))
    elif keypoints is not None:
        face = face_box(keypoints, shape, min_conf)
        if face is None:
            return None
        boxes.append(face)
    if state is not None:
        boxes += [state.box, state.region]
    if not boxes:
        return None
    x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
    return clip_box((x0 - MOTION_PAD, y0 - MOTION_PAD, x1 + MOTION_PAD, y1 + MOTION_PAD), shape)


def measure_skin_crop(
    crop: Crop,
    shape: tuple[int, int],
    *,
    keypoints: np.ndarray | None = None,
    roi: Box | None = None,
    state: SkinState | None = None,
    min_conf: float = 0.3,
) -> tuple[SkinSample | None, SkinState | None]:
    """``rrmon.pulse.skin.measure_skin`` on a frame of ``shape`` (height, width) that
    hands out only the pixels asked for (``crop(box)``, e.g. ``Frame.crop``); the sample
    and the state are in frame coordinates, as ``measure_skin``'s on the whole image.

    Examples
    --------
    >>> img = np.full((60, 80, 3), 30, np.uint8); img[10:50, 20:60] = (190, 130, 110)
    >>> crop = lambda b: img[b[1]:b[3], b[0]:b[2]]
    >>> s, st = measure_skin_crop(crop, img.shape[:2], roi=(20, 10, 60, 50))
    >>> s.pixels, s.centre.tolist(), st.box
    (1600.0, [39.5, 29.5], (20, 10, 60, 50))
    """
    box = skin_crop_box(shape, keypoints=keypoints, roi=roi, state=state, min_conf=min_conf)
    if box is None:
        return None, state
    x0, y0 = box[0], box[1]
    image = crop(box)
    kp = None
    if keypoints is not None:
        kp = np.array(keypoints, dtype=np.float64, copy=True)
        kp[:, 0] -= x0
        kp[:, 1] -= y0
    local_roi = None if roi is None else (roi[0] - x0, roi[1] - y0, roi[2] - x0, roi[3] - y0)
    local = None if state is None else _moved_state(state, -x0, -y0)
    sample, out = measure_skin(image, keypoints=kp, roi=local_roi, state=local, min_conf=min_conf)
    if sample is not None:
        sample = replace(sample, centre=sample.centre + np.array([x0, y0], dtype=np.float64))
    if out is not None:
        out = state if out is local else _moved_state(out, x0, y0)
    return sample, out


@dataclass
class SkinBuffer:
    """One subject's skin samples for the windows still to come, and the held mask.

    ``t`` seconds (engine time), ``samples`` (None: no skin that frame), ``size`` the
    face's (or the ROI's) width in pixels; ``state`` the mask ``measure_skin`` carries;
    ``person`` the pose detection whose keypoints were last given (a new one is given
    once); ``analysed`` the windows judged so far.
    """

    channels: int = 3
    t: list[float] = field(default_factory=list)
    samples: list[SkinSample | None] = field(default_factory=list)
    size: list[float] = field(default_factory=list)
    state: SkinState | None = None
    person: object | None = None
    analysed: int = 0

    def add(self, t: float, sample: SkinSample | None) -> None:
        """Keep one frame's sample (its width from the held mask)."""
        self.t.append(t)
        self.samples.append(sample)
        self.size.append(self.state.width_px if self.state is not None else 0.0)

    def trim(self, keep_from: float) -> None:
        """Drop the samples before ``keep_from``."""
        i = bisect.bisect_left(self.t, keep_from)
        if i:
            del self.t[:i], self.samples[:i], self.size[:i]

    def track(self) -> SkinTrack:
        """The buffered samples as a ``SkinTrack`` (``rrmon.pulse.window``)."""
        return SkinTrack.from_samples(self.t, self.samples, self.size, self.channels)
