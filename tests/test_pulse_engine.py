"""Heart rate in the engine (issue 32, the wiring): the skin of the fixed ROI or the face
measured per frame on a crop, pulse windows every hop, thermal not measurable, a skin
region too small refused, the switch that turns it off, the report's fields."""

from __future__ import annotations

import numpy as np
import pytest

from rrmon.breathing.aggregate import WindowLog
from rrmon.config import Modality, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame, YuvFrame
from rrmon.outputs.report import build_report
from rrmon.pulse.skin import measure_skin
from rrmon.pulse.stream import SkinBuffer, measure_skin_crop, skin_crop_box

FPS = 30.0
SKIN = np.array([190.0, 130.0, 110.0])
PBV = np.array([0.33, 0.77, 0.53]) / 0.77  # the blood-volume signature, green = 1


def skin_frames(
    hr_bpm: float | None = 72.0,
    seconds: float = 22.0,  # windows 5 s or more apart corroborate each other
    shape: tuple[int, int] = (120, 160),
    patch: tuple[int, int, int, int] = (40, 30, 120, 90),
    seed: int = 0,
    gray: bool = False,
):
    """Frames of a textured skin patch on a dark scene, its colour pulsing at ``hr_bpm``
    (0.4 % of green peak to peak) and breathing-free; ``patch`` is x0, y0, x1, y1."""
    rng = np.random.default_rng(seed)
    h, w = shape
    x0, y0, x1, y1 = patch
    texture = rng.normal(0.0, 4.0, (y1 - y0, x1 - x0, 1))
    for i in range(int(seconds * FPS)):
        t = i / FPS
        img = np.full((h, w, 3), 25.0)
        pulse = 0.0 if hr_bpm is None else 0.002 * np.sin(2 * np.pi * hr_bpm / 60.0 * t)
        colour = SKIN * (1.0 - pulse * PBV)
        img[y0:y1, x0:x1] = colour + texture + rng.normal(0.0, 1.0, (y1 - y0, x1 - x0, 3))
        img = np.clip(img, 0, 255)
        if gray:
            img = img.mean(axis=2)
        yield ArrayFrame(t, img.astype(np.float32))


def analyse(frames, modality=Modality.RGB, roi=(40, 30, 120, 90), **pulse) -> tuple:
    profile = load_profile("generic", overrides={"pulse": pulse} if pulse else None)
    engine = Engine(profile, modality, fixed_roi=roi)
    log = run(frames, engine)
    report = build_report(engine, log, input_name="test", modality_reason="test")
    return engine, log, report


def test_a_fixed_roi_on_pulsing_skin_gives_its_rate() -> None:
    engine, log, report = analyse(skin_frames(72.0))
    windows = log.pulse_windows(None)
    assert windows, "the engine judged no heart-rate window"
    # one 10 s window a second from the first kept frame
    assert windows[1].end_s - windows[0].end_s == pytest.approx(1.0)
    assert windows[0].end_s - windows[0].start_s == pytest.approx(10.0)
    assert report["hr_status"] == "ok"
    assert abs(report["hr_bpm"] - 72.0) <= 1.0
    assert abs(report["hr_10s_bpm"] - 72.0) <= 1.0
    assert report["hr_flags"] == []
    first = report["hr_windows"][0]
    assert set(first) == {
        "start_s", "end_s", "status", "hr_bpm", "sqi", "snr_db", "method", "reason"
    }  # fmt: skip
    assert "pulse_s" in report["timing"]


def test_skin_without_a_pulse_gives_no_rate() -> None:
    _, _, report = analyse(skin_frames(None))
    assert report["hr_bpm"] is None
    assert report["hr_status"] == "unknown" and report["hr_reason"] is not None


def test_thermal_is_not_measurable_and_reads_no_skin() -> None:
    engine, log, report = analyse(skin_frames(72.0, gray=True), modality=Modality.THERMAL)
    assert report["hr_bpm"] is None
    assert report["hr_status"] == "not_measurable" and report["hr_reason"] == "thermal"
    assert all(w["reason"] == "thermal" for w in report["hr_windows"])
    assert engine._skin == {}  # no skin was measured at all


def test_a_skin_region_too_small_gives_skin_too_small() -> None:
    # 10 × 10 = 100 skin pixels, under MIN_SKIN_PX (150)
    roi = (60, 40, 70, 50)
    _, _, report = analyse(skin_frames(72.0, patch=(60, 40, 70, 50)), roi=roi)
    assert report["hr_bpm"] is None
    assert report["hr_reason"] == "skin_too_small"


def test_heart_rate_switched_off_leaves_the_report_as_breathing_only() -> None:
    engine, log, report = analyse(skin_frames(72.0, seconds=12.0), enabled=False)
    assert engine.pulse is None and log.pulse == {}
    assert not any(k.startswith("hr_") for k in report)
    assert "pulse_s" not in report["timing"]


def test_heart_rate_leaves_the_breathing_windows_as_they_were() -> None:
    _, with_hr, _ = analyse(skin_frames(72.0, seconds=22.0))
    _, without, _ = analyse(skin_frames(72.0, seconds=22.0), enabled=False)
    assert [w.to_dict() for w in with_hr.windows] == [w.to_dict() for w in without.windows]


def test_the_pulse_window_hop_and_length_come_from_the_profile() -> None:
    _, log, _ = analyse(skin_frames(72.0, seconds=14.0), window_s=8.0, hop_s=2.0)
    ws = log.pulse_windows(None)
    assert [round(w.end_s - w.start_s, 6) for w in ws] == [8.0] * len(ws)
    assert np.allclose(np.diff([w.end_s for w in ws]), 2.0)


def test_a_breathing_harmonic_and_the_vibration_reach_the_pulse_window(monkeypatch) -> None:
    seen: list[dict] = []
    import rrmon.engine as eng

    real = eng.analyse_pulse

    def spy(track, start, end, **kw):
        seen.append(kw)
        return real(track, start, end, **kw)

    monkeypatch.setattr(eng, "analyse_pulse", spy)
    analyse(skin_frames(72.0, seconds=12.0), vibration_hz=[2.5])
    assert seen and all(2.5 in kw["vibration_hz"] for kw in seen)
    assert {"rr_bpm", "camera_moving", "modality", "settings"} <= set(seen[0])


# ------------------------------------------------------------------ the crop


def test_measuring_on_a_crop_gives_the_numbers_of_the_whole_frame() -> None:
    rng = np.random.default_rng(3)
    frames = list(skin_frames(72.0, seconds=1.0))
    kp = np.zeros((17, 3))
    kp[0] = (80, 55, 0.9)  # nose
    kp[1], kp[2] = (72, 48, 0.9), (88, 48, 0.9)  # eyes
    whole, crop = None, None
    for i, f in enumerate(frames):
        img = f.rgb()
        given = kp + np.r_[rng.normal(0, 0.3, 2), 0.0] if i % 10 == 0 else None
        a, whole = measure_skin(img, keypoints=given, state=whole)
        b, crop = measure_skin_crop(f.crop, f.shape, keypoints=given, state=crop)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.allclose(a.colour, b.colour) and np.allclose(a.centre, b.centre)
            assert a.pixels == b.pixels and np.allclose(a.shift, b.shift)
            assert whole.box == crop.box and whole.key == crop.key


def test_the_crop_is_the_face_and_its_motion_margin_only() -> None:
    kp = np.zeros((17, 3))
    kp[0], kp[1], kp[2] = (500, 300, 0.9), (480, 280, 0.9), (520, 280, 0.9)
    x0, y0, x1, y1 = skin_crop_box((1080, 1920), keypoints=kp)
    assert (x1 - x0) * (y1 - y0) < 0.01 * 1080 * 1920
    assert skin_crop_box((1080, 1920), keypoints=np.zeros((17, 3))) is None


@pytest.mark.parametrize("full_range", [False, True])
def test_a_yuv_crop_is_the_same_pixels_as_the_whole_conversion(full_range) -> None:
    rng = np.random.default_rng(1)
    for h, w in ((40, 60), (41, 63)):
        ch, cw = (h + 1) // 2, (w + 1) // 2
        f = YuvFrame(
            0.0,
            rng.integers(0, 256, (h, w), np.uint8),
            rng.integers(0, 256, (ch, cw), np.uint8),
            rng.integers(0, 256, (ch, cw), np.uint8),
            full_range,
        )
        whole = f.rgb()
        for box in ((3, 5, 20, 33), (0, 0, w, h), (-4, 7, w + 3, h - 1), (1, 1, 2, 2)):
            x0, y0, x1, y1 = max(0, box[0]), max(0, box[1]), min(w, box[2]), min(h, box[3])
            assert np.array_equal(f.crop(box), whole[y0:y1, x0:x1])
        gray = f.crop((2, 3, 30, 20), gray=True)
        assert gray.shape == (17, 28) and gray.dtype == np.uint8


def test_the_skin_buffer_is_bounded_by_what_the_next_window_needs() -> None:
    buf = SkinBuffer()
    for i in range(100):
        buf.add(i / 10, None)
    buf.trim(5.0)
    assert buf.t[0] == pytest.approx(5.0) and len(buf.t) == len(buf.samples) == len(buf.size)
    assert buf.track().t.size == len(buf.t)


def test_an_empty_log_has_no_pulse_windows() -> None:
    assert WindowLog().pulse_windows(None) == []


def test_an_input_shorter_than_one_window_says_so() -> None:
    _, log, report = analyse(skin_frames(72.0, seconds=6.0))
    assert log.pulse_windows(None) == [] and report["hr_windows"] == []
    assert report["hr_bpm"] is None and report["hr_reason"] == "too_few_samples"


def test_nir_is_read_as_one_channel() -> None:
    engine, log, _ = analyse(skin_frames(72.0, seconds=12.0, gray=True), modality=Modality.NIR)
    (buf,) = engine._skin.values()
    assert buf.channels == 1
    read = [w for w in log.pulse_windows(None) if w.method]
    assert read and all(w.method == "gray" for w in read)
