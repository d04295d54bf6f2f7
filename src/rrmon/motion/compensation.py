"""Removing the camera's own motion from a window's chest signals (beyond the paper).

The camera's motion at the chest (``rrmon.motion.summary.EgoMotionSummary``) is summarised
per window (``motion_check``: moving or not, its displacement, rotation, zoom and fit),
put on the window's uniform grid (``motion_regressors``), fitted out of every block at
every frequency (``compensate_motion``), and the share of the chest's in-band power it
accounted for is read from the spectra before and after (``explained_share``). The
window's camera gates (``rrmon.breathing.gates``: ``camera_explained``, ``camera_lost``,
``camera_zoom``, ``camera_turn``) read these numbers. Pure: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from rrmon.config import EgoMotionConfig
from rrmon.motion.summary import EgoMotionSummary
from rrmon.signal.filtering import band_edges_hz, remove_common, resample_uniform

LINEAR_PX = 1.0  # rms camera displacement at the chest beyond which the fit is not linear


@dataclass(frozen=True, slots=True)
class MotionCheck:
    """The camera's motion at the chest over one window (``rrmon.motion.summary``).

    ``compensated``: its rms displacement ``rms_px`` exceeds ``ego.moving_fraction`` of
    the frame width and three times the estimate's own error, or the blocks' shift that
    follows it changed during the samples the window filters (their signals then carry
    the shift's steps, which only the fit removes): the window's blocks are cleaned of
    it (``compensate_motion``) and its camera gates read how well that went;
    ``moving``: the motion is more than that cleaning removes (``in_proportion``; until
    the window has weighed it against the chest's scale, the same as ``compensated``);
    ``rotation_deg`` and ``scale_pct`` are the ranges of its rotation and zoom,
    ``residual_px`` the similarity fit's median residual, ``hz`` the dominant frequency
    of the displacement, ``lost`` the share of frames without an estimate and
    ``explained`` (compensated windows only) the share of the selected chest blocks'
    in-band power that the camera's motion accounted for; ``followed`` whether the
    blocks' shift changed, ``band_px`` the rms of the camera's displacement inside the band net
    of the estimate's own error (``band_rms_px``) and ``left_px`` what a compensation
    leaves of it (``left_after_compensation``).
    """

    moving: bool
    rms_px: float
    rotation_deg: float
    scale_pct: float
    residual_px: float | None
    hz: float | None
    lost: float
    explained: float | None = None
    compensated: bool = False
    followed: bool = False
    band_px: float = 0.0
    left_px: float = 0.0


def motion_check(
    motion: EgoMotionSummary,
    start: float,
    end: float,
    cfg: EgoMotionConfig,
    band_bpm: tuple[float, float] = (8.0, 35.0),
) -> MotionCheck:
    """Summarise the camera's motion inside ``[start, end]``: compensated or not.

    Compensated: the camera displaced the chest by more than ``ego.moving_fraction`` of
    the frame width (rms), and by more than three times the estimate's own rms error
    (``EgoMotionSummary.noise_px``: a still camera's estimate wanders by that much), or
    the blocks' whole-pixel shift changed. ``moving`` starts equal to it; the window
    weighs it against the chest's breathing once its scale is known (``in_proportion``).
    """
    w = motion.within(start, end)
    rms = w.rms_px
    # a still camera's estimate wanders by its own error: compensating needs three times that
    floor = max(cfg.moving_fraction * motion.width_px, 3.0 * w.noise_px)
    followed = bool(motion.followed.any())
    compensated = rms > floor or followed
    band, noise = band_rms_px(w, band_bpm)
    return MotionCheck(
        moving=compensated,
        rms_px=rms,
        rotation_deg=w.rotation_range_deg,
        scale_pct=w.scale_change_pct,
        residual_px=w.median_residual_px,
        hz=w.dominant_hz(),
        lost=w.lost,
        compensated=compensated,
        followed=followed,
        band_px=band,
        left_px=left_after_compensation(band, noise),
    )


def band_rms_px(motion: EgoMotionSummary, band_bpm: tuple[float, float]) -> tuple[float, float]:
    """The rms displacement of the chest's edge by the camera inside the band, net of the
    estimate's own error, and that error inside the band (both px).

    The displacement (x, y, and the rotation and zoom at the ROI's edge) is put on a
    uniform grid at the frames' median rate fs and its Hann periodogram summed over the
    band. The estimate's error (``EgoMotionSummary.noise_px``, rms per frame) is taken as
    white: its share of the band is ``(hi − lo) / (fs / 2)``; its power is taken off the
    measured one (never below 0). Zero for fewer than 8 frames.
    """
    if motion.t.size < 8:
        return 0.0, 0.0
    fs = 1.0 / float(np.median(np.diff(motion.t)))
    grid = np.arange(motion.t[0], motion.t[-1], 1.0 / fs)
    r = motion.radius_px
    cols = np.column_stack([
        motion.shift, np.radians(motion.rotation_deg) * r, (motion.scale - 1.0) * r
    ])  # fmt: skip
    x = np.stack([np.interp(grid, motion.t, c) for c in cols.T], axis=1)
    f, p = signal.periodogram(signal.detrend(x, axis=0), fs=fs, axis=0, window="hann")
    lo, hi = band_edges_hz(band_bpm, fs)
    inb = (f >= lo) & (f <= hi)
    measured = float(p[inb].sum() * (f[1] - f[0])) if f.size > 1 else 0.0
    noise = motion.noise_px**2 * min(1.0, (hi - lo) / (fs / 2.0))
    return float(np.sqrt(max(measured - noise, 0.0))), float(np.sqrt(noise))


def left_after_compensation(band_px: float, noise_px: float) -> float:
    """What a least-squares fit on the measured motion leaves of the camera's motion (px).

    Regression dilution (an error in the regressor): a motion of rms ``band_px`` measured
    with an independent error of rms ``noise_px`` is fitted with its gain shrunk by
    λ = m² / (m² + e²), which leaves m·e / √(m² + e²) of the motion in the signal — never
    more than the motion, never more than the estimate's error.

    >>> round(left_after_compensation(0.3, 0.03), 4), left_after_compensation(0.0, 0.03)
    (0.0299, 0.0)
    """
    total = band_px**2 + noise_px**2
    return 0.0 if total <= 0 else float(band_px * noise_px / np.sqrt(total))


def in_proportion(check: MotionCheck, px_per_m: float | None, min_excursion_mm: float) -> bool:
    """Whether a compensated window's camera motion is more than its compensation removes.

    Moving where the motion is beyond the fit's linear reach: ``LINEAR_PX`` (1 px) rms
    at the chest's edge. The fit takes a block's intensity to follow a displacement
    linearly, which holds only while the displacement stays inside the finest texture
    the image resolves, a pixel; past it the second-order term is as large as the first
    and the fit leaves it (a trot's bob and pitch: several pixels). Moving also where
    what the fit leaves in the band (``left_px``, ``left_after_compensation``) could move
    the chest by as much as the weakest breathing the window is meant to detect,
    ``min_excursion_mm`` (1 mm, a quarter of quiet breathing's low end;
    ``rrmon.breathing.detectability``) at the subject's scale ``px_per_m``. Without a
    scale nothing can be weighed: a compensated window stays moving. A standing robot's
    shake of 0.6 px rms at 3 m on a 640-px frame, mostly above the band, leaves about
    0.03 px against 0.15 px for 1 mm.

    >>> still = MotionCheck(True, 0.6, 0.0, 0.0, None, 9.0, 0.0, compensated=True,
    ...                     band_px=0.2, left_px=0.03)
    >>> in_proportion(still, 150.0, 1.0), in_proportion(still, None, 1.0)
    (False, True)
    >>> import dataclasses
    >>> in_proportion(dataclasses.replace(still, rms_px=2.4), 150.0, 1.0)
    True
    """
    if not check.compensated:
        return False
    if check.rms_px >= LINEAR_PX or px_per_m is None:
        return True
    return check.left_px >= px_per_m * min_excursion_mm / 1000.0


def motion_regressors(
    motion: EgoMotionSummary, fs: float, t_first: float, end: float
) -> np.ndarray:
    """The camera's motion on a window's uniform grid (``resample_uniform``): the chest's
    displacement that the blocks' whole-pixel shift did not follow (x, y), the rotation
    and the zoom, one column each."""
    cols = np.column_stack([motion.remainder, motion.rotation_deg, motion.scale])
    if motion.t.size < 2:
        n = int(np.floor((end - t_first) * fs * (1 + 1e-6))) + 1
        return np.zeros((n, cols.shape[1]))
    return resample_uniform(motion.t, cols, fs, t_first, end)[1]


def compensate_motion(x: np.ndarray, regressors: np.ndarray) -> np.ndarray:
    """The block signals ``x`` (N, c) without what the camera's motion explains.

    A block's intensity, or its measured displacement, follows a small displacement of
    the picture linearly, with a gain of its own (its gradient; its distance from the
    chest's centre for a rotation or zoom; for a subject nearer than the scene, the
    parallax), so one least-squares fit per block on the motion's ``regressors`` (N, m)
    (``motion_regressors``), both detrended, removes the camera's motion at every
    frequency (``rrmon.signal.filtering.remove_common`` with every regressor as a mode): the
    gait, its footfall jolts, and their in-band irregularity and subharmonics, as far as
    they act linearly. At every frequency, not only in the band: the noise floor is read
    above the band (``rrmon.breathing.amplitude``), where a gait's harmonics would otherwise
    pass for sensor noise. Over a window's N samples of the whole bandwidth, the fit takes
    about m/N of a signal the camera does not move.
    """
    xd = signal.detrend(x, axis=0)
    return remove_common(xd, signal.detrend(regressors, axis=0), regressors.shape[1])


def explained_share(
    before: np.ndarray,
    after: np.ndarray,
    fs: float,
    band_bpm: tuple[float, float],
    segment_s: float,
) -> float:
    """Share of the in-band power of ``before`` (n, k) that its cleaning removed (0–1).

    Read from Welch spectra (Hann segments of ``segment_s``), not from the samples: a
    zero-phase filter's edge leaves a strong out-of-band motion (a 2 Hz gait) a transient
    at the window's end that the fit removes exactly (it is linear) and that should not
    count as camera motion in the band.
    """
    n = before.shape[0]
    nper = max(8, min(n, int(round(segment_s * fs))))
    f, p = signal.welch(np.concatenate([before - after, after], 1), fs=fs, nperseg=nper, axis=0)
    lo, hi = band_edges_hz(band_bpm, fs)
    inb = (f >= lo) & (f <= hi)
    k = before.shape[1]
    removed, left = float(p[inb, :k].sum()), float(p[inb, k:].sum())
    return 0.0 if removed + left <= 0 else removed / (removed + left)
