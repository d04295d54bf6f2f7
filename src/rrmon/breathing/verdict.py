"""One measure's verdict on a window: quality, rate and the checks on it (paper §III-D/E).

``judge`` scores a window's retained signals with the SQI (Eq. (3) and the hard gates of
Table III, ``rrmon.signal.sqi.assess_window``) and estimates its rate with the harmonic
and cross-window checks (``rrmon.signal.rate``); ``judge_measure`` takes one measure's
block signals (intensity or displacement) from band-pass to verdict, adding the noise
floor, below-the-band and slower-motion gates; ``choose_measure`` picks the measure a
window's rate comes from. Each verdict carries the gates it reached
(``rrmon.breathing.gates``), in the order they were evaluated.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rrmon.breathing.amplitude import Amplitude, signal_to_noise
from rrmon.breathing.gates import GATES
from rrmon.breathing.method import NEIGHBOURS, WindowMethod
from rrmon.motion.compensation import MotionCheck, explained_share
from rrmon.signal.blocks import MOTION
from rrmon.signal.filtering import bandpass, remove_common, top_k_by_energy, top_k_by_periodicity
from rrmon.signal.gates import GateCheck
from rrmon.signal.rate import (
    HARMONIC_MAX,
    below_band,
    below_band_powers,
    cross_window_check,
    raw_spectrum,
    slower_dominant,
    slower_powers,
    window_rate,
)
from rrmon.signal.reasons import Reason
from rrmon.signal.sqi import MIN_SAMPLES, SqiResult, assess_window

# the divisor each harmonic correction applies: the value of its gate
DIVISORS = {"": 1, "f/2": 2, "f/3": 3, "cross_window_2x": 2, "cross_window_3x": 3}
# the SQI's gates in the order assess_window tries them, with what each reads
_QUALITY = ("too_few_samples", "spectral_flatness", "peak_prominence", "sqi", "coverage")


@dataclass(frozen=True, slots=True)
class Verdict:
    """A window's quality, decision and rate in one measure (paper §III-D/E), and the
    gates it reached (``rrmon.breathing.gates``)."""

    quality: SqiResult
    accepted: bool
    rr_bpm: float | None
    correction: str  # "", "f/2", "f/3", "cross_window_2x", "cross_window_3x"
    reason: Reason | None
    gates: tuple[GateCheck, ...] = ()

    def passing(self, check: GateCheck) -> Verdict:
        """This verdict with ``check`` added: rejected, with its gate's reason, where it
        failed."""
        gates = (*self.gates, check)
        if check.passed:
            return dataclasses.replace(self, gates=gates)
        reason = GATES[check.gate].reason
        return dataclasses.replace(self, accepted=False, rr_bpm=None, reason=reason, gates=gates)


def quality_gates(sq: SqiResult, n: int, method: WindowMethod) -> tuple[GateCheck, ...]:
    """The SQI's gates that ``sq`` (``assess_window`` on ``n`` samples) reached: each one
    passed up to the failed one that gave ``sq.reason`` (paper §III-D, Table III)."""
    th = method.thresholds
    read = {
        "too_few_samples": (n, MIN_SAMPLES),
        "spectral_flatness": (sq.spectral_flatness, th.flatness_max),
        "peak_prominence": (sq.peak_prominence, th.prominence_min),
        "sqi": (sq.sqi, th.sqi_min),
        "coverage": (sq.coverage, method.min_coverage),
    }
    out = []
    for name in _QUALITY:
        gate = GATES[name]
        out.append(gate.check(gate.reason != sq.reason, *read[name]))
        if gate.reason == sq.reason:
            break
    return tuple(out)


def judge(
    strong: np.ndarray, fs: float, method: WindowMethod, previous_rr: Sequence[float] = ()
) -> Verdict:
    """Score a window's retained signals and estimate its rate (paper §III-D, §III-E).

    ``strong`` is (n, k): the window's band-passed signals at ``fs`` Hz, strongest first.
    The SQI (Eq. (3)) with the modality's hard gates decides; an accepted window gets
    the median-voted rate with its subharmonic and cross-window checks.

    Examples
    --------
    >>> from rrmon.config import Modality, load_profile
    >>> from rrmon.signal.filtering import bandpass
    >>> m = WindowMethod.from_profile(load_profile(), Modality.RGB)
    >>> t = np.arange(0, 15, 0.1)
    >>> x = bandpass(np.sin(2 * np.pi * 0.3 * t)[:, None] * [1.0, 0.8], 10.0, (8, 35), 5)
    >>> v = judge(x, 10.0, m)
    >>> v.accepted, round(v.rr_bpm), [g.gate for g in v.gates if g.passed][-3:]
    (True, 18, ['rate', 'subharmonic', 'cross_window'])
    """
    th = method.thresholds
    sq, spec = assess_window(
        strong,
        fs,
        method.band_bpm,
        segment_s=method.welch_segment_s,
        nfft=method.nfft,
        weights=method.weights,
        prominence_scale=method.prominence_scale,
        sqi_min=th.sqi_min,
        flatness_max=th.flatness_max,
        prominence_min=th.prominence_min,
        spectrum=method.spectrum,
        min_coverage=method.min_coverage,
    )
    gates = quality_gates(sq, strong.shape[0], method)
    if not sq.accepted:
        return Verdict(sq, False, None, "", sq.reason, gates)
    est = window_rate(
        strong, fs, method.band_bpm, spec, nfft=method.nfft, harmonic_ratio=method.harmonic_ratio
    )
    if est is None:
        return Verdict(sq, True, None, "", None, gates).passing(GATES["rate"].check(False, 0, 1))
    rr, cross = cross_window_check(
        est.rr_bpm,
        list(previous_rr)[-NEIGHBOURS:],
        spec,
        tolerance=method.cross_window_tolerance,
        support=method.cross_window_support,
        resolution_hz=1.0 / method.window_s,
    )
    gates += (
        GATES["rate"].check(True, est.votes, 1),
        GATES["subharmonic"].check(True, DIVISORS[est.correction], method.harmonic_ratio),
        GATES["cross_window"].check(True, DIVISORS[cross], method.cross_window_tolerance),
    )
    return Verdict(sq, True, rr, cross or est.correction, None, gates)


def _ratio(powers: tuple[float, float] | None) -> float | None:
    """A gate's value: the first power over the second, None where there is none."""
    return None if powers is None or powers[1] <= 0 else powers[0] / powers[1]


def judge_measure(
    raw: np.ndarray,
    background: np.ndarray | None,
    before: np.ndarray,
    amp: Amplitude,
    move: MotionCheck | None,
    fs: float,
    method: WindowMethod,
    previous_rr: Sequence[float] = (),
) -> tuple[Verdict, MotionCheck | None]:
    """One measure's verdict on a window, and its camera motion with the share explained.

    ``raw`` (N, c) are the measure's chest blocks on the window's uniform grid at ``fs``
    Hz with the history before it, cleaned of the camera's motion where it moved;
    ``background`` the blocks away from the subject (their leading common modes are
    removed, ``signal.background_components``), ``before`` (n, c) the window's chest
    band-passed before the cleaning, ``amp`` its amplitude and noise floor
    (``rrmon.breathing.amplitude.measure_amplitude``) and ``move`` the camera's motion
    (``rrmon.motion.compensation.motion_check``), or None. The window's top-k blocks
    (paper Eq. (1), or by periodicity) are judged (``judge``); an accepted rate must
    then stand above the noise floor, be no harmonic of breathing below the band
    (``rrmon.signal.rate.below_band``) and outweigh any slower motion
    (``rrmon.signal.rate.slower_dominant``), unless ``method.gates`` is ``paper``.
    """
    n = amp.t.size
    filt = bandpass(raw, fs, method.band_bpm, method.filter_order)[-n:]
    if background is not None and method.background_components > 0:
        ref = bandpass(background, fs, method.band_bpm, method.filter_order)[-n:]
        filt = remove_common(filt, ref, method.background_components)
    if method.selection == "periodicity":
        top = top_k_by_periodicity(filt, fs, method.band_bpm, method.top_k, method.welch_segment_s)
    else:
        top = top_k_by_energy(filt, method.top_k)
    if move is not None and move.compensated:
        share = explained_share(
            before[:, top], filt[:, top], fs, method.band_bpm, method.welch_segment_s
        )
        move = dataclasses.replace(move, explained=share)
    v = judge(filt[:, top], fs, method, previous_rr)
    if method.gates == "paper":  # the paper's gates alone (SqiConfig.gates)
        return v, move
    if v.accepted:
        # a periodicity with less in-band power than noise alone puts there
        snr = signal_to_noise(amp, method.top_k)
        v = v.passing(GATES["noise_floor"].check(not snr < 1.0, snr, 1.0))
    if v.accepted:
        assert v.rr_bpm is not None
        spec = raw_spectrum(raw[:, top], fs, method.nfft)  # once, for both tests
        slow = below_band(spec, v.rr_bpm, method.band_bpm)
        value = _ratio(below_band_powers(spec, v.rr_bpm, method.band_bpm))
        v = v.passing(GATES["below_band"].check(not slow, value, HARMONIC_MAX))
        if v.accepted:
            # the filter's lower edge over sway or drift, not a breathing rhythm
            slower = slower_dominant(spec, v.rr_bpm)
            value = _ratio(slower_powers(spec, v.rr_bpm))
            v = v.passing(GATES["slower_motion"].check(not slower, value, 1.0))
    return v, move


def below_band_for_all(verdicts: Mapping[str, Verdict]) -> dict[str, Verdict]:
    """Every measure's verdict rejected ``below_band`` where one measure's was: breathing
    slower than the band is the subject's, whichever measure showed it. Each then
    carries that measure's failed check (the largest ratio where several failed)."""
    failed = [c for v in verdicts.values() for c in v.gates if c.gate == "below_band"]
    failed = [c for c in failed if not c.passed]
    if not failed:
        return dict(verdicts)
    worst = max(failed, key=lambda c: -1.0 if c.value is None else c.value)
    return {
        name: dataclasses.replace(
            v, gates=tuple(c for c in v.gates if c.gate != "below_band")
        ).passing(worst)
        for name, v in verdicts.items()
    }


def choose_measure(verdicts: Mapping[str, Verdict]) -> str:
    """The measure a window's rate comes from, decided inside the window from its data.

    The SQI (paper §III-D) judges each measure's own signals, so units and gains cancel;
    of the measures it accepts, the chest's displacement (``motion``) comes first, for
    breathing is a displacement, while intensity is a proxy for it through texture and
    shading that postural sway (edges moving sideways) and light changes drive as well;
    intensity serves where displacement is not accepted (a plain garment, whose breathing
    shows only in shading, or a rolled camera). No per-modality default is involved.
    Without an accepted measure, the one with the highest SQI is reported. In-band power
    over a white noise floor is no guide: slow drift earns as much of it as breathing.

    Examples
    --------
    >>> from rrmon.signal.sqi import SqiResult
    >>> q = lambda sqi: SqiResult(sqi, 0.2, 10.0, 0.5, 1.0, 0.25, sqi > 0.5, None)
    >>> v = lambda sqi: Verdict(q(sqi), sqi > 0.5, 15.0 if sqi > 0.5 else None, "", None)
    >>> choose_measure({"intensity": v(0.8), "motion": v(0.6)})
    'motion'
    >>> choose_measure({"intensity": v(0.8), "motion": v(0.3)})
    'intensity'
    """
    return max(
        verdicts,
        key=lambda m: (
            verdicts[m].accepted,
            verdicts[m].accepted and m == MOTION,
            verdicts[m].quality.sqi,
        ),
    )
