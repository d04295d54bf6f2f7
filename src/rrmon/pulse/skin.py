"""Where the pulse is read: a face from pose keypoints, its skin pixels, their mean colour.

Issue 32, item 1. Pure functions on numpy images; no model, file or clock.

**The face** (``face_geometry``) comes from the COCO-17 keypoints the pose stage already
has: the eyes and the nose place it and turn it (``up`` points from the nose to the eyes'
midpoint, so a lying or tilted head is handled as an upright one), and its width comes
from what is visible, the median of three anthropometric estimates (adult means, Farkas,
*Anthropometry of the Head and Face*, 2nd ed., 1994): the ears' span (tragion to tragion
≈ the face's width), 2.2 × the eyes' span (interpupillary ≈ 6.3 cm against a face of
≈ 14 cm) and 0.36 × the shoulders' span (biacromial ≈ 39 cm). The face is an ellipse
about the eyes: the hairline 0.45 widths above them, the chin 0.85 below, half a width to
each side. Inside it the eyes (discs of 0.17 widths) and the mouth (0.2 widths below the
nose, 0.22 × 0.12 widths) are left out; the forehead (between brows and hairline) and the
cheeks (below the eyes, beside the nose) are the preferred patches: they weigh 1, the rest
of the face 0.5. These patches carry the strongest, least motion-disturbed pulse (Kwon
et al., "ROI analysis for remote photoplethysmography on facial video", EMBC 2015;
Lempe et al., "ROI selection for remote photoplethysmography", BVM 2013).

**Skin** (``skin_weights``) is a colour decision that adapts to the subject: the generic
YCrCb box of Chai & Ngan ("Face segmentation using skin-color map in videophone
applications", IEEE Trans. CSVT 9(4), 1999: Cr 133–173, Cb 77–127) picks candidate
pixels in the face's core, whose median chroma and spread (1.4826 × MAD) become the
subject's own model (``SkinModel``); a pixel's weight then falls from 1 to 0 between 2
and 3 spreads from that median, so hair, eyebrows, lips, background and a mask's
fabric drop out, and the weight does not flicker on and off at a hard bound from frame
to frame. Pixels far darker or brighter than the skin's median level (shadow, nostrils,
specular highlights) and saturated pixels are left out as well. Where the generic box
finds too little (a colour cast, an unusual white balance), the face's core itself
teaches the model. A monochrome image (NIR) has no chroma: only the level decides.

**A fixed ROI** (``--roi`` on a forehead, a cropped skin video) needs no person: the
ROI is the region and its own pixels teach the model (``measure_skin(roi=...)``).

**The limit** ``MIN_SKIN_PX``: below it a window is ``skin_too_small``. It was measured
on the simulator (``benchmarks/heart_rate.py``; docs/heart-rate.md): see the constant.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from rrmon.frames import Box

# COCO-17 indices (rrmon.pose.types.KEYPOINTS)
NOSE, L_EYE, R_EYE, L_EAR, R_EAR, L_SHOULDER, R_SHOULDER = 0, 1, 2, 3, 4, 5, 6

# face width per span (Farkas 1994, adult means; see the module docstring)
WIDTH_PER_EAR_SPAN = 1.0
WIDTH_PER_EYE_SPAN = 2.2
WIDTH_PER_SHOULDER_SPAN = 0.36
WIDTH_PER_EYE_NOSE = 4.0  # one eye and the nose only: eye to nose tip ≈ 3.5 cm
# the face's ellipse about the eyes' midpoint, in face widths along ``up`` and across
HAIRLINE, CHIN, HALF_WIDTH = 0.45, 0.85, 0.5
EYE_RADIUS = 0.17
MOUTH_BELOW_NOSE, MOUTH_HALF = 0.2, (0.22, 0.12)  # (across, along)
FOREHEAD = (0.27, 0.3, 0.12)  # centre above the eyes, half across, half along
CHEEKS = (0.22, 0.22, 0.12)  # beside the midline, below the eyes, radius
OTHER_WEIGHT = 0.5  # the rest of the face against the preferred patches

# Chai & Ngan 1999: the generic skin box in YCrCb (0–255)
CR_RANGE, CB_RANGE = (133.0, 173.0), (77.0, 127.0)
SPREAD_RANGE = (2.5, 10.0)  # clip of the subject's chroma spread (levels)
K_IN, K_OUT = 2.0, 3.0  # membership 1 within K_IN spreads, 0 beyond K_OUT
LEVEL_RANGE = (0.45, 1.8)  # skin level against the median: darker is shadow, brighter glare
CLIP_LEVEL = 250  # a channel at or above this is saturated
MIN_GENERIC_SHARE = 0.2  # below this share of candidates the core teaches the model
CORE = 0.7  # the face's core: its ellipse shrunk to this share
SKIN_WEIGHT = 0.25  # a pixel counts as skin from this weight (membership ½ off the patches)

MIN_SKIN_PX = 150
"""Skin pixels below which a pulse is not read (``skin_too_small``).

Measured on the simulator (``python benchmarks/heart_rate.py --limit``; docs/heart-rate.md):
one subject standing at 2–8 m, SPOT RGB at 1920×1080 and at 640×360, lightly encoded. With
700 skin pixels or more (1080p out to 6 m) rrmon's signal was within 5 BPM in every window
but those of one session; between 77 and 255 pixels (1080p at 8 m, 640×360 at 2–6 m) in
two sessions of three; with 28 (a face 7 px wide) in none. 150, a face about 20 px wide,
lies inside that transition: below it no window is read at all; above it the SQI decides.
"""


@dataclass(frozen=True, slots=True)
class FaceGeometry:
    """A face in frame pixels (see the module docstring).

    ``eyes`` (k, 2) the eyes seen, ``nose`` (2,) or None, ``mid`` (2,) the eyes' midpoint
    (or the one eye), ``up`` (2,) the unit image direction from chin to forehead,
    ``width_px`` the face's width.
    """

    eyes: np.ndarray
    nose: np.ndarray | None
    mid: np.ndarray
    up: np.ndarray
    width_px: float

    @property
    def centre(self) -> np.ndarray:
        """The face ellipse's centre (x, y)."""
        return self.mid + self.up * (HAIRLINE - CHIN) / 2.0 * self.width_px

    @property
    def semi_axes(self) -> tuple[float, float]:
        """(across, along ``up``) semi-axes of the face ellipse in pixels."""
        return HALF_WIDTH * self.width_px, (HAIRLINE + CHIN) / 2.0 * self.width_px

    def box(self, shape: tuple[int, int] | None = None) -> Box:
        """The face ellipse's bounding box (x0, y0, x1, y1), clipped to ``shape`` (h, w)."""
        a, b = self.semi_axes
        ux, uy = self.up
        # extent of an ellipse with axes ``a`` across and ``b`` along ``up``
        ex = float(np.hypot(a * uy, b * ux))
        ey = float(np.hypot(a * ux, b * uy))
        cx, cy = self.centre
        x0, y0 = int(np.floor(cx - ex)), int(np.floor(cy - ey))
        x1, y1 = int(np.ceil(cx + ex)) + 1, int(np.ceil(cy + ey)) + 1
        if shape is not None:
            h, w = shape
            x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        return x0, y0, x1, y1


def _point(kp: np.ndarray, i: int, min_conf: float) -> np.ndarray | None:
    x, y, c = (float(v) for v in kp[i, :3])
    return np.array([x, y]) if np.isfinite([x, y, c]).all() and c >= min_conf and c > 0 else None


def face_geometry(keypoints: np.ndarray, min_conf: float = 0.3) -> FaceGeometry | None:
    """The face of a person's COCO-17 ``keypoints`` (17, 3: x, y, confidence), or None.

    None where neither both eyes nor an eye and the nose are seen at ``min_conf`` (a
    back turned, a helmet): no face, no skin to read.

    Examples
    --------
    >>> kp = np.zeros((17, 3))
    >>> kp[[0, 1, 2, 3, 4, 5, 6]] = [[100, 110, .9], [110, 100, .9], [90, 100, .9],
    ...     [122, 104, .9], [78, 104, .9], [150, 160, .9], [50, 160, .9]]
    >>> g = face_geometry(kp)
    >>> round(g.width_px, 1), g.up.tolist(), g.box()
    (44.0, [0.0, -1.0], (78, 80, 123, 139))
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    nose = _point(kp, NOSE, min_conf)
    eyes = [p for p in (_point(kp, L_EYE, min_conf), _point(kp, R_EYE, min_conf)) if p is not None]
    if not eyes or (len(eyes) == 1 and nose is None):
        return None
    mid = np.mean(eyes, axis=0)
    widths = []
    ears = [_point(kp, L_EAR, min_conf), _point(kp, R_EAR, min_conf)]
    if all(e is not None for e in ears):
        widths.append(WIDTH_PER_EAR_SPAN * float(np.linalg.norm(ears[0] - ears[1])))
    if len(eyes) == 2:
        widths.append(WIDTH_PER_EYE_SPAN * float(np.linalg.norm(eyes[0] - eyes[1])))
    shoulders = [_point(kp, L_SHOULDER, min_conf), _point(kp, R_SHOULDER, min_conf)]
    if all(s is not None for s in shoulders):
        widths.append(WIDTH_PER_SHOULDER_SPAN * float(np.linalg.norm(shoulders[0] - shoulders[1])))
    if nose is not None and len(eyes) == 1:
        widths.append(WIDTH_PER_EYE_NOSE * float(np.linalg.norm(eyes[0] - nose)))
    width = float(np.median(widths)) if widths else 0.0
    if width < 2.0:
        return None
    if nose is not None and np.linalg.norm(mid - nose) > 0.05 * width:
        up = (mid - nose) / np.linalg.norm(mid - nose)
    elif len(eyes) == 2:  # the eye line's normal, pointing up the image
        d = eyes[0] - eyes[1]
        up = np.array([d[1], -d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        up = up if up[1] <= 0 else -up
    else:
        up = np.array([0.0, -1.0])
    return FaceGeometry(np.array(eyes), nose, mid, up, width)


def face_box(keypoints: np.ndarray, shape: tuple[int, int], min_conf: float = 0.3) -> Box | None:
    """The face's bounding box in a frame of ``shape`` (h, w), or None (no face seen)."""
    g = face_geometry(keypoints, min_conf)
    if g is None:
        return None
    box = g.box(shape)
    return box if box[2] - box[0] >= 2 and box[3] - box[1] >= 2 else None


def face_weights(geometry: FaceGeometry, box: Box) -> np.ndarray:
    """(h, w) float32 weights of the face's pixels in ``box``: 1 on the forehead and
    cheeks, ``OTHER_WEIGHT`` on the rest of the face, 0 on the eyes, the mouth and
    outside the face's ellipse (see the module docstring)."""
    x0, y0, x1, y1 = box
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    u = geometry.up
    across = np.array([-u[1], u[0]])
    wpx = geometry.width_px

    def coords(origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = xs - origin[0], ys - origin[1]
        return dx * across[0] + dy * across[1], dx * u[0] + dy * u[1]

    a, b = geometry.semi_axes
    pa, pu = coords(geometry.centre)
    face = (pa / a) ** 2 + (pu / b) ** 2 <= 1.0
    out = np.where(face, OTHER_WEIGHT, 0.0)
    fa, fu = coords(geometry.mid + u * FOREHEAD[0] * wpx)
    forehead = (fa / (FOREHEAD[1] * wpx)) ** 2 + (fu / (FOREHEAD[2] * wpx)) ** 2 <= 1.0
    cheeks = np.zeros_like(face)
    for side in (-1.0, 1.0):
        c = geometry.mid + (side * CHEEKS[0] * across - CHEEKS[1] * u) * wpx
        ca, cu = coords(c)
        cheeks |= ca**2 + cu**2 <= (CHEEKS[2] * wpx) ** 2
    out[face & (forehead | cheeks)] = 1.0
    for eye in geometry.eyes:
        ea, eu = coords(eye)
        out[ea**2 + eu**2 <= (EYE_RADIUS * wpx) ** 2] = 0.0
    nose = geometry.nose if geometry.nose is not None else geometry.mid - u * 0.35 * wpx
    ma, mu = coords(nose - u * MOUTH_BELOW_NOSE * wpx)
    out[(ma / (MOUTH_HALF[0] * wpx)) ** 2 + (mu / (MOUTH_HALF[1] * wpx)) ** 2 <= 1.0] = 0.0
    return out.astype(np.float32)


def _core(geometry: FaceGeometry, box: Box) -> np.ndarray:
    """The face's core in ``box``: its ellipse shrunk to ``CORE``, less eyes and mouth."""
    w = face_weights(geometry, box)
    a, b = geometry.semi_axes
    x0, y0, x1, y1 = box
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    u, c = geometry.up, geometry.centre
    across = np.array([-u[1], u[0]])
    pa = (xs - c[0]) * across[0] + (ys - c[1]) * across[1]
    pu = (xs - c[0]) * u[0] + (ys - c[1]) * u[1]
    return (w > 0) & ((pa / (CORE * a)) ** 2 + (pu / (CORE * b)) ** 2 <= 1.0)


@dataclass(frozen=True, slots=True)
class SkinModel:
    """A subject's own skin: median chroma (Cr, Cb) and its spreads in YCrCb levels
    (0–255; ``spread`` 0 for a monochrome image), and the median level (luma, 0–255)."""

    cr: float
    cb: float
    spread_cr: float
    spread_cb: float
    level: float

    @property
    def mono(self) -> bool:
        return self.spread_cr == 0.0


def _ycrcb(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2YCrCb).astype(np.float32)


def _spread(v: np.ndarray) -> float:
    mad = float(np.median(np.abs(v - np.median(v))))
    return float(np.clip(1.4826 * mad, *SPREAD_RANGE))


def learn_skin(image: np.ndarray, region: np.ndarray) -> SkinModel | None:
    """The skin model of ``image`` (h, w, 3 RGB or h, w gray; uint8) from the pixels where
    ``region`` (h, w bool) is set: the candidates of the generic box (Chai & Ngan 1999),
    or all of them where too few are candidates. None where ``region`` is empty.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> img = np.clip(rng.normal([200, 140, 120], 3, (20, 20, 3)), 0, 255).astype(np.uint8)
    >>> m = learn_skin(img, np.ones((20, 20), bool))
    >>> 145 < m.cr < 160 and 105 < m.cb < 120 and not m.mono
    True
    """
    region = np.asarray(region, dtype=bool)
    if not region.any():
        return None
    img = np.asarray(image)
    if img.ndim == 2:
        level = float(np.median(img[region]))
        return SkinModel(0.0, 0.0, 0.0, 0.0, level)
    ycc = _ycrcb(img)[region]
    cand = (
        (ycc[:, 1] >= CR_RANGE[0]) & (ycc[:, 1] <= CR_RANGE[1])
        & (ycc[:, 2] >= CB_RANGE[0]) & (ycc[:, 2] <= CB_RANGE[1])
        & (ycc[:, 0] < CLIP_LEVEL)
    )  # fmt: skip
    use = ycc[cand] if cand.mean() >= MIN_GENERIC_SHARE else ycc
    return SkinModel(
        float(np.median(use[:, 1])),
        float(np.median(use[:, 2])),
        _spread(use[:, 1]),
        _spread(use[:, 2]),
        float(np.median(use[:, 0])),
    )


def _ramp(d: np.ndarray) -> np.ndarray:
    return np.clip((K_OUT - d) / (K_OUT - K_IN), 0.0, 1.0)


def membership(image: np.ndarray, model: SkinModel) -> np.ndarray:
    """(h, w) float32 in [0, 1]: how much each pixel of ``image`` is the model's skin.

    Chroma within ``K_IN`` spreads of the model's median counts fully, beyond ``K_OUT``
    not at all; pixels whose level lies outside ``LEVEL_RANGE`` × the model's or that
    are saturated do not count.
    """
    img = np.asarray(image)
    if img.ndim == 2 or model.mono:
        y = img.astype(np.float32) if img.ndim == 2 else _ycrcb(img)[..., 0]
        w = np.ones(y.shape, np.float32)
        sat = img >= CLIP_LEVEL if img.ndim == 2 else (img >= CLIP_LEVEL).any(axis=2)
    else:
        ycc = _ycrcb(img)
        y = ycc[..., 0]
        d = np.hypot((ycc[..., 1] - model.cr) / model.spread_cr,
                     (ycc[..., 2] - model.cb) / model.spread_cb)  # fmt: skip
        w = _ramp(d).astype(np.float32)
        sat = (img >= CLIP_LEVEL).any(axis=2)
    lo, hi = LEVEL_RANGE
    w[(y < lo * model.level) | (y > hi * model.level) | sat] = 0.0
    return w


def skin_weights(
    image: np.ndarray,
    box: Box,
    geometry: FaceGeometry | None = None,
    model: SkinModel | None = None,
) -> tuple[np.ndarray, SkinModel | None]:
    """Weights (h, w float32, in [0, 1]) of the skin pixels of ``image[box]`` and the skin
    model they used.

    ``image`` is the whole frame (H, W, 3 RGB or H, W gray, uint8), ``box`` (x0, y0, x1,
    y1) the face's box or a fixed ROI. With ``geometry`` (a face) the weights are the
    skin membership times ``face_weights``; without, the whole box is the region (a
    fixed ROI). ``model`` (the subject's, from an earlier frame) is learnt from the box
    when None.
    """
    x0, y0, x1, y1 = box
    crop = np.asarray(image)[y0:y1, x0:x1]
    if crop.size == 0:
        return np.zeros((max(0, y1 - y0), max(0, x1 - x0)), np.float32), model
    if geometry is not None:
        region = face_weights(geometry, box)
        teach = _core(geometry, box)
    else:
        region = np.ones(crop.shape[:2], np.float32)
        teach = region > 0
    if model is None:
        model = learn_skin(crop, teach)
        if model is None:
            return np.zeros(crop.shape[:2], np.float32), None
    return membership(crop, model) * region, model


@dataclass(frozen=True, slots=True)
class SkinSample:
    """One frame's skin, as the pulse window reads it.

    ``colour`` (3,) weighted mean RGB, or (1,) the mean level of a monochrome image
    (0–255); ``pixels`` how many pixels are skin (weight ≥ ``SKIN_WEIGHT``);
    ``clipped`` the share of the region's pixels saturated in any channel; ``level`` the
    skin's mean luma (0–255); ``centre`` (2,) where the skin is, frame pixels: the held
    mask's centroid moved by ``shift`` (2,), the skin's measured displacement (px)
    against the reference of mask ``key`` (NaN where it was not measured).
    """

    colour: np.ndarray
    pixels: float
    clipped: float
    level: float
    centre: np.ndarray
    shift: np.ndarray = field(default_factory=lambda: np.zeros(2))
    key: int = 0


def skin_sample(
    image: np.ndarray,
    box: Box,
    weights: np.ndarray,
    shift: np.ndarray | None = None,
    key: int = 0,
    area: np.ndarray | None = None,
) -> SkinSample:
    """The skin of ``image[box]`` under ``weights`` (from ``skin_weights``); ``clipped``
    is read over ``area`` (h, w bool: the face or the ROI; default: where the weights are
    set), so that a face whose skin is all saturated reads as clipped, not as no skin.

    Examples
    --------
    >>> img = np.zeros((40, 40, 3), np.uint8); img[10:30, 10:30] = (200, 140, 120)
    >>> w = np.zeros((20, 20), np.float32); w[5:15, 5:15] = 1.0
    >>> s = skin_sample(img, (10, 10, 30, 30), w)
    >>> s.colour.tolist(), s.pixels, s.centre.tolist()
    ([200.0, 140.0, 120.0], 100.0, [19.5, 19.5])
    """
    x0, y0, x1, y1 = box
    crop = np.asarray(image)[y0:y1, x0:x1]
    w = np.asarray(weights, dtype=np.float64)
    total = float(w.sum())
    chans = 1 if crop.ndim == 2 else crop.shape[2]
    move = np.zeros(2) if shift is None else np.asarray(shift, dtype=np.float64)
    region = w > 0 if area is None else np.asarray(area, dtype=bool)
    sat = crop >= CLIP_LEVEL if crop.ndim == 2 else (crop >= CLIP_LEVEL).any(axis=2)
    clipped = float(sat[region].mean()) if region.any() else 0.0
    if total <= 0:
        nan = np.full(chans, np.nan)
        return SkinSample(nan, 0.0, clipped, float("nan"), np.full(2, np.nan), move, key)
    px = crop.reshape(-1, chans).astype(np.float64)
    colour = w.reshape(-1) @ px / total
    # the weighted centroid from the weights' row and column sums, and the level from the
    # mean colour (luma is linear in it): the same numbers as per pixel, at a frame's cost
    cx = float(w.sum(axis=0) @ np.arange(x0, x0 + w.shape[1], dtype=np.float64) / total)
    cy = float(w.sum(axis=1) @ np.arange(y0, y0 + w.shape[0], dtype=np.float64) / total)
    centre = np.array([cx, cy]) + move
    pixels = float(np.count_nonzero(w >= SKIN_WEIGHT))
    level = float(colour[0] if chans == 1 else colour @ np.array([0.299, 0.587, 0.114]))
    return SkinSample(colour, pixels, clipped, level, centre, move, key)


MOTION_PAD = 4  # px around the box in which the skin's motion is measured
REKEY_SHARE = 0.2  # a face moved by this share of its width gets a new mask
REKEY_SCALE = 0.25  # and one whose width changed by this share
_ECC = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@dataclass(frozen=True, slots=True)
class SkinState:
    """What ``measure_skin`` carries from frame to frame (state in, state out).

    ``box`` and ``weights`` the held skin mask (frame pixels; ``skin_weights``), ``area``
    the face's region (or the ROI) in ``box`` where clipping is read, ``model`` the
    subject's skin, ``reference`` (float32 gray) the motion region
    ``region`` (``box`` grown by ``MOTION_PAD``) when the mask was set, ``warp`` the
    last measured translation (2×3, the next frame's first guess), ``width_px`` the
    face's (or the ROI's) width, ``key`` how many masks came before this one.
    """

    box: Box
    weights: np.ndarray
    area: np.ndarray
    model: SkinModel | None
    reference: np.ndarray
    region: Box
    warp: np.ndarray
    width_px: float
    key: int


def _gray(image: np.ndarray, box: Box) -> np.ndarray:
    x0, y0, x1, y1 = box
    crop = np.asarray(image)[y0:y1, x0:x1]
    if crop.ndim == 3:
        crop = cv2.cvtColor(np.ascontiguousarray(crop), cv2.COLOR_RGB2GRAY)
    return crop.astype(np.float32)


def patch_shift(
    reference: np.ndarray, current: np.ndarray, guess: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """The translation (dx, dy) px of ``current`` against ``reference`` (same-size float32
    gray patches) and its 2×3 warp, by ECC (Evangelidis & Psarakis, "Parametric image
    alignment using enhanced correlation coefficient maximization", IEEE TPAMI 30(10),
    2008; ``cv2.findTransformECC``): sub-pixel, and blind to a change of gain and offset,
    so the pulse's own change of colour does not move it. (NaN, NaN) and None where it
    does not converge.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> ref = cv2.GaussianBlur(rng.random((60, 60)).astype(np.float32), (0, 0), 2)
    >>> moved = cv2.warpAffine(ref, np.float32([[1, 0, 0.3], [0, 1, -0.2]]), (60, 60))
    >>> patch_shift(ref[8:-8, 8:-8], moved[8:-8, 8:-8])[0].round(1).tolist()
    [0.3, -0.2]
    """
    warp = np.eye(2, 3, dtype=np.float32) if guess is None else guess.astype(np.float32)
    if reference.shape != current.shape or min(reference.shape[:2]) < 8:
        return np.full(2, np.nan), None
    try:
        _, warp = cv2.findTransformECC(
            reference, current, warp, cv2.MOTION_TRANSLATION, _ECC, None, 1
        )
    except cv2.error:
        return np.full(2, np.nan), None
    # ECC's warp maps reference coordinates into the current patch: its translation is
    # how far the content moved
    return np.array([float(warp[0, 2]), float(warp[1, 2])]), warp


def _moved(state: SkinState, box: Box, width: float) -> bool:
    """Whether the face left the held mask: its box's centre moved by ``REKEY_SHARE`` of
    its width beyond the skin's own measured motion, the skin moved that far from its
    reference, or the face's width changed by ``REKEY_SCALE`` (the pose model's
    keypoints jitter by a few pixels from one detection to the next)."""
    cx = (state.box[0] + state.box[2] - box[0] - box[2]) / 2.0
    cy = (state.box[1] + state.box[3] - box[1] - box[3]) / 2.0
    drift = np.hypot(cx + state.warp[0, 2], cy + state.warp[1, 2])
    away = np.hypot(state.warp[0, 2], state.warp[1, 2])  # the skin from its reference
    limit = max(2.0, REKEY_SHARE * state.width_px)
    scale = abs(width / max(state.width_px, 1e-9) - 1.0)
    return bool(drift > limit or away > limit or scale > REKEY_SCALE)


def measure_skin(
    image: np.ndarray,
    *,
    keypoints: np.ndarray | None = None,
    roi: Box | None = None,
    state: SkinState | None = None,
    min_conf: float = 0.3,
) -> tuple[SkinSample | None, SkinState | None]:
    """One frame's skin: from a person's ``keypoints`` (17, 3), or from a fixed ``roi``.

    The skin mask is held (``state``) while the face stays within ``REKEY_SHARE`` of its
    width of where the mask was set, so that the mean colour is read through the same
    pixels from frame to frame (a mask redrawn every frame flickers with the sensor's
    noise), and the skin's displacement against that moment is measured
    (``patch_shift``) for the window to remove (``rrmon.pulse.window``). Without
    ``keypoints`` or ``roi`` the held mask is read again. Returns the sample (None where
    no face is seen, no ROI given and nothing held) and the state for the next frame.

    Examples
    --------
    A fixed ROI on a patch of skin, no person needed:

    >>> img = np.full((60, 80, 3), 30, np.uint8); img[10:50, 20:60] = (190, 130, 110)
    >>> s, st = measure_skin(img, roi=(20, 10, 60, 50))
    >>> s.pixels, s.colour.round(1).tolist(), s.shift.tolist(), st.key
    (1600.0, [190.0, 130.0, 110.0], [0.0, 0.0], 0)
    """
    img = np.asarray(image)
    h, w = img.shape[:2]
    geometry = None
    if roi is not None:
        x0, y0, x1, y1 = roi
        box: Box | None = (max(0, x0), max(0, y0), min(w, x1), min(h, y1))
        width = float(box[2] - box[0])
    elif keypoints is not None:
        geometry = face_geometry(keypoints, min_conf)
        box = geometry.box((h, w)) if geometry is not None else None
        width = geometry.width_px if geometry is not None else 0.0
    else:
        box = None
    if box is None:
        if keypoints is not None or state is None:
            return None, state
        box, width = state.box, state.width_px  # nothing new: read the held mask
    if box[2] - box[0] < 2 or box[3] - box[1] < 2:
        return None, state
    if state is None or _moved(state, box, width):
        weights, model = skin_weights(img, box, geometry, None if state is None else state.model)
        if geometry is not None:
            area = face_weights(geometry, box) > 0
        else:
            area = np.ones(weights.shape, dtype=bool)
        region = (
            max(0, box[0] - MOTION_PAD), max(0, box[1] - MOTION_PAD),
            min(w, box[2] + MOTION_PAD), min(h, box[3] + MOTION_PAD),
        )  # fmt: skip
        state = SkinState(
            box, weights, area, model, _gray(img, region), region,
            np.eye(2, 3, dtype=np.float32), width, 0 if state is None else state.key + 1,
        )  # fmt: skip
        shift = np.zeros(2)
    else:
        shift, warp = patch_shift(state.reference, _gray(img, state.region), state.warp)
        if warp is not None:
            state = replace(state, warp=warp)
            return _aligned_sample(img, state, warp, shift), state
    return skin_sample(img, state.box, state.weights, shift, state.key, state.area), state


ALIGN_INTERP = cv2.INTER_CUBIC  # keeps more of the skin's detail than bilinear


def _aligned_sample(
    img: np.ndarray, state: SkinState, warp: np.ndarray, shift: np.ndarray
) -> SkinSample:
    """The sample of the current frame moved back onto the mask's reference (``warp``)."""
    rx0, ry0, rx1, ry1 = state.region
    crop = np.ascontiguousarray(img[ry0:ry1, rx0:rx1])
    back = cv2.warpAffine(
        crop,
        warp,
        (rx1 - rx0, ry1 - ry0),
        flags=ALIGN_INTERP | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    x0, y0, x1, y1 = state.box
    inner = (x0 - rx0, y0 - ry0, x1 - rx0, y1 - ry0)
    sample = skin_sample(back, inner, state.weights, shift, state.key, state.area)
    return replace(sample, centre=sample.centre + np.array([rx0, ry0], dtype=np.float64))
