"""How far off a rate may be: the error model and the intervals it gives (issue 31).

A window's gates say yes or no; the error model says how sure. From what a window already
measures (the SQI's parts, paper §III-D, Eq. (3); the signal-to-noise ratio; the camera's
motion; the harmonic correction; the agreement with the windows before; the modality) it
predicts the 90 % quantile of the window's absolute rate error, ``rr_ci_bpm``: the
half-width of an interval ``rr_bpm ± rr_ci_bpm`` meant to hold the true rate nine times
in ten. The model is a linear quantile regression of the log half-width on a few
transformed features (``FEATURES``), each coefficient signed by what its feature should
do (a higher SQI never widens the interval), fitted offline by ``benchmarks/intervals.py``
on the simulator's tune split and checked on its held-out split; the coefficients live in
``rrmon/profiles/rr_error_model.json`` (``load_error_model``), and evaluating them is a
dot product.

A session's rate (the SQI-weighted median, paper §III-E) and the last minute's carry an
interval combined from their windows' (``combine``): the windows' own half-widths,
shrunk only by the number of independent (non-overlapping) windows behind the rate,
never below the spread of the windows' rates around it; and widened by what the time
that no accepted window covers could hold (``session_ci``, ``minute_ci``). A rate backed
by one window carries that window's interval, and more where the run was longer.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

QUANTILE = 0.9  # the intervals' nominal coverage: rr_ci_bpm is a 90 % half-width
MODEL_FILE = "rr_error_model.json"  # in rrmon.profiles
FEATURE_LIMITS = {"snr": (0.5, 1000.0), "peak_prominence": (1.0, 1000.0), "rr_bpm": (1.0, 120.0)}


@dataclass(frozen=True, slots=True)
class Feature:
    """One input of the error model: its name, what it reads, and its direction.

    ``sign`` is +1 where a larger value may only widen the interval, -1 where it may only
    narrow it, 0 where the fit decides (``benchmarks/intervals.py`` bounds each
    coefficient so).
    """

    name: str
    sign: int
    doc: str


FEATURES: tuple[Feature, ...] = (
    Feature("sqi", -1, "the window's SQI (paper Eq. (3))"),
    Feature("autocorr", -1, "the SQI's autocorrelation part"),
    Feature("flatness", +1, "the SQI's spectral flatness (white noise: 1)"),
    Feature("log_prominence", -1, "log of the SQI's peak prominence"),
    Feature("coverage", -1, "share of the chest's blocks that agree on the rhythm"),
    Feature("log_snr", -1, "log of the in-band power over the noise floor"),
    Feature("moving", +1, "1 where the camera moved (its motion was compensated)"),
    Feature("explained", +1, "share of the chest's in-band power the camera's motion explained"),
    Feature("corrected", +1, "1 where a harmonic correction changed the rate"),
    Feature("intensity", 0, "1 where the rate comes from intensity, not displacement"),
    Feature("log_rate", 0, "log of the rate over 15 BPM"),
    Feature("departure", +1, "relative departure from the preceding accepted windows' rate"),
    Feature("first", +1, "1 where no accepted window preceded (nothing to agree with)"),
    Feature("depth_change", +1, "|log| of the excursion against the subject's own baseline"),
    Feature("nir", 0, "1 in NIR"),
    Feature("thermal", 0, "1 in thermal"),
    Feature("lowlight", 0, "1 in low light"),
)
FEATURE_NAMES = tuple(f.name for f in FEATURES)
SIGNS = {f.name: f.sign for f in FEATURES}


def _clip(v: Any, name: str, default: float) -> float:
    if v is None or not math.isfinite(float(v)):
        return default
    lo, hi = FEATURE_LIMITS[name]
    return min(max(float(v), lo), hi)


def features(window: Any, modality: str, previous: Sequence[float] = ()) -> dict[str, float]:
    """Every feature of ``FEATURES`` for one accepted window.

    ``window`` holds the window's fields by their report names: a ``WindowResult``, or
    its ``to_dict`` (``rr_bpm``, ``sqi``, ``autocorr``, ``spectral_flatness``,
    ``peak_prominence``, ``coverage``, ``snr``, ``camera_moving``, ``motion_explained``,
    ``harmonic_correction``, ``measure``, ``amplitude_ratio``); ``modality`` its camera;
    ``previous`` the rates of the accepted windows before it that the cross-window check
    compares with (``WindowHistory.rates``), oldest first. Missing values take the
    value that says least (no motion, a signal-to-noise ratio of 1).

    Examples
    --------
    >>> f = features({"rr_bpm": 15.0, "sqi": 0.8, "snr": 10.0}, "rgb", previous=(14.0, 16.0))
    >>> f["sqi"], round(f["log_snr"], 3), f["departure"], f["first"], f["nir"]
    (0.8, 2.303, 0.0, 0.0, 0.0)
    """
    get = window.get if isinstance(window, Mapping) else lambda k, d=None: getattr(window, k, d)
    rr = _clip(get("rr_bpm"), "rr_bpm", 15.0)
    ref = float(np.median(previous)) if len(previous) else None
    ratio = get("amplitude_ratio")
    depth = abs(math.log(ratio)) if ratio is not None and ratio > 0 else 0.0
    return {
        "sqi": float(get("sqi") or 0.0),
        "autocorr": float(get("autocorr") or 0.0),
        "flatness": float(get("spectral_flatness", 1.0)),
        "log_prominence": math.log(_clip(get("peak_prominence"), "peak_prominence", 1.0)),
        "coverage": float(get("coverage") or 0.0),
        "log_snr": math.log(_clip(get("snr"), "snr", 1.0)),
        "moving": float(bool(get("camera_moving"))),
        "explained": float(get("motion_explained") or 0.0),
        "corrected": float(bool(get("harmonic_correction"))),
        "intensity": float(get("measure") == "intensity"),
        "log_rate": math.log(rr / 15.0),
        "departure": 0.0 if ref is None or ref <= 0 else min(abs(rr / ref - 1.0), 2.0),
        "first": float(ref is None),
        "depth_change": min(depth, 3.0),
        "nir": float(modality == "nir"),
        "thermal": float(modality == "thermal"),
        "lowlight": float(modality == "lowlight"),
    }


@dataclass(frozen=True, slots=True)
class ErrorModel:
    """The fitted error model: ``rr_ci_bpm = exp(intercept + Σ coef·feature) - offset_bpm``,
    within ``[min_bpm, max_bpm]`` (a linear quantile regression of
    ``log(|error| + offset_bpm)`` at ``quantile``; quantiles commute with the logarithm).

    ``terms`` are (feature name, coefficient) pairs of ``FEATURES``; ``fitted`` says what
    it was fitted on (``benchmarks/intervals.py``).
    """

    intercept: float
    terms: tuple[tuple[str, float], ...]
    offset_bpm: float = 0.1
    min_bpm: float = 0.25
    max_bpm: float = 15.0
    quantile: float = QUANTILE
    fitted: str = ""

    def __post_init__(self) -> None:
        for name, c in self.terms:
            assert name in SIGNS, f"the error model names an unknown feature {name!r}"
            assert SIGNS[name] * c >= 0, f"{name}: coefficient {c} against its sign"

    def half_width(self, x: Mapping[str, float]) -> float:
        """The 90 % half-width (BPM) for the features ``x`` (``features``)."""
        z = self.intercept + sum(c * x[name] for name, c in self.terms)
        return float(min(max(math.exp(min(z, 10.0)) - self.offset_bpm, self.min_bpm), self.max_bpm))

    def window_half_width(
        self, window: Any, modality: str, previous: Sequence[float] = ()
    ) -> float | None:
        """``rr_ci_bpm`` of a window (a ``WindowResult`` or its ``to_dict``; None without
        a rate): ``half_width`` of its ``features``."""
        rr = window.get("rr_bpm") if isinstance(window, Mapping) else window.rr_bpm
        if rr is None:
            return None
        return self.half_width(features(window, modality, previous))

    def to_dict(self) -> dict[str, Any]:
        """The coefficients' file (``MODEL_FILE``)."""
        return {
            "quantile": self.quantile,
            "form": "rr_ci_bpm = clip(exp(intercept + sum(coef * feature)) - offset_bpm, "
            "min_bpm, max_bpm)",
            "intercept": self.intercept,
            "coefficients": dict(self.terms),
            "offset_bpm": self.offset_bpm,
            "min_bpm": self.min_bpm,
            "max_bpm": self.max_bpm,
            "features": {f.name: f.doc for f in FEATURES if f.name in dict(self.terms)},
            "fitted": self.fitted,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ErrorModel:
        """The model of a coefficients' file (``to_dict``)."""
        return cls(
            intercept=float(d["intercept"]),
            terms=tuple((str(k), float(v)) for k, v in d["coefficients"].items()),
            offset_bpm=float(d["offset_bpm"]),
            min_bpm=float(d["min_bpm"]),
            max_bpm=float(d["max_bpm"]),
            quantile=float(d["quantile"]),
            fitted=str(d.get("fitted", "")),
        )


@cache
def load_error_model() -> ErrorModel:
    """The stored model (``rrmon/profiles/rr_error_model.json``), read once."""
    text = resources.files("rrmon.profiles").joinpath(MODEL_FILE).read_text()
    return ErrorModel.from_dict(json.loads(text))


def _weighted_quantile(v: np.ndarray, w: np.ndarray, q: float) -> float:
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cum = np.cumsum(w)
    return float(v[int(np.searchsorted(cum, q * cum[-1] - 1e-12 * cum[-1]))])


def covered(spans: Sequence[tuple[float, float]]) -> float:
    """The seconds the (start, end) ``spans`` cover together (overlaps counted once)."""
    total, end = 0.0, -math.inf
    for a, b in sorted(spans):
        total += max(0.0, b - max(a, end))
        end = max(end, b)
    return total


def independent_windows(spans: Sequence[tuple[float, float]], window_s: float) -> float:
    """How many non-overlapping windows the ``spans`` (start, end) amount to: the time
    they cover over a window's length, at least 1. Overlapping windows (a 15 s window
    every 5 s) share their samples and their errors.

    Examples
    --------
    >>> independent_windows([(0, 15), (5, 20), (10, 25)], 15.0)  # 25 s of samples
    1.6666666666666667
    >>> independent_windows([(0, 15)], 15.0)
    1.0
    """
    return max(1.0, covered(spans) / window_s)


def combine(
    rate: float | None,
    rates: Sequence[float],
    weights: Sequence[float],
    half_widths: Sequence[float | None],
    spans: Sequence[tuple[float, float]],
    window_s: float | None = None,
) -> float | None:
    """The 90 % half-width of ``rate``, a combination of windows (beyond the paper).

    ``rates``, ``weights`` (the SQI, or each window's share of a minute),
    ``half_widths`` (``rr_ci_bpm``) and ``spans`` (start, end) are the accepted windows
    behind ``rate``; ``window_s`` a window's length (None: the spans' median). The
    windows' typical interval (their weighted median half-width) shrinks with the square
    root of the number of independent windows (``independent_windows``): the errors of
    overlapping windows are one error. The result is never narrower than the windows' own
    spread around the rate (the weighted 90 % quantile of their departures from it),
    which holds a phase change or a stray window that the median outvoted. One window:
    its own interval. None without a rate or without an interval among the windows.

    Examples
    --------
    >>> combine(15.0, [15.0], [0.8], [1.2], [(0, 15)])
    1.2
    >>> round(combine(15.0, [15.0] * 10, [0.8] * 10, [1.2] * 10,
    ...               [(5 * i, 5 * i + 15) for i in range(10)]), 2)  # 60 s: four windows
    0.6
    >>> combine(15.0, [15.0, 15.2, 10.0], [0.8] * 3, [0.5] * 3, [(0, 15), (5, 20), (10, 25)])
    5.0
    """
    keep = [
        (r, w, h, s)
        for r, w, h, s in zip(rates, weights, half_widths, spans, strict=True)
        if h is not None and w > 0 and math.isfinite(r)
    ]
    if rate is None or not keep:
        return None
    r = np.array([k[0] for k in keep])
    w = np.array([k[1] for k in keep])
    h = np.array([k[2] for k in keep], dtype=np.float64)
    if window_s is None:
        window_s = float(np.median([b - a for _, _, _, (a, b) in keep]))
    n = independent_windows([k[3] for k in keep], window_s)
    typical = _weighted_quantile(h, w, 0.5) / math.sqrt(n)
    spread = _weighted_quantile(np.abs(r - rate), w, QUANTILE)
    return float(max(typical, spread))


def session_ci(
    rate: float | None,
    rates: Sequence[float],
    weights: Sequence[float],
    half_widths: Sequence[float | None],
    spans: Sequence[tuple[float, float]],
    *,
    seen_fraction: float,
    unseen_bpm: float,
) -> float | None:
    """The 90 % half-width of a run's rate (``rrmon.breathing.aggregate.aggregate_ci``).

    The accepted windows' ``combine``d interval, and what the rest of the run could hold:
    ``seen_fraction`` is the share of the run's time its accepted windows (and apneas)
    cover; the rest may breathe up to ``unseen_bpm`` away, in proportion to its share.
    The two add in quadrature. A run of one accepted window carries that window's
    interval; one accepted window among rejected ones, a wide one.

    Examples
    --------
    >>> session_ci(15.0, [15.0], [0.6], [1.0], [(0, 15)], seen_fraction=1.0, unseen_bpm=6.0)
    1.0
    >>> round(session_ci(15.0, [15.0], [0.6], [1.0], [(0, 15)], seen_fraction=0.25,
    ...                  unseen_bpm=6.0), 2)  # 15 s of 60 s
    4.61
    """
    part = combine(rate, rates, weights, half_widths, spans)
    if part is None:
        return None
    return float(math.hypot(part, max(0.0, 1.0 - seen_fraction) * unseen_bpm))


def minute_ci(
    rates: Sequence[float],
    weights: Sequence[float],
    half_widths: Sequence[float | None],
    spans: Sequence[tuple[float, float]],
    *,
    measured_fraction: float,
    unseen_bpm: float,
    window_s: float | None = None,
) -> float | None:
    """The 90 % half-width of a minute's rate (``rrmon.breathing.aggregate.minute_rate``).

    ``weights`` are each window's share of the minute (its instants, each shared with the
    windows covering it too, apneas excluded), ``spans`` the windows clipped to the
    minute, ``measured_fraction`` the share of the minute with a rate or an apnea. The
    windows' part is their ``combine``d interval, in proportion to the measured time they
    give (an apnea's seconds count zero breaths, exactly); the unmeasured part may
    breathe up to ``unseen_bpm`` away, in proportion to its share. The two add in
    quadrature. None where a window has no interval.

    Examples
    --------
    >>> minute_ci([12.0] * 4, [0.25] * 4, [1.0] * 4, [(0, 15), (15, 30), (30, 45), (45, 60)],
    ...           measured_fraction=1.0, unseen_bpm=6.0)
    0.5
    >>> round(minute_ci([12.0] * 2, [0.25] * 2, [1.0] * 2, [(30, 45), (45, 60)],
    ...                 measured_fraction=0.5, unseen_bpm=6.0), 2)  # half the minute unseen
    3.08
    """
    if any(h is None for h in half_widths):
        return None
    part = 0.0
    total = float(sum(weights))
    if total > 0:
        mean = float(np.dot(rates, weights)) / total
        h = combine(mean, rates, weights, half_widths, spans, window_s)
        part = (h or 0.0) * min(1.0, total / max(measured_fraction, 1e-9))
    unseen = max(0.0, 1.0 - measured_fraction) * unseen_bpm
    return float(math.hypot(part, unseen))
