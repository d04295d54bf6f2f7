"""The tracker with lying subjects: which pass found them, the motion-map fallback.

Straight through the engine with stand-in pose models, so each case states exactly what
the pose stage saw: a subject only a turned pass finds, nobody at all while a chest
breathes, nobody while the whole scene sways at a breathing rate.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_faults_engine import person
from test_motion_map import PATCH, shifted, texture
from test_pose_passes import UprightOnly, marker_frame

from rrmon.breathing.aggregate import RATED
from rrmon.config import Modality, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame
from rrmon.motion.map import MAX_CONFIDENCE
from rrmon.outputs.report import build_report
from rrmon.pose import Person
from rrmon.pose.tracker import PASSES_EVERY_S, RETRY_S

PROFILE = load_profile("generic")
RATE_BPM = 15.0


class Nobody:
    """A pose model that never finds anyone."""

    name = "nobody"

    def __init__(self) -> None:
        self.calls = 0

    def detect(self, rgb: np.ndarray) -> list:
        self.calls += 1
        return []


def scene(kind: str, duration_s: float = 45.0, fps: float = 8.0, seed: int = 0):
    """``local``: a patch breathes; ``global``: the camera sways; ``still``: neither."""
    bg = texture(seed)
    rng = np.random.default_rng(seed + 7)
    x0, y0, x1, y1 = PATCH
    for t in np.arange(0, duration_s, 1 / fps):
        d = 0.5 * np.sin(2 * np.pi * RATE_BPM / 60 * t)
        img = bg
        if kind == "global":
            img = shifted(bg, d)
        elif kind == "local":
            img = bg.copy()
            img[y0:y1, x0:x1] = shifted(bg, d)[y0:y1, x0:x1]
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        gray = np.clip(img + 2.0 * noise, 0, 255).astype(np.uint8)
        yield ArrayFrame(float(t), cv2.cvtColor(gray, cv2.COLOR_GRAY2RGB))


def analyse(frames, pose, profile=PROFILE) -> tuple[dict, Engine]:
    engine = Engine(profile, Modality.RGB, pose=pose)
    log = run(frames, engine)
    return build_report(engine, log, input_name="test", modality_reason="test"), engine


def test_a_breathing_chest_nobody_detects_is_found_by_the_motion_map() -> None:
    pose = Nobody()
    report, engine = analyse(scene("local"), pose)
    roi = report["roi"]
    assert roi["method"] == "motion_map"
    assert 0 < roi["confidence"] <= MAX_CONFIDENCE
    assert abs(roi["motion_map"]["rate_bpm"] - RATE_BPM) < 1.0
    x0, y0, x1, y1 = roi["box"]
    px0, py0, px1, py1 = PATCH
    assert x0 < (px0 + px1) / 2 < x1 and y0 < (py0 + py1) / 2 < y1
    # one window had the ROI for a whole window: its rate, uncertain as a lonely window's is
    assert report["status"] in RATED and abs(report["rr_bpm"] - RATE_BPM) <= 1.0
    assert report["pose"]["pass"] is None  # pose never found the subject
    assert "subject_lost" not in {w["reason"] for w in report["windows"]}
    # pose kept looking, at bounded cost: the extra passes at most every PASSES_EVERY_S
    duration = 45.0 - PROFILE.signal.discard_frames / 8.0
    most = duration / RETRY_S + 2 * duration / PASSES_EVERY_S + 3
    assert report["pose"]["inferences"] == pose.calls <= most


def test_a_swaying_empty_scene_gives_no_rate() -> None:
    report, _ = analyse(scene("global"), Nobody())
    assert report["roi"]["box"] is None and report["roi"]["method"] is None
    assert report["status"] == "no_person" and report["rr_bpm"] is None
    assert report["failure_stage"] == "pose_detection"


def test_a_still_scene_gives_no_rate() -> None:
    report, _ = analyse(scene("still", duration_s=35.0), Nobody())
    assert report["status"] == "no_person" and report["rr_bpm"] is None


def test_the_motion_map_can_be_turned_off() -> None:
    profile = load_profile("generic", overrides={"pose": {"motion_map_s": 0}})
    report, _ = analyse(scene("local", duration_s=35.0), Nobody(), profile)
    assert report["status"] == "no_person" and report["roi"]["method"] is None


def test_the_report_says_which_pass_found_a_lying_subject() -> None:
    img = marker_frame((220, 180), (250, 180), (380, 180))  # lying, head to the left
    frames = [ArrayFrame(t, img) for t in np.arange(0, 20, 0.5)]
    model = UprightOnly()
    report, engine = analyse(frames, model)
    assert report["pose"]["pass"] == "rotated_90"
    assert report["roi"]["box"] is not None and report["roi"]["confidence"] == 0.9
    # found with three inferences (upright, both turns compared); every re-detection
    # starts with the turn that worked and needs one
    assert report["pose"]["inferences"] == 3 + (report["pose"]["detections"] - 1)


class Recording(Nobody):
    """Finds nobody, and keeps every image it was shown."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[np.ndarray] = []

    def detect(self, rgb: np.ndarray) -> list:
        self.images.append(rgb)
        return super().detect(rgb)


def _noisy_frames(fps: float = 15.0, seconds: float = 4.0):
    rng = np.random.default_rng(3)
    for t in np.arange(0, seconds, 1 / fps):
        img = np.clip(100 + 20 * rng.standard_normal((60, 80, 3)), 0, 255).astype(np.uint8)
        yield ArrayFrame(float(t), img)


def test_where_a_dim_frame_shows_nobody_pose_tries_the_mean_of_the_last_third_of_a_second():
    single, averaged = Recording(), Recording()
    run(_noisy_frames(), Engine(PROFILE, Modality.RGB, pose=single))  # RGB: average_s 0
    run(_noisy_frames(), Engine(PROFILE, Modality.NIR, pose=averaged))  # NIR: 0.33 s
    assert PROFILE.pose.average_s[Modality.RGB] == 0.0
    n = int(PROFILE.pose.average_s[Modality.NIR] * 15.0) + 1  # frames within 0.33 s at 15 fps

    def noise(img: np.ndarray) -> float:
        return float(np.std(img[..., 0].astype(float)))

    def upright(pose: Recording) -> list[float]:
        return [noise(img) for img in pose.images if img.shape == (60, 80, 3)]

    assert all(v == pytest.approx(20, rel=0.1) for v in upright(single))
    # each detection: the frame first (20), then, nobody found, the mean of n (20 / √n),
    # the first detection after the discarded frames too
    seen = upright(averaged)
    assert len(seen) == 2 * len(upright(single))
    assert all(v == pytest.approx(20, rel=0.1) for v in seen[::2])
    assert all(v == pytest.approx(20 / np.sqrt(n), rel=0.15) for v in seen[1::2])


class SeesThroughLowNoise(Recording):
    """Finds a person only in an image whose noise is below 12 grey levels."""

    def detect(self, rgb: np.ndarray) -> list:
        super().detect(rgb)
        return [person(10, 60, 10, 50)] if np.std(rgb[..., 0].astype(float)) < 12 else []


def test_a_subject_found_only_on_the_mean_says_so_in_pose_pass() -> None:
    report, _ = analyse(_noisy_frames(seconds=20.0), SeesThroughLowNoise())
    assert report["pose"]["pass"] is None  # RGB: no mean, nobody
    pose = SeesThroughLowNoise()
    engine = Engine(PROFILE, Modality.NIR, pose=pose)
    log = run(_noisy_frames(seconds=20.0), engine)
    report = build_report(engine, log, input_name="test", modality_reason="test")
    assert report["pose"]["pass"] == "upright_mean"
    assert report["roi"]["box"] is not None


# --- no phantom person (issue 31, item 5) --------------------------------------------
class OneOff(Nobody):
    """Finds nobody, except once: ``found`` in the ``at``-th turned view it is shown (a
    rotated pass's false positive in an empty room)."""

    def __init__(self, found, at: int = 3) -> None:
        super().__init__()
        self.found, self.at, self.turned = found, at, 0

    def detect(self, rgb: np.ndarray) -> list:
        super().detect(rgb)
        if rgb.shape[0] <= rgb.shape[1]:
            return []  # the upright view: nothing
        self.turned += 1
        return [self.found] if self.turned == self.at else []


def _junk() -> Person:
    """A box whose keypoints are all below any confidence: no torso, no chest ROI."""
    return Person(box=(40.0, 40.0, 140.0, 300.0), score=0.3, keypoints=np.zeros((17, 3)))


@pytest.mark.parametrize(
    "found", [person(100, 180, 120, 260), _junk()], ids=["plausible", "junk keypoints"]
)
def test_an_empty_room_with_a_one_off_rotated_detection_is_no_person(found) -> None:
    pose = OneOff(found)
    report, engine = analyse(scene("still", duration_s=35.0), pose)
    assert pose.turned >= pose.at  # the phantom was shown to the tracker
    assert not engine.tracker.subject.counted
    assert report["status"] == "no_person" and report["rr_bpm"] is None
    assert report["failure_stage"] == "pose_detection"


class UprightOnce(Nobody):
    """Finds ``found`` in the first upright view it is shown, then nobody (a thermal
    subject the detector sees only now and then)."""

    def __init__(self, found) -> None:
        super().__init__()
        self.found, self.upright = found, 0

    def detect(self, rgb: np.ndarray) -> list:
        super().detect(rgb)
        if rgb.shape[0] > rgb.shape[1]:
            return []  # a turned view
        self.upright += 1
        return [self.found] if self.upright == 1 else []


def test_a_person_seen_once_in_the_upright_view_is_not_called_no_person() -> None:
    pose = UprightOnce(person(100, 180, 120, 260))
    report, engine = analyse(scene("still", duration_s=35.0), pose)
    assert pose.upright > 1  # looked again, and found nobody
    assert engine.tracker.subject.counted
    assert report["status"] != "no_person" and report["rr_bpm"] is None


def test_a_lying_subject_seen_at_every_detection_is_a_person() -> None:
    img = marker_frame((220, 180), (250, 180), (380, 180))  # lying, head to the left
    frames = [ArrayFrame(t, img) for t in np.arange(0, 25, 0.5)]
    report, engine = analyse(frames, UprightOnly())
    subject = engine.tracker.subject
    # tracked from the first detection (the first frame after the 3 s discarded): no
    # samples lost waiting for the second, which makes it count as a person
    assert subject.counted and subject.roi_since == 3.0
    assert report["status"] != "no_person" and report["pose"]["pass"] == "rotated_90"


def test_a_detection_elsewhere_does_not_confirm_a_one_off() -> None:
    tracker = Engine(PROFILE, Modality.RGB, pose=Nobody()).tracker
    assert not tracker._persists(person(10, 60, 10, 50), 0.0)
    assert not tracker._persists(person(400, 460, 200, 260), 1.0)  # not the same place
    assert tracker._persists(person(12, 62, 11, 51), 10.0)  # the first, 10 s later
    assert not tracker._persists(person(400, 460, 200, 260), 45.0)  # 44 s: too long ago
