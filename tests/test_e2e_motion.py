"""End to end: the robot moves (issue 22). Simulated gait, approach and a still person,
through the engine with pose, the report and the live monitor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rrmon.config import Modality, load_profile
from rrmon.session.analysis import Request, analyze
from rrmon.simulate import Scenario, simulate
from rrmon.simulate.robot import RobotMotion, camera_path

pytestmark = pytest.mark.slow


def _video(tmp_path, name: str, **kw):
    sc = Scenario(resolution=(640, 360), fps=10.0, duration_s=40.0, **kw)
    path = tmp_path / f"{name}.mp4"
    return path, simulate(sc, path)


EGO = {"ego": {"enabled": True}}  # the default, said explicitly


def _report(path) -> dict:
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}, platform="spot", overrides=EGO))
    return json.loads(json.dumps(report, allow_nan=False))


def test_trotting_robot_gives_the_rate_or_camera_motion(tmp_path):
    """A quadruped trotting in place at 3 m: the camera's 2 Hz step is measured, and every
    window either gives a rate within 2 BPM of the truth or says why not."""
    robot = RobotMotion("trot")
    path, truth = _video(tmp_path, "trot", distance_m=3.0, breathing="steady:14", robot=robot)
    assert len(truth["robot_motion"]["frames"]["dy_px"]) == truth["frames"]
    report = _report(path)
    rr = truth["expected_rr_bpm"]
    windows = report["windows"]
    assert all(w["camera_moving"] for w in windows)
    assert all(abs(w["motion_hz"] - 2.0) < 0.3 for w in windows)
    assert all(w["subject_motion_px"] is None for w in windows)  # moves with the scene
    assert all(w["breathing"] != "absent" for w in windows)
    for w in windows:
        assert (w["accepted"] and abs(w["rr_bpm"] - rr) <= 2.0) or (
            not w["accepted"] and w["reason"]
        )
    assert report["rr_bpm"] is not None and abs(report["rr_bpm"] - rr) <= 1.5


def test_trot_in_a_dark_bare_room_gives_no_wrong_rate(tmp_path):
    """NIR in a dark room: no corners above the noise, so the camera's motion is not
    measurable, and the chest's own fast motion says the picture moved
    (rrmon.motion.chest): no rate, never `absent` (5 of 9 windows were 3-6 BPM wrong)."""
    kw = dict(modality=Modality.NIR, environment="indoor-dark", seed=2)
    path, truth = _video(
        tmp_path, "nir", distance_m=3.0, breathing="steady:15", robot=RobotMotion("trot"), **kw
    )
    report, _ = analyze(Request(inputs={Modality.NIR: str(path)}, platform="spot"))
    windows = report["windows"]
    assert all(w["camera_moving"] is None for w in windows)  # not measurable
    rr = truth["expected_rr_bpm"]
    assert not any(w["accepted"] and abs(w["rr_bpm"] - rr) > 2.0 for w in windows)
    assert all(w["breathing"] != "absent" for w in windows)
    assert sum(w["reason"] == "chest_motion" for w in windows) >= len(windows) - 1
    assert all(w["chest_motion_px"] > 0.32 for w in windows if w["reason"] == "chest_motion")


def test_still_person_during_an_approach_gives_no_rate(tmp_path):
    # once the approach stops, the still person's postural sway is slower than any rate
    # the band-pass makes of it (rrmon.signal.rate.slower_dominant)
    robot = RobotMotion("approach", approach_to_m=2.5, approach_start_s=4.0)
    hold = "steady:14+hold:0.5-39.5"
    path, _ = _video(tmp_path, "still", distance_m=4.0, breathing=hold, robot=robot)
    report = _report(path)
    assert report["rr_bpm"] is None
    assert not any(w["accepted"] for w in report["windows"])
    assert not any(w["breathing"] == "absent" and w["camera_moving"] for w in report["windows"])


def test_camera_path_truth():
    """The trot's truth has the platform's step frequency; an approach stops where asked."""
    t = np.arange(0, 30, 0.05)
    path = camera_path(RobotMotion("trot"), "spot", t, 500.0, 3.0, seed=1)
    f = np.fft.rfftfreq(t.size, 0.05)
    spec = np.abs(np.fft.rfft(path.dy - path.dy.mean()))
    assert abs(f[np.argmax(spec)] - 2.0) < 0.15  # SPOT's trot: ~2 Hz steps
    app = camera_path(RobotMotion("approach", 3.0, 5.0, 0.5), "spot", t, 500.0, 6.0, seed=1)
    assert app.distance_m[0] == 6.0 and app.distance_m[-1] == 3.0
    assert app.scale[-1] == pytest.approx(2.0) and not app.moving[-1] and app.moving[200]
    assert np.all(app.dx[~app.moving & (t > 5)] == 0.0)


def test_sidestep_truth_is_parallax():
    """A sidestep moves the scene by the gait plus the parallax slide
    ``focal·x·(1/d − 1/(d + background))`` and the people by the gait alone."""
    t = np.arange(0, 60, 0.05)
    robot = RobotMotion("sidestep", sidestep_m=0.3, background_m=3.0, pan_period_s=30.0)
    side = camera_path(robot, "spot", t, 500.0, 3.0, seed=1)
    trot = camera_path(RobotMotion("trot"), "spot", t, 500.0, 3.0, seed=1)
    assert side.subject_dx is not None and trot.subject_dx is None
    assert np.ptp(side.subject_dx) == pytest.approx(2 * 500.0 * 0.3 * (1 / 3 - 1 / 6), rel=1e-3)
    np.testing.assert_allclose(side.dx + side.subject_dx, trot.dx, atol=1e-9)
    np.testing.assert_allclose(side.dy, trot.dy, atol=1e-9)
    assert side.moving.all() and "subject_dx_px" in side.to_dict()


def test_sidestep_parallax_gives_no_wrong_rate(tmp_path):
    """The scene slides behind a subject who stays put in the image (the camera model
    does not explain the chest there): every window a rate within 2 BPM or a reason,
    never `absent` while the camera moves; with the blocks on the subject (rrmon.motion.torso)
    more windows give a rate than with them on the scene alone (``ego.follow_torso:
    false``; 4 of 5 against 1 of 5 when written)."""
    robot = RobotMotion("sidestep")
    kw = dict(distance_m=3.0, breathing="steady:15", robot=robot, seed=4)
    path, truth = _video(tmp_path, "side", **kw)
    slide = np.ptp(truth["robot_motion"]["frames"]["subject_dx_px"])
    assert slide > 30.0  # more than a block and a half
    report = _report(path)
    rr = truth["expected_rr_bpm"]
    windows = report["windows"]
    assert all(w["camera_moving"] for w in windows)
    assert all(w["breathing"] != "absent" for w in windows)
    for w in windows:
        assert (w["accepted"] and abs(w["rr_bpm"] - rr) <= 2.0) or (
            not w["accepted"] and w["reason"]
        )
    scene = {"ego": {"enabled": True, "follow_torso": False}}
    alone, _ = analyze(Request(inputs={Modality.RGB: str(path)}, platform="spot", overrides=scene))
    rates = [w["rr_bpm"] for w in alone["windows"] if w["accepted"]]
    assert all(abs(r - rr) <= 2.0 for r in rates)
    assert max(w["subject_motion_px"] or 0.0 for w in windows) > 10.0  # the slide, followed
    followed = sum(w["accepted"] for w in windows)
    assert followed >= 3 and followed > len(rates)


def test_profile_has_the_ego_motion_settings():
    ego = load_profile("spot").ego
    assert ego.enabled and 0 < ego.moving_fraction < 0.01 and ego.max_explained == 0.9
    assert not load_profile("spot", overrides={"ego": {"enabled": False}}).ego.enabled


def test_monitor_says_when_the_robot_moves_and_settles(tmp_path):
    from rrmon.session.analysis import build_engine
    from rrmon.session.live import Monitor, run_monitor
    from rrmon.sources import open_source
    from rrmon.sources.multi import MultiSource

    # the first 3 s are discarded at 10 fps (signal.discard_max_s): it sets off after them
    robot = RobotMotion("approach", approach_to_m=3.0, approach_start_s=5.0)
    path, _ = _video(tmp_path, "approach", distance_m=4.5, breathing="steady:15", robot=robot)
    profile = load_profile("spot", overrides=EGO)
    records: list[dict] = []

    class Collect:
        def emit(self, record):
            records.append(record)

    monitor = Monitor(
        profile, lambda m: build_engine(profile, m, None), Modality.RGB, "test", [Collect()]
    )
    run_monitor(MultiSource({Modality.RGB: open_source(str(path))}), monitor)
    events = [
        r["event"] for r in records if r["kind"] == "event" and r["event"].startswith("robot")
    ]
    assert events == ["robot_moving", "robot_settled"]
    windows = [r for r in records if r["kind"] == "window"]
    assert windows[0]["camera_moving"] and not windows[-1]["camera_moving"]


def test_robot_motion_options_are_checked(tmp_path):
    from rrmon.errors import UsageError

    with pytest.raises(UsageError, match="wheels"):
        Scenario(camera="husky-oakd", robot=RobotMotion("trot")).validated()
    with pytest.raises(UsageError, match="approach-to"):
        Scenario(distance_m=3.0, robot=RobotMotion("approach", approach_to_m=4.0)).validated()
    with pytest.raises(UsageError, match="robot-motion"):
        Scenario(robot=RobotMotion("hop")).validated()
    with pytest.raises(UsageError, match="--sidestep"):
        Scenario(robot=RobotMotion("sidestep", sidestep_m=0.0)).validated()
    with pytest.raises(UsageError, match="--background-behind"):
        Scenario(robot=RobotMotion("sidestep", background_m=0.1)).validated()
    # the CLI's option reaches the sidecar
    import subprocess
    import sys

    out = tmp_path / "pan.mp4"
    proc = subprocess.run(
        [sys.executable, "-m", "rrmon", "simulate", str(out), "--resolution", "160x96",
         "--fps", "10", "--duration", "3", "--robot-motion", "pan", "--rolling-shutter", "20"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.with_suffix(".json").read_text())
    assert (
        doc["robot_motion"]["kind"] == "pan" and len(doc["robot_motion"]["frames"]["dx_px"]) == 30
    )
    assert doc["robot_motion"]["rolling_shutter_ms"] == 20.0
    assert len(doc["robot_motion"]["frames"]["readout_dx_px"]) == 30


def test_standing_robot_shake_on_a_still_camera_is_not_camera_moving(tmp_path):
    """A still camera whose standing robot shakes five times the simulator's default
    (about 1 mrad, 0.6 px rms at 640 px: twice the old moving threshold, which called
    every window moving), compressed: the compensation leaves a few hundredths of a pixel
    in the band, far below 1 mm of breathing at 3 m, so no window is `camera_moving` and
    the monitor would announce no `robot_moving` (issue 31, item 4)."""
    from rrmon.simulate.randomize import Variation

    path, _ = _video(
        tmp_path, "shake", distance_m=3.0, pose="seated", breathing="steady:15", seed=7,
        vibration=5.0, variation=Variation(crf=28),
    )  # fmt: skip
    windows = _report(path)["windows"]
    assert all(w["motion_rms_px"] > 0.32 for w in windows)  # the old rule's "moving"
    assert not any(w["camera_moving"] for w in windows)
    assert all(w["motion_left_px"] < 0.1 for w in windows)
