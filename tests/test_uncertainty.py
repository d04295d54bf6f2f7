"""The error model and the intervals it gives (issue 31): known answers.

A clean window gets a narrow interval and a noisy one a wide one; the stored model loads
and moves the way its features say; a rate backed by one window carries that window's
interval, a lonely window among rejected ones a wide session interval; a minute widens by
what it did not see; the report, each person and every live update carry their intervals.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rrmon.breathing.aggregate import (
    UNSEEN_BPM,
    WindowLog,
    aggregate_ci,
    decide_status,
    minute_rate,
    window_minute_rate,
)
from rrmon.breathing.method import WindowHistory
from rrmon.breathing.presence import Event
from rrmon.breathing.uncertainty import (
    FEATURES,
    QUANTILE,
    SIGNS,
    ErrorModel,
    combine,
    features,
    independent_windows,
    load_error_model,
)
from rrmon.breathing.window import WINDOW_FIELDS, WindowMethod, WindowResult, analyse_window
from rrmon.config import Modality, load_profile

# a window as the report writes it: the middle of what accepted windows show
BASE = {
    "rr_bpm": 15.0,
    "sqi": 0.5,
    "spectral_flatness": 0.5,
    "peak_prominence": 5.0,
    "autocorr": 0.5,
    "coverage": 0.8,
    "snr": 5.0,
    "camera_moving": False,
    "motion_explained": None,
    "harmonic_correction": None,
    "measure": "motion",
    "amplitude_ratio": None,
}


def _synthetic(noise: float, seed: int, rr: float = 15.0) -> WindowResult:
    """A 15 s window of 64 block signals breathing at ``rr`` with white noise, after two
    accepted windows at that rate."""
    method = WindowMethod.from_profile(load_profile(), Modality.RGB)
    t = np.arange(0, 25, 0.1)
    rng = np.random.default_rng(seed)
    x = np.sin(2 * np.pi * rr / 60 * t)[:, None] + noise * rng.standard_normal((t.size, 64))
    history = WindowHistory(rates=(rr, rr))
    return analyse_window(t, x, start=10.0, end=25.0, method=method, history=history)[0]


def _window(i: int, rr: float | None, ci: float | None, sqi: float = 0.6) -> WindowResult:
    """Window ``i`` of a run (15 s every 5 s), accepted where it has a rate."""
    w = WindowResult(i, 5.0 * i, 5.0 * i + 15, rr is not None, rr, sqi, 0.3, 5, 0.5, 1, "", "", 10)
    return dataclasses.replace(w, rr_ci_bpm=ci)


def test_the_stored_model_loads_with_known_features_and_signed_coefficients() -> None:
    model = load_error_model()
    assert model.quantile == QUANTILE == 0.9
    assert model.terms and "tune" in model.fitted
    for name, c in model.terms:
        assert name in SIGNS and SIGNS[name] * c >= 0, (name, c)
    assert 0 < model.min_bpm < model.max_bpm
    assert ErrorModel.from_dict(model.to_dict()) == model
    with pytest.raises(AssertionError, match="against its sign"):
        ErrorModel(0.0, (("sqi", 1.0),))  # a better SQI may not widen the interval


@pytest.mark.parametrize(
    ("field", "better", "worse"),
    [
        ("sqi", 0.9, 0.3),
        ("autocorr", 0.9, 0.1),
        ("spectral_flatness", 0.2, 0.7),
        ("peak_prominence", 20.0, 2.0),
        ("coverage", 1.0, 0.5),
        ("snr", 50.0, 1.2),
        ("camera_moving", False, True),
        ("motion_explained", 0.0, 0.6),
        ("harmonic_correction", None, "f/2"),
        ("amplitude_ratio", 1.0, 3.0),
    ],
)
def test_the_model_is_monotone_where_it_should_be(field, better, worse) -> None:
    model = load_error_model()
    for modality in Modality:
        good = model.window_half_width(BASE | {field: better}, str(modality), (15.0, 15.0))
        bad = model.window_half_width(BASE | {field: worse}, str(modality), (15.0, 15.0))
        assert good <= bad, (field, modality, good, bad)


def test_a_window_that_departs_from_the_ones_before_gets_no_narrower_interval() -> None:
    model = load_error_model()
    agreeing = model.window_half_width(BASE, "rgb", (15.0, 15.2))
    departing = model.window_half_width(BASE, "rgb", (10.0, 10.2))
    first = model.window_half_width(BASE, "rgb", ())
    assert agreeing <= departing and agreeing <= first
    assert set(features(BASE, "rgb")) == {f.name for f in FEATURES}


def test_a_clean_window_gets_a_narrow_interval_and_a_noisy_one_a_wide_one() -> None:
    clean = [_synthetic(0.2, seed) for seed in range(3)]
    noisy = [_synthetic(1.5, seed) for seed in range(3)]
    assert all(w.accepted and abs(w.rr_bpm - 15.0) < 1.0 for w in clean + noisy)
    assert all(w.rr_ci_bpm is not None for w in clean + noisy)
    assert max(w.rr_ci_bpm for w in clean) <= 1.0
    assert max(w.rr_ci_bpm for w in clean) < min(w.rr_ci_bpm for w in noisy)
    assert all(abs(w.rr_bpm - 15.0) <= w.rr_ci_bpm for w in clean)  # the truth inside


def test_the_interval_covers_the_truth_on_a_seeded_synthetic_set() -> None:
    """Rates 10-30 BPM in white noise of several levels: the 90 % interval holds the true
    rate in at least 85 % of the accepted windows (on white noise it is conservative: the
    model was fitted on the simulator's videos, whose errors are larger)."""
    rng = np.random.default_rng(31)
    hits = []
    for k in range(40):
        rr, noise = rng.uniform(10, 30), rng.uniform(0.3, 2.0)
        w = _synthetic(noise, 100 + k, rr)
        if w.rr_bpm is not None:
            hits.append(abs(w.rr_bpm - rr) <= w.rr_ci_bpm)
    assert len(hits) >= 30 and np.mean(hits) >= 0.85


def test_a_window_without_a_rate_has_no_interval() -> None:
    w = _synthetic(4.0, 0)
    assert not w.accepted and w.rr_bpm is None and w.rr_ci_bpm is None
    d = w.to_dict()
    assert d["rr_ci_bpm"] is None and list(d).index("rr_ci_bpm") == list(d).index("rr_bpm") + 1
    assert WINDOW_FIELDS.index("rr_ci_bpm") == WINDOW_FIELDS.index("rr_bpm") + 1


def test_one_window_carries_its_own_interval_and_many_narrow_it() -> None:
    assert combine(15.0, [15.0], [0.6], [1.3], [(0, 15)]) == pytest.approx(1.3)
    many = [_window(i, 15.0 + 0.1 * (i % 3), 1.0) for i in range(12)]
    ci = combine(15.1, [w.rr_bpm for w in many], [0.6] * 12, [1.0] * 12,
                 [(w.start_s, w.end_s) for w in many])  # fmt: skip
    assert ci == pytest.approx(1.0 / np.sqrt(independent_windows([(0, 70)], 15.0)))
    assert independent_windows([(0, 15), (5, 20)], 15.0) == pytest.approx(20 / 15)


def test_a_lonely_accepted_window_among_rejected_ones_gives_a_wide_session_interval() -> None:
    alone, steady, lonely = WindowLog(), WindowLog(), WindowLog()
    alone.add(_window(0, 15.0, 1.0))  # a run of one window
    for i in range(12):
        steady.add(_window(i, 15.0, 1.0))
        lonely.add(_window(i, 15.0 if i == 6 else None, 1.0 if i == 6 else None))
    assert alone.rr_bpm == steady.rr_bpm == lonely.rr_bpm == 15.0
    assert alone.rr_ci_bpm == pytest.approx(1.0)  # the window's own, not a session's
    assert steady.rr_ci_bpm < 0.5  # twelve agreeing windows over 70 s
    # 15 s of 70 s seen: the rest may breathe UNSEEN_BPM away
    assert lonely.rr_ci_bpm == pytest.approx(np.hypot(1.0, UNSEEN_BPM * 55 / 70))
    assert lonely.rr_ci_bpm > 4.0


def test_an_apnea_is_seen_time_not_unseen() -> None:
    wins = [_window(i, None if 4 <= i <= 8 else 15.0, None if 4 <= i <= 8 else 1.0)
            for i in range(12)]  # fmt: skip
    held = WindowLog()
    for w in wins:
        held.add(w)
    unseen = held.rr_ci_bpm
    apnea = Event(1, "apnea", 30.0, 50.0, 1.0, 0.9)
    assert aggregate_ci(wins, 15.0, [apnea]) < unseen


def test_windows_that_disagree_widen_the_session_interval_to_their_spread() -> None:
    log = WindowLog()
    for i in range(12):  # a normal phase at 15, then a deep one at 10
        log.add(_window(i, 15.0 if i < 7 else 10.0, 0.5))
    assert log.rr_bpm == 15.0
    assert log.rr_bpm - log.rr_ci_bpm <= 10.0  # the deep phase's rate is inside


def test_one_lonely_accepted_window_among_rejected_ones_is_uncertain_not_ok() -> None:
    """Issue 31's known answer: a session's rate is as good as its loneliest window."""
    lonely, clean = WindowLog(), WindowLog()
    for i in range(12):
        lonely.add(_window(i, 15.0 if i == 6 else None, 1.0 if i == 6 else None))
        clean.add(_window(i, 15.0 + 0.1 * (i % 3), 0.8))
    for log, status in ((lonely, "uncertain"), (clean, "ok")):
        got = decide_status(log.windows, log.rr_bpm, subject_found=True,
                            rr_ci=log.rr_ci_bpm, tolerance_bpm=2.0)  # fmt: skip
        assert got == status, (log.rr_bpm, log.rr_ci_bpm)
    assert lonely.rr_bpm == 15.0  # the rate is kept, with its interval
    assert decide_status(clean.windows, 15.0, subject_found=True, rr_ci=None,
                         tolerance_bpm=2.0) == "uncertain"  # fmt: skip
    # without a tolerance, the paper's rule: every rate is ok
    assert decide_status(lonely.windows, 15.0, subject_found=True, rr_ci=5.0) == "ok"


def test_the_tolerance_is_2_bpm_by_default_3_in_the_dtc_profile_and_checked() -> None:
    from rrmon.errors import ConfigError

    assert load_profile().rate.ok_tolerance_bpm == 2.0
    assert load_profile("spot").rate.ok_tolerance_bpm == 2.0
    assert load_profile("dtc").rate.ok_tolerance_bpm == 3.0
    assert load_profile(overrides={"rate": {"ok_tolerance_bpm": 1.5}}).rate.ok_tolerance_bpm == 1.5
    with pytest.raises(ConfigError, match="ok_tolerance_bpm"):
        load_profile(overrides={"rate": {"ok_tolerance_bpm": 0.0}})


def test_the_minute_interval_widens_by_what_it_did_not_see() -> None:
    spans = [(15.0 * i, 15.0 * i + 15, 12.0, 1.0) for i in range(4)]
    full = minute_rate(spans, [], 60.0)
    half = minute_rate(spans[2:], [], 60.0)
    assert full.rr_bpm == half.rr_bpm == 12.0
    assert full.rr_ci_bpm == pytest.approx(0.5)  # four independent windows
    assert half.rr_ci_bpm >= 3.0  # half a minute unseen may breathe 6 BPM away
    assert minute_rate([s[:3] for s in spans], [], 60.0).rr_ci_bpm is None  # no intervals
    assert full.to_dict()["rr_ci_bpm"] == 0.5
    wins = [_window(i, 12.0, 1.0) for i in range(10)]
    assert window_minute_rate(wins, [], wins[-1].end_s).rr_ci_bpm is not None


def test_every_live_update_and_the_report_carry_their_intervals() -> None:
    from test_live import Collect
    from test_live_data import ROI, breathing_frames

    from rrmon.commands.inputs import parse_roi
    from rrmon.frames import ArrayFrame
    from rrmon.session.analysis import build_engine
    from rrmon.session.live import Monitor

    profile = load_profile("generic")
    sink = Collect()
    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, parse_roi(ROI)), Modality.RGB, "test", [sink]
    )
    for t, img in breathing_frames(31.0):
        monitor.push(Modality.RGB, ArrayFrame(t, img))
    monitor.finish()
    windows = [r for r in sink.records if r["kind"] == "window"]
    assert windows and all(r["rr_bpm"] is not None for r in windows)
    for r in windows:
        assert r["rr_ci_bpm"] > 0 and r["rolling_rr_ci_bpm"] > 0
        assert "rr_60s_ci_bpm" in r and r["rr_60s"]["rr_ci_bpm"] == r["rr_60s_ci_bpm"]
    report = monitor.report("camera:fake", "end_of_input")
    assert report["rr_ci_bpm"] > 0 and "rr_60s_ci_bpm" in report
    assert report["live"]["rolling_rr_ci_bpm"] == windows[-1]["rolling_rr_ci_bpm"]


def test_each_person_carries_their_intervals() -> None:
    from test_people import RATES, Timeline, drive

    from rrmon.outputs.report import build_report

    pose = Timeline(lambda t: [(20 + 100 * i, 60, 30, 0.9) for i in RATES])
    engine, log = drive(pose, 45.0)
    report = build_report(engine, log, input_name="x", modality_reason="test")
    assert report["people"]
    for p in report["people"]:
        assert p["rr_bpm"] is not None and p["rr_ci_bpm"] > 0
        assert "rr_60s_ci_bpm" in p
        assert all((w["rr_bpm"] is None) == (w["rr_ci_bpm"] is None) for w in p["windows"])


def test_the_examples_run() -> None:
    import doctest

    from rrmon.breathing import uncertainty

    result = doctest.testmod(uncertainty, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
