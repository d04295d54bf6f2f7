"""Drawn gaits and a rolling shutter in the simulator (issue 31: a gait nobody tuned to)."""

from __future__ import annotations

import numpy as np
import pytest

from rrmon.errors import UsageError
from rrmon.simulate import Scenario
from rrmon.simulate.robot import PLATFORMS, STEP_HZ, RobotMotion, camera_path, draw_gait, gait_of
from rrmon.simulate.scenario import _warps

T = np.arange(0, 30, 0.02)


def _step_hz(path) -> float:
    f = np.fft.rfftfreq(T.size, 0.02)
    spec = np.abs(np.fft.rfft(path.dy - path.dy.mean()))
    band = (f > 1.0) & (f < 4.0)
    return float(f[band][np.argmax(spec[band])])


def test_a_drawn_trot_steps_at_its_drawn_frequency_within_the_trotting_range() -> None:
    drawn = [draw_gait(PLATFORMS["spot"], seed) for seed in range(20)]
    hz = [g.step_hz for g in drawn]
    assert all(STEP_HZ[0] <= h <= STEP_HZ[1] for h in hz) and np.ptp(hz) > 0.8
    assert draw_gait(PLATFORMS["spot"], 3) == draw_gait(PLATFORMS["spot"], 3)  # from the seed
    for seed in (1, 2):
        gait = gait_of(RobotMotion("trot", gait="drawn"), "spot", seed)
        path = camera_path(RobotMotion("trot", gait="drawn"), "spot", T, 500.0, 3.0, seed)
        assert abs(_step_hz(path) - gait.step_hz) < 0.15


def test_the_platform_gait_is_the_platforms_and_has_no_readout() -> None:
    robot = RobotMotion("trot")
    assert gait_of(robot, "spot", 5) == PLATFORMS["spot"]
    path = camera_path(robot, "spot", T, 500.0, 3.0, seed=5)
    assert path.readout_dx is None and "readout_dx_px" not in path.to_dict()
    assert abs(_step_hz(path) - PLATFORMS["spot"].step_hz) < 0.15


def test_a_rolling_shutter_skews_the_frame_by_the_motion_during_its_readout() -> None:
    times = np.arange(0, 10, 0.1)
    glob = camera_path(RobotMotion("pan", pan_period_s=4.0), "spot", times, 500.0, 3.0, 1)
    roll = camera_path(
        RobotMotion("pan", pan_period_s=4.0, rolling_shutter_ms=30.0), "spot", times, 500.0, 3.0, 1
    )
    # the read-out's shift is the pan's speed times 30 ms; the centre row is 15 ms later
    speed = np.gradient(glob.dx, times)
    inner = slice(5, -5)
    np.testing.assert_allclose(roll.readout_dx[inner], 0.030 * speed[inner], rtol=0.05, atol=0.05)
    w = _warps(roll, 1.0, 640, 360)
    kx = roll.readout_dx / 359
    np.testing.assert_allclose(w[:, 0, 1], kx, atol=1e-12)  # x shift per row: the skew
    g = _warps(glob, 1.0, 640, 360)
    assert np.all(g[:, 0, 1] == 0.0) and np.all(g[:, 1, 1] == 1.0)


def test_gait_and_shutter_options_are_checked() -> None:
    with pytest.raises(UsageError, match="--gait"):
        Scenario(robot=RobotMotion("trot", gait="gallop")).validated()
    with pytest.raises(UsageError, match="--rolling-shutter"):
        Scenario(robot=RobotMotion("trot", rolling_shutter_ms=80.0)).validated()
