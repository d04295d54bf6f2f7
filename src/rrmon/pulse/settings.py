"""The heart-rate window's settings: every threshold in one place (issue 32).

``rrmon.pulse.window`` reads them (its module docstring says what each decides); the
profile's ``pulse`` section (``rrmon.config.PulseConfig``) sets the window's length and
hop.
"""

from __future__ import annotations

from dataclasses import dataclass

from rrmon.pulse.skin import MIN_SKIN_PX

HR_BAND_BPM = (40.0, 180.0)  # issue 32 §2


@dataclass(frozen=True, slots=True)
class PulseSettings:
    """Every threshold of the heart-rate window (see the module docstring and ``GATES``).

    ``snr_min_db`` was chosen on the simulator's tune split (``benchmarks/heart_rate.py``,
    docs/heart-rate.md): the lowest SNR that keeps every tune window that POS, CHROM and
    GREEN agree on within 5 BPM (the highest wrong one stood at 2.7 dB). A single
    channel has no second method to agree with, so ``snr_min_db_mono`` is set above it
    (the tune split's NIR windows, all right, reached 2.2 dB: too few to choose on).
    ``max_clipped``: saturated pixels are out of the skin mask; a quarter of the face
    saturated is an over-exposed face (the held-out subject's lit forehead is 11–17 %).
    """

    band_bpm: tuple[float, float] = HR_BAND_BPM
    window_s: float = 10.0  # the DARPA Triage Challenge scores the last 10 s
    hop_s: float = 1.0
    min_fps: float = 8.0
    max_fs: float = 30.0  # faster cameras are analysed at this rate
    min_coverage: float = 0.8
    max_gap_s: float = 0.5
    min_skin_px: float = float(MIN_SKIN_PX)
    max_clipped: float = 0.25
    min_level: float = 25.0
    max_light_change: float = 0.1
    max_face_motion: float = 0.05
    snr_min_db: float = 2.8
    snr_min_db_mono: float = 3.5
    agree_bpm: float = 4.0
    template_bpm: float = 6.0  # half-width of the SNR's template around f and 2f
    subharmonic_ratio: float = 0.5
    harmonic_share: float = 0.25
    harmonic_tolerance_bpm: float = 3.0
    filter_order: int = 4
    nfft: int = 4096
    methods: tuple[str, ...] = ("pos", "chrom", "green")
    remove_motion: bool = True
