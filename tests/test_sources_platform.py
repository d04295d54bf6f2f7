"""Reading the robot's IMU and CameraInfo from a bag (``rrmon.sources.platform``): a
sample stamped off its topic's clock, and intrinsics no camera has (issue 33, items 4,
10, 11). The bags are written here with ``rosbags``; nothing is decoded but messages."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_live_data import TYPESTORE, _stamp, imu_msg

from rrmon.errors import InputError, UsageError
from rrmon.motion.platform import platform_check
from rrmon.sources.platform import (
    IMU,
    ODOMETRY,
    StampFilter,
    ValueFilter,
    open_platform,
    read_platform,
)

T0 = 1000.0  # the robot's clock, seconds
IMU_HZ = 100


def _info(fx: float, width: int, height: int = 360) -> object:
    types = TYPESTORE.types
    k = np.array([fx, 0, width / 2, 0, fx, height / 2, 0, 0, 1.0])
    return types["sensor_msgs/msg/CameraInfo"](
        types["std_msgs/msg/Header"](stamp=_stamp(T0), frame_id="cam"),
        height, width, "plumb_bob", np.zeros(5), k, np.eye(3).ravel(), np.zeros(12), 0, 0,
        types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False),
    )  # fmt: skip


def _bag(
    path: Path,
    n: int = 8000,
    ahead: dict[int, float] | None = None,
    info=None,
    rates: dict[int, tuple[float, float, float]] | None = None,
) -> Path:
    """``n`` IMU samples at 100 Hz, a pitch of 0.2 rad/s throughout; sample ``k`` of
    ``ahead`` stamped that many seconds off (its receive time the true one), of ``rates``
    with that angular velocity instead."""
    from rosbags.rosbag2 import Writer

    ahead, rates = ahead or {}, rates or {}
    with Writer(path, version=9) as writer:
        imu = writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=TYPESTORE)
        if info is not None:
            cam = writer.add_connection(
                "/cam/info", "sensor_msgs/msg/CameraInfo", typestore=TYPESTORE
            )
            writer.write(cam, int(T0 * 1e9), TYPESTORE.serialize_cdr(info, info.__msgtype__))
        for k in range(n):
            t = T0 + k / IMU_HZ
            msg = imu_msg(t + ahead.get(k, 0.0), rates.get(k, (0.0, 0.2, 0.0)))
            raw = TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Imu")
            writer.write(imu, int(round(t * 1e9)) + 2_000_000, raw)
    return path


def test_one_sample_an_hour_ahead_is_dropped_not_every_later_one(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue 33, item 11: one IMU sample stamped +3600 s among 8,000 dropped every later one."""
    bag = _bag(tmp_path / "bag", ahead={2000: 3600.0})
    with caplog.at_level("WARNING", logger="rrmon.sources.platform"):
        feed = read_platform(bag, "/imu", None, None)
    late = feed.samples(T0 + 60.0, T0 + 75.0)  # long after the outlier
    assert late.t_rate.size == 15 * IMU_HZ + 1
    assert np.allclose(late.rate[:, 1], 0.2)
    assert feed.samples(T0 + 3600.0, T0 + 3700.0).t_rate.size == 0  # the outlier is gone
    assert "1 samples stamped far off the topic's clock (up to +3.6e+03 s)" in caplog.text


def test_a_rate_no_gyro_measures_is_dropped_and_counted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue 33, low items: one sample of 1e200 rad/s was taken, and every window it fell
    in had an angular rate of inf (null in the report) and was "moving"."""
    bad = {2000: (0.0, 1e200, 0.0), 3000: (math.nan, 0.2, 0.0), 3001: (0.0, math.inf, 0.0)}
    bad[4000] = (-50.0, 0.2, 0.0)  # beyond a ±2000 °/s gyro's full scale
    bag = _bag(tmp_path / "bag", rates=bad | {5000: (0.0, 0.2, -34.0)})  # 34 rad/s: kept
    with caplog.at_level("WARNING", logger="rrmon.sources.platform"):
        feed = read_platform(bag, "/imu", None, None)
    for k in bad:  # the windows around each one: the rate the others give
        s = feed.samples(T0 + k / IMU_HZ - 5.0, T0 + k / IMU_HZ + 5.0)
        assert s.t_rate.size == 10 * IMU_HZ + 1 - sum(abs(j - k) <= 500 for j in bad)
        check = platform_check(
            s, T0 + k / IMU_HZ - 5.0, T0 + k / IMU_HZ + 5.0,
            focal_px=457.0, threshold_px=1e9, max_gap_s=1.0,
        )  # fmt: skip
        assert check is not None and round(check.angular_rate_dps, 6) == round(math.degrees(0.2), 6)
    assert feed.samples(T0 + 49.99, T0 + 50.01).rate[1, 2] == -34.0
    assert (
        "--imu-topic /imu: 4 samples no robot can measure (beyond 35 rad/s, or not a number; "
        "up to 1e+200 rad/s) were dropped; the others are used"
    ) in caplog.text


def test_odometry_speeds_no_robot_reaches_are_dropped() -> None:
    f = ValueFilter(ODOMETRY, rates=False)  # the Imu gives the rates: odometry's unused
    assert f.take((1.5, 0.0, 0.0), (0.0, 0.0, 1e9)) and f.dropped == 0
    assert not f.take((150.0, 0.0, 0.0), (0.0, 0.0, 0.0)) and f.worst == (150.0, "m/s")
    assert not ValueFilter(ODOMETRY).take((1.5, 0.0, 0.0), (0.0, 0.0, 40.0))
    assert "beyond 100 m/s, or not a number; up to 150 m/s" in str(f.warning("--odom-topic", "/o"))
    assert ValueFilter(IMU).warning("--imu-topic", "/imu") is None  # nothing dropped


def test_the_stamp_filter_follows_a_real_jump_of_the_clock() -> None:
    f = StampFilter()
    stamps = [float(k) for k in range(30)] + [100.0 + k for k in range(30, 60)]
    taken = [x for k, s in enumerate(stamps) for x in f.offer(s, float(k), k)]
    assert taken == list(range(60)) and f.dropped == 0  # all of them, in order
    first = StampFilter()  # an outlier first of all
    got = [x for k in range(15) for x in first.offer(k + (5e3 if k == 0 else 0.0), k, k)]
    assert got == list(range(1, 15)) and first.dropped == 1


@pytest.mark.parametrize(
    ("fx", "width", "why"),
    [
        (457.0, 0, "0 × 360"),  # issue 33, item 10: ZeroDivisionError, exit 4
        (1e-3, 640, "horizontal field of view"),  # every window accepted on a pitching robot
        (1e9, 640, "horizontal field of view"),  # every window camera_motion on a still one
    ],
)
def test_camera_info_no_camera_has_is_refused_with_the_reason(
    tmp_path: Path, fx: float, width: int, why: str
) -> None:
    bag = _bag(tmp_path / "bag", n=200, info=_info(fx, width))
    with pytest.raises(InputError, match=why):
        read_platform(bag, "/imu", None, "/cam/info")
    good = _bag(tmp_path / "good", n=200, info=_info(457.0, 640))
    assert read_platform(good, "/imu", None, "/cam/info").camera == (457.0, 640)


def test_platform_topics_on_a_video_are_a_usage_error(tmp_path: Path) -> None:
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\x00" * 64)
    with pytest.raises(UsageError):
        open_platform([str(video)], "/imu", None)
