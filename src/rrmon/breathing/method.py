"""The settings of one window's analysis and what it carries to the next (paper §III-C…E).

``WindowMethod`` holds every setting of ``rrmon.breathing.window.analyse_window``, built
once from the profile; ``WindowHistory`` is what a window needs from the windows before
it (state in, state out, as ``scipy.signal.sosfilt`` does with ``zi``).
"""

from __future__ import annotations

from dataclasses import dataclass

from rrmon.breathing.presence import BreathingState
from rrmon.breathing.uncertainty import ErrorModel, load_error_model
from rrmon.config import BreathingConfig, EgoMotionConfig, Modality, Profile, Thresholds

NEIGHBOURS = 2  # accepted windows the cross-window check compares with (§III-E)


@dataclass(frozen=True, slots=True)
class WindowMethod:
    """Every setting of one window's analysis, for one modality (paper §III-C…E).

    ``modality`` and ``error_model`` give each accepted window its interval
    (``rrmon.breathing.uncertainty``; None: no interval).
    """

    window_s: float
    step_s: float
    history_s: float
    min_fps: float
    max_fps: float
    max_gap_s: float
    band_bpm: tuple[float, float]
    filter_order: int
    top_k: int
    selection: str
    background_components: int
    welch_segment_s: float
    nfft: int
    weights: tuple[float, float, float]
    prominence_scale: float
    spectrum: str
    min_coverage: float
    thresholds: Thresholds
    harmonic_ratio: float
    cross_window_tolerance: float
    cross_window_support: float
    breathing: BreathingConfig
    ego: EgoMotionConfig = EgoMotionConfig()
    modality: str = ""
    error_model: ErrorModel | None = None
    gates: str = "rrmon"  # "paper": the paper's window gates alone (SqiConfig.gates)

    @property
    def settle_s(self) -> float:
        """How far behind a window's end the breathing rule examines its samples."""
        return 0.5 * self.breathing.smooth_s + 1.0

    @property
    def baseline_windows(self) -> int:
        """Accepted windows in the breathing baseline (``breathing.baseline_s`` of steps)."""
        return max(1, int(round(self.breathing.baseline_s / self.step_s)))

    @classmethod
    def from_profile(cls, profile: Profile, modality: Modality) -> WindowMethod:
        """The method of ``profile`` with the SQI gates of ``modality`` (Table III)."""
        s, w, q, r = profile.signal, profile.window, profile.sqi, profile.rate
        return cls(
            window_s=w.window_s,
            step_s=w.step_s,
            history_s=w.history_s,
            min_fps=w.min_fps,
            max_fps=w.max_fps,
            max_gap_s=w.max_gap_s,
            band_bpm=tuple(s.band_bpm),
            filter_order=s.filter_order,
            top_k=s.top_k,
            selection=s.selection,
            background_components=s.background_components,
            welch_segment_s=w.welch_segment_s,
            nfft=w.nfft,
            weights=(q.w_flatness, q.w_prominence, q.w_autocorr),
            prominence_scale=q.prominence_scale,
            spectrum=q.spectrum,
            min_coverage=q.min_coverage,
            thresholds=profile.thresholds_for(modality),
            harmonic_ratio=r.harmonic_power_ratio,
            cross_window_tolerance=r.cross_window_tolerance,
            cross_window_support=r.cross_window_support,
            breathing=profile.breathing,
            ego=profile.ego,
            modality=str(modality),
            error_model=load_error_model(),
            gates=q.gates,
        )


@dataclass(frozen=True, slots=True)
class WindowHistory:
    """What a window needs from the windows before it (state in, state out).

    ``rates`` are the last ``NEIGHBOURS`` accepted rates (the cross-window check, §III-E);
    ``breathing`` the amplitude baseline and the apnea rule's state (``rrmon.breathing.presence``).
    """

    rates: tuple[float, ...] = ()
    breathing: BreathingState = BreathingState()
