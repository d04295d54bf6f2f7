"""The simulator's pulse (rrmon.simulate.pulse): opt-in, on the skin only, with its truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_simulate_randomize import _Capture

import rrmon.simulate.scenario as scenario_mod
from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate.pulse import (
    HR_RANGE,
    channel_gain,
    draw_pulse,
    mean_beat_rate,
    mean_rate,
    pulses_for,
)
from rrmon.simulate.scenario import Scenario, simulate

SMALL = dict(resolution=(640, 360), fps=10.0, duration_s=3.0, breathing="steady:15", seed=5)


@pytest.fixture
def render(monkeypatch, tmp_path):
    monkeypatch.setattr(scenario_mod, "H264Writer", _Capture)

    def go(**fields: object) -> tuple[list[np.ndarray], dict]:
        doc = simulate(Scenario(**{**SMALL, **fields}), tmp_path / "v.mp4")
        return list(_Capture.frames), doc

    return go


def test_no_pulse_by_default_and_no_trace_of_it(render) -> None:
    assert Scenario().heart_rate is None
    frames, doc = render()
    assert "pulse" not in doc and "heart_rate" not in doc["scenario"]
    assert all("pulse" not in p for p in doc["people"])
    again, _ = render(heart_rate=None)
    assert all(np.array_equal(a, b) for a, b in zip(frames, again, strict=True))


def test_the_pulse_changes_the_skin_only(render) -> None:
    still, _ = render()
    pulsed, doc = render(heart_rate=72.0)
    x0, y0, x1, y1 = doc["geometry"]["box"]
    h = SMALL["resolution"][1]
    for a, b in zip(still, pulsed, strict=True):
        ya, yb = a[:h].astype(int), b[:h].astype(int)
        outside = np.ones(ya.shape, bool)
        outside[max(0, y0 - 8) : y1 + 8, max(0, x0 - 8) : x1 + 8] = False
        assert np.array_equal(ya[outside], yb[outside])  # the scene does not pulse
    changed = np.mean([np.mean(a[:h] != b[:h]) for a, b in zip(still, pulsed, strict=True)])
    assert 0.0 < changed < 0.01  # a face's worth of pixels, by a level at most
    assert (
        max(int(np.abs(a.astype(int) - b).max()) for a, b in zip(still, pulsed, strict=True)) <= 2
    )


def test_the_skin_darkens_with_the_beats_in_green(render) -> None:
    still, _ = render(duration_s=6.0, fps=15.0)
    pulsed, doc = render(duration_s=6.0, fps=15.0, heart_rate=72.0)
    kp = np.array(doc["geometry"]["keypoints"])
    cx, cy = kp[[0, 1, 2]].mean(axis=0).astype(int)
    box = (slice(cy - 6, cy + 10), slice(cx - 8, cx + 8))

    def green(frames: list[np.ndarray]) -> np.ndarray:
        return np.array(
            [cv2.cvtColor(f, cv2.COLOR_YUV2RGB_I420)[box][..., 1].mean() for f in frames]
        )

    diff = green(pulsed) - green(still)
    beats = np.asarray(doc["pulse"]["beats_s"])
    q = draw_pulse(6.0, np.random.default_rng([SMALL["seed"], 151]), 72.0)
    assert np.allclose(q.beats, beats, atol=1e-3)
    wave = q.at(np.arange(len(diff)) / 15.0)
    assert np.corrcoef(diff, wave)[0, 1] < -0.6  # more blood, less green light


def test_the_truth_in_the_sidecar(render) -> None:
    _, doc = render(duration_s=8.0, heart_rate=72.0)
    p = doc["pulse"]
    assert p is doc["people"][0]["pulse"] or p == doc["people"][0]["pulse"]
    assert abs(p["mean_hr_bpm"] - 72.0) < 4.0
    assert len(p["hr_bpm"]) == 8 and all(60 < r < 85 for r in p["hr_bpm"])
    assert 0.15 <= p["green_ptp_pct"] <= 0.45
    assert abs(mean_rate(p, 0.0, 8.0) - 72.0) < 4.0
    # one heart: the chest's cardiac motion beats at the pulse's rate
    assert doc["people"][0]["motion"]["heart_bpm"] == pytest.approx(p["mean_hr_bpm"], abs=0.01)


def test_drawn_rates_cover_the_range_and_differ_per_person() -> None:
    rates = [pulses_for("drawn", 30.0, s, 2) for s in range(40)]
    first = [p[0].mean_bpm for p in rates]
    assert min(first) < 60 and max(first) > 130
    assert all(HR_RANGE[0] * 0.9 <= r <= HR_RANGE[1] * 1.1 for r in first)
    assert all(p[0].mean_bpm != p[1].mean_bpm for p in rates)
    assert pulses_for(None, 30.0, 0, 2) is None


def test_beats_vary_and_trend() -> None:
    q = draw_pulse(120.0, np.random.default_rng(1), 80.0)
    intervals = np.diff(q.beats)
    assert 0.01 < intervals.std() / intervals.mean() < 0.08
    assert abs(mean_beat_rate(q.beats, 0.0, 120.0) - 80.0) < 6.0


def test_thermal_shows_no_pulse(render) -> None:
    fields = dict(modality=Modality.THERMAL, resolution=None, fps=None)
    still, _ = render(**fields)
    pulsed, doc = render(**fields, heart_rate=72.0)
    assert "pulse" in doc and channel_gain(Modality.THERMAL, 0.003) is None
    # the truth is there, the face carries no pulse (the chest's cardiac motion does)
    kp = np.array(doc["geometry"]["keypoints"])
    cx, cy = kp[[0, 1, 2]].mean(axis=0).astype(int)
    face = (slice(cy - 5, cy + 5), slice(cx - 5, cx + 5))
    assert all(np.array_equal(a[face], b[face]) for a, b in zip(still, pulsed, strict=True))


@pytest.mark.parametrize("bad", [10.0, 400.0, "fast", "nan"])
def test_bad_heart_rates_are_usage_errors(tmp_path, bad) -> None:
    with pytest.raises(UsageError, match="heart-rate"):
        simulate(Scenario(**{**SMALL, "heart_rate": bad}), tmp_path / "v.mp4")
