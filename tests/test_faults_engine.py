"""Usable but hard input, straight through the engine (issue 8): no crash, a clear answer.

Frames are ``ArrayFrame``s of the breathing scene of ``test_live_data`` (every chest
block moves with a 15 BPM breath) and pose is a scripted fake, so each case runs in well
under a second and states exactly what the engine was given.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_live_data import SHAPE, breathing_frames

from rrmon.breathing.aggregate import RATED, WindowLog
from rrmon.config import Modality, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame
from rrmon.outputs.report import build_report
from rrmon.pose import KEYPOINTS, Person
from rrmon.signal.blocks import block_grid

PROFILE = load_profile("generic")
H, W = SHAPE  # 96 × 128
FIXED_ROI = (26, 19, 102, 77)  # the middle of the breathing ramp


def person(
    x0: float = 30, x1: float = 98, y_shoulder: float = 20, y_hip: float = 90, score=0.9
) -> Person:
    """A standing person with face, shoulders and hips at full confidence."""
    kp = np.zeros((17, 3))
    cx = (x0 + x1) / 2
    kp[KEYPOINTS["nose"]] = (cx, y_shoulder - 12, 0.9)
    kp[KEYPOINTS["left_eye"]] = (cx - 4, y_shoulder - 15, 0.9)
    kp[KEYPOINTS["right_eye"]] = (cx + 4, y_shoulder - 15, 0.9)
    kp[KEYPOINTS["left_shoulder"]] = (x0, y_shoulder, 0.9)
    kp[KEYPOINTS["right_shoulder"]] = (x1, y_shoulder, 0.9)
    kp[KEYPOINTS["left_hip"]] = (x0 + 5, y_hip, 0.9)
    kp[KEYPOINTS["right_hip"]] = (x1 - 5, y_hip, 0.9)
    box = (x0 - 5, y_shoulder - 25, x1 + 5, y_hip + 10)
    return Person(box=box, score=score, keypoints=kp)


class ScriptedPose:
    """A pose estimator whose answer the test sets between frames (``people``)."""

    name = "scripted"

    def __init__(self, people: list[Person]) -> None:
        self.people = people
        self.calls = 0

    def detect(self, rgb: np.ndarray) -> list[Person]:
        assert rgb.dtype == np.uint8 and rgb.ndim == 3
        self.calls += 1
        return list(self.people)


def frames(duration_s: float = 40.0, **kw) -> list[ArrayFrame]:
    return [ArrayFrame(t, img) for t, img in breathing_frames(duration_s, **kw)]


def report_of(engine: Engine, log: WindowLog) -> dict:
    report = build_report(engine, log, input_name="test", modality_reason="test")
    json.dumps(report, allow_nan=False)  # a valid report, whatever the input
    return report


def fixed_engine(profile=PROFILE) -> Engine:
    return Engine(profile, Modality.RGB, fixed_roi=FIXED_ROI)


def test_reference_breathing_scene_gives_its_rate() -> None:
    engine = fixed_engine()
    log = run(frames(), engine)
    report = report_of(engine, log)
    assert report["status"] == "ok"
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)


def test_shorter_than_one_window_is_too_short() -> None:
    engine = fixed_engine()
    log = run(frames(12.0), engine)  # 3 s discarded + 9 s < one 15 s window
    report = report_of(engine, log)
    assert report["status"] == "too_short"
    assert report["rr_bpm"] is None and report["windows"] == []
    assert report["failure_stage"] is None


@pytest.mark.parametrize("level", [0, 255], ids=["black", "saturated"])
def test_black_or_saturated_frames_give_no_rate(level: int) -> None:
    flat = np.full((H, W, 3), level, np.uint8)
    pose = ScriptedPose([person()])
    engine = Engine(PROFILE, Modality.RGB, pose=pose)
    log = run([ArrayFrame(k / 10, flat) for k in range(400)], engine)
    report = report_of(engine, log)
    assert report["status"] == "no_reliable_signal"
    assert report["windows"] and not any(w["accepted"] for w in report["windows"])
    assert all(0.0 <= w["sqi"] <= 1.0 for w in report["windows"])
    assert report["brightness"] == pytest.approx(level)


def test_black_frames_midway_reject_only_those_windows() -> None:
    fr = frames(40.0)
    for f in fr:
        if 20.0 <= f.t < 25.0:
            f.image[:] = 0  # the camera delivered black for 5 s
    engine = fixed_engine()
    log = run(fr, engine)
    windows = report_of(engine, log)["windows"]
    during = [w for w in windows if w["start_s"] < 25.0 and w["end_s"] > 20.0]
    clean = [w for w in windows if w["end_s"] <= 20.0]
    assert during and not any(w["accepted"] for w in during)
    assert clean and all(w["accepted"] for w in clean)


def _with_bad_pixels(bad: float, rows: slice) -> list[ArrayFrame]:
    out = []
    for f in frames(40.0):
        img = f.image.astype(np.float32)
        if int(round(f.t * 10)) % 7 == 0:  # every 7th frame is broken across ``rows``
            img[rows, :, :] = bad
        img[0, 0, :] = bad  # and one dead pixel in every frame
        out.append(ArrayFrame(f.t, img))
    return out


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_pixels_from_a_driver_are_left_out_of_the_block_means(bad: float) -> None:
    engine = Engine(PROFILE, Modality.RGB, pose=ScriptedPose([person()]))
    log = run(_with_bad_pixels(bad, slice(40, 44)), engine)
    report = report_of(engine, log)
    assert report["brightness"] is not None and math.isfinite(report["brightness"])
    assert report["status"] == "ok"
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)
    assert report["frames_dropped"] == 0  # every block kept some finite pixels


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_frames_with_a_non_finite_chest_are_dropped_with_a_warning(bad: float) -> None:
    fr = _with_bad_pixels(bad, slice(0, H))
    engine = fixed_engine()
    log = run(fr, engine)
    report = report_of(engine, log)
    assert report["frames_dropped"] == sum(int(round(f.t * 10)) % 7 == 0 for f in fr[30:])
    assert any("non-finite" in w for w in report["warnings"])
    assert all(w["accepted"] for w in report["windows"])  # a 0 in their place would not be
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)


def test_frames_that_are_all_nan_are_dropped_not_fatal() -> None:
    fr = [ArrayFrame(k / 10, np.full((H, W), np.nan, np.float32)) for k in range(300)]
    engine = fixed_engine()
    log = run(fr, engine)
    report = report_of(engine, log)
    assert report["rr_bpm"] is None
    assert report["status"] in ("too_short", "no_reliable_signal")


def empty_room(t: float) -> ArrayFrame:
    """The room behind the subject: a wall lit from the side, with sensor noise."""
    rng = np.random.default_rng(int(t * 100))
    wall = np.repeat(np.linspace(60.0, 200.0, W)[None, :], H, axis=0) + rng.normal(0, 1, (H, W))
    img = np.clip(wall, 0, 255).astype(np.uint8)
    return ArrayFrame(t, np.dstack([img, img, img]))


def test_subject_leaving_the_view_rejects_the_windows_after() -> None:
    pose = ScriptedPose([person()])
    engine = Engine(PROFILE, Modality.RGB, pose=pose)

    def walking_out():
        for f in frames(60.0):
            if f.t >= 22.0:
                pose.people = []  # walked out: detection at ~23 s finds nobody,
                f = empty_room(f.t)  # and the view shows the wall where they stood
            yield f

    log = run(walking_out(), engine)
    report = report_of(engine, log)
    windows = report["windows"]
    before = [w for w in windows if w["end_s"] <= 22.0]
    after = [w for w in windows if w["end_s"] > 24.0]
    assert before and all(w["accepted"] for w in before)
    assert after and all(not w["accepted"] and w["reason"] == "subject_lost" for w in after)
    assert any("left the view" in w for w in report["warnings"])
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)  # from the windows before
    assert report["pose"]["misses_kept"] == 0


def test_a_person_the_detector_misses_but_the_view_still_shows_is_not_lost() -> None:
    """A thermal or far subject the pose model finds only now and then: the misses are
    the detector's, the scene at their place is unchanged (``rrmon.pose.appearance``)."""
    pose = ScriptedPose([person()])
    engine = Engine(PROFILE, Modality.RGB, pose=pose)

    def flickering_detector():
        for f in frames(60.0):
            pose.people = [person()] if f.t < 8.0 else []  # found early, then never again
            yield f

    report = report_of(engine, run(flickering_detector(), engine))
    assert not any("left the view" in w for w in report["warnings"])
    assert "subject_lost" not in {w["reason"] for w in report["windows"]}
    assert report["pose"]["misses_kept"] >= 40  # one per second after 8 s
    assert all(w["accepted"] for w in report["windows"])
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)


def test_several_people_the_largest_box_times_confidence_is_the_subject() -> None:
    near = person()
    far_small = person(x0=100, x1=120, y_shoulder=10, y_hip=30, score=0.99)
    far_large_unsure = person(x0=0, x1=60, y_shoulder=5, y_hip=40, score=0.1)
    pose = ScriptedPose([far_small, near, far_large_unsure])
    engine = Engine(PROFILE, Modality.RGB, pose=pose)
    log = run(frames(30.0), engine)
    report = report_of(engine, log)
    assert report["pose"]["subject"].startswith("3 people detected")
    assert engine.subject.record.person is near
    assert report["status"] == "ok"


@pytest.mark.parametrize(
    ("roi", "shape"),
    [
        ((60, 40, 64, 44), (96, 128)),  # a 4×4 chest, far smaller than one block
        ((0, 0, 3, 3), (96, 128)),  # in a corner
        ((120, 90, 128, 96), (96, 128)),  # at the far edge
        ((2, 2, 10, 8), (12, 16)),  # a frame smaller than one block
    ],
)
def test_roi_smaller_than_the_blocks_gives_overlapping_blocks_inside_the_frame(
    roi: tuple[int, int, int, int], shape: tuple[int, int]
) -> None:
    s = PROFILE.signal
    grid = block_grid(roi, shape, s.grid_size, s.block_px)
    h, w = shape
    assert grid.size == s.grid_size**2
    assert grid.rows.min() >= 0 and grid.rows.max() < h
    assert grid.cols.min() >= 0 and grid.cols.max() < w
    frame = ArrayFrame(0.0, np.zeros((*shape, 3), np.uint8))
    assert frame.block_means("green", grid.rows, grid.cols).shape == (grid.size,)


def test_tiny_chest_from_pose_in_a_tiny_frame_runs() -> None:
    tiny = person(x0=5, x1=9, y_shoulder=3, y_hip=9)
    engine = Engine(PROFILE, Modality.RGB, pose=ScriptedPose([tiny]))
    log = run([ArrayFrame(f.t, f.image[:12, :16]) for f in frames(30.0)], engine)
    report = report_of(engine, log)
    assert report["roi"]["box"] is not None
    assert report["windows"]


def test_zero_confidence_keypoints_are_not_used_even_with_min_conf_zero() -> None:
    blind = Person(box=(10, 10, 100, 90), score=0.8, keypoints=np.zeros((17, 3)))
    assert blind.point("left_shoulder", 0.0) is None
    nan = Person(box=(10, 10, 100, 90), score=0.8, keypoints=np.full((17, 3), np.nan))
    assert nan.point("left_shoulder", 0.0) is None
    profile = load_profile("generic", overrides={"pose": {"min_keypoint_conf": 0.0}})
    engine = Engine(profile, Modality.RGB, pose=ScriptedPose([blind, nan]))
    log = run(frames(25.0), engine)
    report = report_of(engine, log)
    assert report["roi"]["box"] is None  # not a chest at the (0, 0) placeholders
    assert report["failure_stage"] == "keypoint_alignment"
    assert report["status"] == "no_reliable_signal"
    assert all(w["reason"] == "keypoint_alignment" for w in report["windows"])


def test_repeated_timestamps_are_dropped() -> None:
    fr = frames(40.0)
    dup = []
    for f in fr:
        dup.append(f)
        if int(round(f.t * 10)) % 5 == 0:
            dup.append(ArrayFrame(f.t, f.image))  # the driver sent the frame twice
    engine = fixed_engine()
    log = run(dup, engine)
    report = report_of(engine, log)
    assert report["frames_dropped"] == len(dup) - len(fr)
    assert report["status"] == "ok"
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)


def test_small_backward_jitter_is_dropped_and_a_clock_reset_is_rebased() -> None:
    fr = frames(60.0)
    out = []
    for f in fr:
        t = f.t
        if int(round(t * 10)) % 13 == 0:
            out.append(ArrayFrame(t - 0.25, f.image))  # a late frame from the past
        if t >= 30.0:
            t -= 30.0  # the camera clock restarted at zero
        out.append(ArrayFrame(t, f.image))
    engine = fixed_engine()
    log = run(out, engine)
    report = report_of(engine, log)
    assert any("jumped back" in w for w in report["warnings"])
    starts = [w["start_s"] for w in report["windows"]]
    assert starts == sorted(starts) and len(starts) >= 8
    assert report["frames_dropped"] > 0
    assert report["rr_bpm"] is not None and report["status"] in RATED  # a rate, with its interval
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)


def test_non_finite_timestamps_are_dropped() -> None:
    fr = frames(40.0)
    fr[50] = ArrayFrame(float("nan"), fr[50].image)
    fr[60] = ArrayFrame(float("inf"), fr[60].image)
    engine = fixed_engine()
    log = run(fr, engine)
    report = report_of(engine, log)
    assert report["frames_dropped"] == 2
    assert report["status"] == "ok"


SMALL = load_profile(
    "generic",
    overrides={
        "signal": {"discard_frames": 0},
        "window": {"window_s": 4.0, "step_s": 1.0, "history_s": 1.0, "welch_segment_s": 2.0},
    },
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.one_of(
            st.floats(-1e3, 1e3, allow_nan=False),
            st.sampled_from([float("nan"), float("inf"), 0.0]),
        ),
        min_size=0,
        max_size=40,
    ),
    st.lists(st.floats(0.005, 2.0), min_size=1, max_size=200),
    st.integers(0, 2**32 - 1),
    st.sampled_from(["uint8", "float32", "uint16"]),
)
def test_any_timestamps_and_pixels_give_a_valid_report(jumps, steps, seed, dtype) -> None:
    rng = np.random.default_rng(seed)
    t, ts = 0.0, []
    for i, dt in enumerate(steps):
        t += dt
        ts.append(jumps[i] if i < len(jumps) and rng.random() < 0.2 else t)
    engine = Engine(SMALL, Modality.RGB, fixed_roi=(1, 1, 7, 5))
    fr = []
    for tk in ts:
        if dtype == "float32":
            img = rng.normal(100, 50, (6, 8, 3)).astype(np.float32)
            img[rng.random((6, 8)) < 0.1] = np.nan
        else:
            img = rng.integers(0, np.iinfo(dtype).max, (6, 8, 3), dtype=dtype)
        fr.append(ArrayFrame(tk, img))
    log = run(fr, engine)
    report = report_of(engine, log)
    assert report["status"] in ("ok", "no_reliable_signal", "too_short", "low_frame_rate")
    for w in report["windows"]:
        assert 0.0 <= w["sqi"] <= 1.0
        assert w["rr_bpm"] is None or 8.0 <= w["rr_bpm"] <= 35.0


def test_a_2_fps_video_discards_by_time_and_is_low_frame_rate() -> None:
    """30 discarded frames are 15 s at 2 fps: the discard ends after 3 s instead."""
    log_frames = [ArrayFrame(t, img) for t, img in breathing_frames(40.0, fps=2)]
    engine = fixed_engine()
    log = run(log_frames, engine)
    report = report_of(engine, log)
    assert report["status"] == "low_frame_rate"
    assert report["windows"] and report["windows"][0]["start_s"] == pytest.approx(3.0)
    assert any("discarded the first 6 frames" in w for w in report["warnings"])


def test_people_in_view_is_reported_beside_the_pose_passes() -> None:
    pose = ScriptedPose([person(), person(x0=100, x1=120, y_shoulder=10, y_hip=30)])
    engine = Engine(PROFILE, Modality.RGB, pose=pose)
    log = run(frames(30.0), engine)
    report = report_of(engine, log)
    assert report["pose"]["people_in_view"] == 2
    assert report["pose"]["detections"] == pose.calls  # passes run, not people
