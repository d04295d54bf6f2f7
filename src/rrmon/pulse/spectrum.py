"""Reading a pulse signal's spectrum: its rate, the SNR of de Haan & Jeanne (2013), and
whether the peak is a harmonic of the breathing or of the robot's vibration (issue 32).

See ``rrmon.pulse.window``'s module docstring for how the window uses them. Pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rrmon.pulse.settings import PulseSettings
from rrmon.signal.filtering import bandpass
from rrmon.signal.rate import subharmonic_correction
from rrmon.signal.sqi import Spectrum, band_spectrum

VIBRATION_HARMONICS = 3  # a motor's or a gait's rhythm: its fundamental and two harmonics


@dataclass(frozen=True, slots=True)
class MethodEstimate:
    """One pulse method's reading of a window: its rate (None: no in-band peak), the
    SNR (dB) and the template's share of the band's power (0–1)."""

    method: str
    hr_bpm: float | None
    snr_db: float
    share: float
    correction: str = ""


def template_share(spec: Spectrum, f_hz: float, half_width_hz: float) -> float:
    """The share of the band's power within ``half_width_hz`` of ``f_hz`` and of its
    first harmonic ``2·f_hz`` (de Haan & Jeanne 2013, SNR), in [0, 1].

    Examples
    --------
    >>> f = np.linspace(0.5, 3.5, 301)
    >>> spec = Spectrum(f, np.exp(-((f - 1.2) / 0.03) ** 2) + 0.001, (0.67, 3.0))
    >>> round(template_share(spec, 1.2, 0.1), 3)
    0.965
    """
    band = spec.inband
    p = spec.power[band]
    f = spec.f[band]
    total = float(p.sum())
    if total <= 0:
        return 0.0
    near = (np.abs(f - f_hz) <= half_width_hz) | (np.abs(f - 2.0 * f_hz) <= half_width_hz)
    return float(p[near].sum() / total)


def snr_db(share: float) -> float:
    """``10·log10(S/N)`` of a template share ``S/(S + N)`` (clipped to ±60 dB)."""
    s = float(np.clip(share, 1e-6, 1.0 - 1e-6))
    return float(10.0 * np.log10(s / (1.0 - s)))


def estimate(
    x: np.ndarray, fs: float, method: str, settings: PulseSettings
) -> tuple[MethodEstimate, Spectrum]:
    """One pulse signal's rate, SNR and spectrum: ``x`` (n,) at ``fs`` Hz, not yet
    band-passed.

    Examples
    --------
    >>> t = np.arange(0, 10, 1 / 30)
    >>> rng = np.random.default_rng(1)
    >>> x = np.sin(2 * np.pi * 1.2 * t) + 0.3 * rng.standard_normal(t.size)
    >>> e, _ = estimate(x, 30.0, "test", PulseSettings())
    >>> round(e.hr_bpm), e.snr_db > 5
    (72, True)
    """
    band = settings.band_bpm
    xf = bandpass(x, fs, band, settings.filter_order)
    n = xf.shape[0]
    spec = band_spectrum(xf, fs, band, segment_s=n / fs, nfft=settings.nfft)
    f_peak, p_peak = spec.peak()
    if p_peak <= 0:
        return MethodEstimate(method, None, snr_db(0.0), 0.0), spec
    resolution = fs / n
    f_hz, label = subharmonic_correction(f_peak, spec, settings.subharmonic_ratio, resolution)
    if label:  # refine the subharmonic's own peak
        near = np.abs(spec.f - f_hz) <= resolution / 2
        if near.any():
            f_hz = float(spec.f[near][np.argmax(spec.power[near])])
    share = template_share(spec, f_hz, settings.template_bpm / 60.0)
    return MethodEstimate(method, 60.0 * f_hz, snr_db(share), share, label), spec


def breathing_harmonic(
    spec: Spectrum, hr_bpm: float, rr_bpm: float | None, settings: PulseSettings
) -> tuple[bool, float | None]:
    """Whether the peak at ``hr_bpm`` is a harmonic of breathing at ``rr_bpm``, and the
    largest neighbour's power over the peak's (None: the peak is no harmonic of it).

    The peak is a breathing harmonic when it lies within ``harmonic_tolerance_bpm``
    (or half a frequency bin) of k·rr (k ≥ 2) and the spectrum has a peak of its own at
    (k − 1)·rr or (k + 1)·rr, inside the band, with ``harmonic_share`` of the peak's
    power (see the module docstring).

    Examples
    --------
    >>> f = np.linspace(0.5, 3.2, 541)
    >>> bumps = lambda *hz: sum(np.exp(-((f - h) / 0.03) ** 2) for h in hz) + 1e-3
    >>> s = PulseSettings()
    >>> breathing_harmonic(Spectrum(f, bumps(1.0), (0.67, 3.0)), 60.0, 30.0, s)[0]
    False
    >>> breathing_harmonic(Spectrum(f, bumps(1.0, 1.5, 2.0), (0.67, 3.0)), 60.0, 30.0, s)[0]
    True
    """
    if rr_bpm is None or rr_bpm <= 0 or not np.isfinite(rr_bpm):
        return False, None
    k = int(round(hr_bpm / rr_bpm))
    resolution = float(spec.f[1] - spec.f[0]) if spec.f.size > 1 else 0.0
    tol = max(settings.harmonic_tolerance_bpm, 30.0 * resolution)
    if k < 2 or abs(hr_bpm - k * rr_bpm) > tol:
        return False, None
    p_peak = spec.power_near(hr_bpm / 60.0, tol / 60.0)
    if p_peak <= 0:
        return False, None
    worst = 0.0
    for j in (k - 1, k + 1):
        f_j = j * rr_bpm / 60.0
        if not spec.band_hz[0] <= f_j <= spec.band_hz[1]:
            continue
        if spec.has_peak_near(f_j, tol / 60.0):
            worst = max(worst, spec.power_near(f_j, tol / 60.0) / p_peak)
    return worst >= settings.harmonic_share, worst


def vibration_distance(hr_bpm: float, vibration_hz: Sequence[float], fs: float) -> float | None:
    """The distance (BPM) of ``hr_bpm`` from the nearest of the first
    ``VIBRATION_HARMONICS`` harmonics of a vibration, or from its alias at the sampling
    rate ``fs`` (a vibration faster than the camera folds into the band); None without
    a vibration.

    Examples
    --------
    A 2.6 Hz vibration sampled at 4 Hz aliases to 1.4 Hz (84 BPM):

    >>> round(vibration_distance(84.5, [2.6], 4.0), 3)
    0.5
    """
    best: float | None = None
    nyq = fs / 2.0
    for fv in vibration_hz:
        if not fv > 0:
            continue
        for k in range(1, VIBRATION_HARMONICS + 1):
            f = (k * fv) % fs
            f = fs - f if f > nyq else f  # the alias of k·fv at fs
            d = abs(hr_bpm - 60.0 * f)
            best = d if best is None else min(best, d)
    return best
