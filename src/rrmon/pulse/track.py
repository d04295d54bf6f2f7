"""A subject's skin samples as arrays, and the skin's motion removed from its colour.

``SkinTrack`` holds one row per frame (``rrmon.pulse.skin.SkinSample``); ``remove_motion``
fits what the skin's measured displacement explains of its colour and takes it out
(a fixed mask over moving skin reads a different mix of its texture);
``face_motion`` is the ``face_motion`` gate's measure. Pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rrmon.pulse.skin import SkinSample
from rrmon.signal.filtering import bandpass

_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class SkinTrack:
    """Skin samples of a subject, one row per frame (``rrmon.pulse.skin.SkinSample``).

    ``t`` (n,) seconds, ``colour`` (n, c) mean RGB (c = 3) or level (c = 1), 0–255 (NaN
    where no skin was seen), ``pixels``, ``clipped``, ``level`` (n,) as the sample's
    fields, ``centre`` (n, 2) frame pixels, ``size_px`` (n,) the face's width (or the
    fixed ROI's), ``shift`` (n, 2) the skin's displacement (px) against its mask's
    reference and ``key`` (n,) which mask (``rrmon.pulse.skin.measure_skin``); None: no
    motion measured (zeros, one mask).
    """

    t: np.ndarray
    colour: np.ndarray
    pixels: np.ndarray
    clipped: np.ndarray
    level: np.ndarray
    centre: np.ndarray
    size_px: np.ndarray
    shift: np.ndarray | None = None
    key: np.ndarray | None = None

    @classmethod
    def from_samples(
        cls,
        t: Sequence[float],
        samples: Sequence[SkinSample | None],
        size_px: Sequence[float] | float,
        channels: int = 3,
    ) -> SkinTrack:
        """A track from per-frame samples (None: no skin in that frame)."""
        n = len(samples)
        colour = np.full((n, channels), np.nan)
        pixels, clipped, level = np.zeros(n), np.full(n, np.nan), np.full(n, np.nan)
        centre, shift = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
        key = np.full(n, -1, dtype=np.int64)
        for i, s in enumerate(samples):
            if s is None:
                continue
            colour[i, : s.colour.size] = s.colour
            pixels[i], clipped[i], level[i], centre[i] = s.pixels, s.clipped, s.level, s.centre
            shift[i], key[i] = s.shift, s.key
        size = np.broadcast_to(np.asarray(size_px, dtype=np.float64), (n,)).copy()
        t_ = np.asarray(t, dtype=np.float64)
        return cls(t_, colour, pixels, clipped, level, centre, size, shift, key)

    def between(self, start: float, end: float) -> SkinTrack:
        """The rows with ``start ≤ t ≤ end``."""
        m = (self.t >= start - _EPS) & (self.t <= end + _EPS)
        cut = [getattr(self, k) for k in _FIELDS]
        return SkinTrack(*(None if v is None else v[m] for v in cut))

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: the rows that hold skin."""
        return np.isfinite(self.colour).all(axis=1) & (self.pixels > 0)

    @property
    def seen(self) -> np.ndarray:
        """(n,) bool: the rows where a face (or the ROI) was seen, skin or not."""
        return np.isfinite(self.clipped) | self.valid


MIN_MOTION_PX = 0.1  # below this range of the skin's displacement nothing is fitted

_FIELDS = ("t", "colour", "pixels", "clipped", "level", "centre", "size_px", "shift", "key")


def _by_key(x: np.ndarray, key: np.ndarray) -> np.ndarray:
    """``x`` (n, k) less its mean over each run of one ``key`` (a held mask's samples)."""
    out = np.array(x, dtype=np.float64)
    for k in np.unique(key):
        m = key == k
        out[m] -= out[m].mean(axis=0)
    return out


def remove_motion(
    colour: np.ndarray,
    shift: np.ndarray,
    key: np.ndarray,
    fs: float,
    band_bpm: tuple[float, float],
    order: int,
) -> tuple[np.ndarray, float]:
    """The skin colour (n, c) with what the skin's motion explains removed, and the share
    of the colour's in-band power that was (0–1).

    A fixed mask over moving skin reads a different mix of its texture: the mean colour
    changes by −∇I·d for a displacement d (a robot's stance tremor of a tenth of a pixel
    at 1–3 Hz changes it by more than the pulse does). ``rrmon.pulse.skin`` reads the
    mask on the frame moved back by d; what that leaves is fitted here. Each channel's
    relative change is fitted on the displacement (``shift`` (n, 2) px, both taken about
    their mean within each mask ``key``, so a new mask's step is no motion), both
    band-passed to the pulse band so that the fit answers for the band only, and the fit
    is subtracted at every frequency, as ``rrmon.motion.compensation`` does for the
    chest. Below ``MIN_MOTION_PX`` of motion nothing is fitted.

    Examples
    --------
    >>> t = np.arange(0, 10, 1 / 30)
    >>> d = 0.2 * np.c_[np.sin(2 * np.pi * 1.9 * t), np.cos(2 * np.pi * 2.3 * t)]
    >>> colour = 120 * (1 + np.c_[0.01 * d[:, 0], 0.02 * d[:, 1], -0.01 * d[:, 0]])
    >>> clean, share = remove_motion(colour, d, np.zeros(t.size, int), 30.0, (40, 180), 4)
    >>> float(np.ptp(clean, axis=0).max()) < 1e-6, round(share, 3)
    (True, 1.0)
    """
    x = np.asarray(colour, dtype=np.float64)
    mean = x.mean(axis=0)
    cn = x / np.where(np.abs(mean) > _EPS, mean, np.inf) - 1.0
    d = np.asarray(shift, dtype=np.float64)
    ok = np.isfinite(d).all(axis=1)
    if ok.sum() < max(8, 0.8 * d.shape[0]):
        return x, 0.0
    if not ok.all():
        idx = np.arange(d.shape[0])
        d = np.column_stack([np.interp(idx, idx[ok], d[ok, j]) for j in range(2)])
    if not (np.ptp(d, axis=0) >= MIN_MOTION_PX).any():
        return x, 0.0  # the skin did not move: nothing to remove, no fit to pay for
    d = _by_key(d, key)
    c = _by_key(cn, key)
    db = bandpass(d, fs, band_bpm, order)
    cb = bandpass(c, fs, band_bpm, order)
    beta, *_ = np.linalg.lstsq(db, cb, rcond=None)
    total = float((cb**2).sum())
    explained = float(((db @ beta) ** 2).sum()) / total if total > 0 else 0.0
    clean = (c - d @ beta + cn.mean(axis=0) + 1.0) * mean
    return clean, float(min(1.0, explained))


def on_grid(
    ts: np.ndarray, shift: np.ndarray, key: np.ndarray | None, grid: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray]:
    """The skin's displacement and mask key on the uniform ``grid`` (None: too few
    displacements measured to use)."""
    ok = np.isfinite(shift).all(axis=1)
    keys = np.zeros(ts.size, dtype=np.int64) if key is None else np.asarray(key)
    at = np.clip(np.searchsorted(ts, grid, side="right") - 1, 0, ts.size - 1)
    if ok.sum() < max(8, 0.8 * ok.size):
        return None, keys[at]
    filled = np.column_stack([np.interp(ts, ts[ok], shift[ok, j]) for j in range(2)])
    # a mask's reference restarts its displacement: interpolate within a key only
    out = np.column_stack([np.interp(grid, ts, filled[:, j]) for j in range(2)])
    k = keys[at]
    step = np.flatnonzero(np.diff(k)) + 1
    for i in step:  # the grid sample straddling a new mask takes the new mask's value
        out[i] = filled[np.searchsorted(ts, grid[i], side="left").clip(0, ts.size - 1)]
    return out, k


def face_motion(seg: SkinTrack, valid: np.ndarray, size: float) -> float:
    """The skin's rms displacement in a window over the face's width ``size``: from the
    measured shift about each mask's mean where there is one, else from the centroid."""
    if size <= 0:
        return 0.0
    if seg.shift is not None:
        d = seg.shift[valid]
        ok = np.isfinite(d).all(axis=1)
        if ok.sum() >= 2:
            key = np.zeros(ok.sum(), int) if seg.key is None else seg.key[valid][ok]
            d = _by_key(d[ok], key)
            return float(np.sqrt((d**2).sum(axis=1).mean()) / size)
    cen = seg.centre[valid]
    ok = np.isfinite(cen).all(axis=1)
    if ok.sum() < 2:
        return 0.0
    d = cen[ok] - cen[ok].mean(axis=0)
    return float(np.sqrt((d**2).sum(axis=1).mean()) / size)
