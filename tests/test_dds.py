"""ROS 2 over DDS without ROS: a bag published on loopback gives the bag's own windows.

Everything stays on 127.0.0.1 (``dds_peer.loopback_env``: Cyclone DDS bound to the
loopback interface, multicast off, a random ROS_DOMAIN_ID per test).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from dds_peer import loopback_env
from test_live_data import ROI, breathing_frames, write_bag
from test_monitor import _records, _run

from rrmon.errors import InputError, UsageError
from rrmon.sources import SourceEvent, open_source

PEER = Path(__file__).with_name("dds_peer.py")
WINDOW_FIELDS = ("window_start_s", "window_end_s", "accepted", "rr_bpm", "sqi", "reason")


@pytest.fixture
def dds_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """This process and its children on a loopback-only, per-test DDS domain."""
    env = loopback_env(tmp_path)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return {**os.environ, **env, "PYTHONUNBUFFERED": "1"}


def _wait_for(check: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.1)


def _lines(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen]]:
    """Child processes, killed if a test leaves them running."""
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


@pytest.mark.slow
def test_monitor_over_dds_gives_the_bags_windows_and_publishes_the_rate(
    tmp_path: Path, dds_env: dict[str, str], procs: list[subprocess.Popen]
) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam": ("bgr8", breathing_frames(24.0))})

    def spawn(*args: str) -> subprocess.Popen:
        p = subprocess.Popen(
            [sys.executable, *args], env=dds_env, stdout=subprocess.PIPE, text=True
        )
        procs.append(p)
        return p

    heard, live = tmp_path / "heard.jsonl", tmp_path / "dds.jsonl"
    listener = spawn(str(PEER), "listen", str(heard))
    camera = spawn(str(PEER), "publish", str(bag), "/cam", "--reliable")
    monitor = spawn(
        "-m", "rrmon", "monitor", "ros2:/cam", "--ros2-transport", "dds",
        "--ros2-qos", "reliable", "--roi", ROI, "--stall", "1.5", "-q",
        "--jsonl", str(live), "--json", str(tmp_path / "dds.json"),
    )  # fmt: skip
    assert listener.stdout is not None and listener.stdout.readline().strip() == "listening"
    # the same bag read directly, while the camera publishes at its recorded rate
    _run(str(bag), "--roi", ROI, "--jsonl", str(tmp_path / "bag.jsonl"), "-q")
    expected = [r for r in _records(tmp_path / "bag.jsonl") if r["kind"] == "window"]
    assert [r["window_end_s"] for r in expected] == [18.0, 23.0]
    assert camera.wait(timeout=90) == 0
    assert json.loads(camera.stdout.read()) == {"published": 240}  # type: ignore[union-attr]
    # the monitor has drained every frame once it reports the topic silent
    _wait_for(lambda: any(r.get("event") == "source_lost" for r in _lines(live)), 30, "loss")
    monitor.send_signal(signal.SIGINT)
    assert monitor.wait(timeout=30) == 0

    windows = [r for r in _records(live) if r["kind"] == "window"]
    assert [{k: w[k] for k in WINDOW_FIELDS} for w in windows] == [
        {k: w[k] for k in WINDOW_FIELDS} for w in expected
    ]
    assert all(w["status"] == "ok" and abs(w["rolling_rr_bpm"] - 15.0) < 0.5 for w in windows)
    report = json.loads((tmp_path / "dds.json").read_text())
    assert report["ros2"]["transport"] == "dds" and report["ros2"]["qos"] == "reliable"
    assert report["live"]["ended_by"] == "interrupted" and report["warnings"] == []

    def rates() -> list[float | None]:
        return [m["data"] for m in _lines(heard) if m["topic"] == "rr_bpm"]

    _wait_for(lambda: len(rates()) >= len(windows), 60, "the published rates")
    listener.send_signal(signal.SIGTERM)
    listener.wait(timeout=10)
    assert rates() == pytest.approx([w["rolling_rr_bpm"] for w in windows], rel=1e-6)
    events = [json.loads(m["data"]) for m in _lines(heard) if m["topic"] == "events"]
    assert [e["event"] for e in events] == ["source_lost"]


# ----------------------------------------------------------------------------- in-process


def _writer(topic: str, cls: type) -> object:
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    from rrmon.sources.dds import domain_id, participant, writer_qos
    from rrmon.sources.ros2_types import dds_topic

    dp = participant(domain_id())
    return DataWriter(dp, Topic(dp, dds_topic(topic), cls), qos=writer_qos(depth=50))


def _reader(topic: str, cls: type) -> object:
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from rrmon.sources.dds import domain_id, participant, reader_qos
    from rrmon.sources.ros2_types import dds_topic

    dp = participant(domain_id())
    return DataReader(dp, Topic(dp, dds_topic(topic), cls), qos=reader_qos("reliable"))


def _dds_image(t: float) -> object:
    from rrmon.sources.ros2_types import Image_, header

    (_t, img) = next(breathing_frames(0.1))
    gray = img[..., 1].copy()
    h, w = gray.shape
    return Image_(header(t, "camera"), h, w, "mono8", 0, w, gray.tobytes())


def test_dds_source_replays_first_frames_and_reports_a_stall(dds_env: dict[str, str]) -> None:
    from rrmon.sources.ros2_types import Image_

    writer = _writer("/cam/mono", Image_)
    src = open_source("ros2:/cam/mono", ros2_transport="dds", ros2_qos="reliable", stall_s=0.5)
    assert src.transport == "dds" and src.msgtype == "sensor_msgs/msg/Image"  # type: ignore[attr-defined]
    matched = writer.get_publication_matched_status  # type: ignore[attr-defined]
    _wait_for(lambda: matched().current_count == 1, 60, "the reader to match")
    for k in range(3):
        writer.write(_dds_image(500.0 + 0.1 * k))  # type: ignore[attr-defined]
    assert src.first_frame(1).t == pytest.approx(500.1)
    events: list[SourceEvent] = []
    src.on_event = events.append  # type: ignore[attr-defined]
    frames = iter(src)
    assert [next(frames).t for _ in range(3)] == pytest.approx([500.0, 500.1, 500.2])
    assert events == []
    resume = threading.Timer(1.0, lambda: writer.write(_dds_image(504.0)))  # type: ignore[attr-defined]
    resume.start()
    assert next(frames).t == pytest.approx(504.0)  # after a silence longer than stall_s
    assert [e.kind for e in events] == ["source_lost", "source_resumed"]
    assert events[0].t == pytest.approx(500.2) and events[1].t == pytest.approx(504.0)
    frames.close()  # type: ignore[attr-defined]
    assert src.warnings == []


def test_dds_source_without_a_publisher_lists_the_image_topics(
    dds_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import rrmon.sources.dds as dds
    from rrmon.sources.ros2_types import Image_, String_

    monkeypatch.setattr(dds, "DISCOVER_S", 1.0)
    _w1, _w2 = _writer("/front/image", Image_), _writer("/chatter", String_)
    with pytest.raises(InputError, match=r"no image topic '/nope'.*image topics present: /front"):
        open_source("ros2:/nope", ros2_transport="dds")
    with pytest.raises(InputError, match="carries std_msgs/msg/String, not an image"):
        open_source("ros2:/chatter", ros2_transport="dds")


def test_dds_publisher_sends_rate_status_and_events(dds_env: dict[str, str]) -> None:
    from rrmon.sinks.ros2 import DdsPublisher, open_publisher
    from rrmon.sources.ros2_types import Float32_, String_

    readers = {
        "rr_bpm": _reader("/robot/rr/rr_bpm", Float32_),
        "status": _reader("/robot/rr/status", String_),
        "events": _reader("/robot/rr/events", String_),
    }
    pub = open_publisher("robot/rr/", "dds")
    assert isinstance(pub, DdsPublisher) and pub.namespace == "/robot/rr"
    for w in (pub._rr, pub._status, pub._events):
        _wait_for(lambda w=w: w.get_publication_matched_status().current_count == 1, 60, "match")
    window = {"kind": "window", "rolling_rr_bpm": None, "t_s": 18.0}
    pub.emit(window)
    pub.emit({**window, "rolling_rr_bpm": 14.25})
    pub.emit({"kind": "event", "event": "source_lost", "t_s": 20.0})
    pub.emit({"kind": "switch", "from": "rgb", "to": "nir"})
    pub.close()

    def take(name: str) -> list:
        return [s.data for s in readers[name].take(N=10)]  # type: ignore[attr-defined]

    rr = take("rr_bpm")
    assert math.isnan(rr[0]) and rr[1:] == [14.25]
    assert [json.loads(s)["kind"] for s in take("status")] == [
        "window",
        "window",
        "event",
        "switch",
    ]
    assert [json.loads(s)["event"] for s in take("events")] == ["source_lost"]


def test_dds_platform_reads_the_robots_imu_and_odometry(dds_env: dict[str, str]) -> None:
    """``--imu-topic`` / ``--odom-topic`` beside a ``ros2:`` camera: the samples arrive
    in the feed the engine reads, timed by their stamps (issue 22)."""
    from test_ros2_types import _dds_imu, _dds_odometry

    from rrmon.motion.platform import platform_check
    from rrmon.sources.platform import open_platform
    from rrmon.sources.ros2_types import Imu_, Odometry_, Vector3_, header

    imu_w, odom_w = _writer("/robot/imu", Imu_), _writer("/robot/odom", Odometry_)
    feed, live = open_platform(["ros2:/cam"], "/robot/imu", "/robot/odom")
    assert live is not None
    try:
        for w in (imu_w, odom_w):
            _wait_for(
                lambda w=w: w.get_publication_matched_status().current_count == 1, 60, "match"
            )
        imu, odom = _dds_imu(), _dds_odometry()  # ω = (0.5, -0.25, 1.5) rad/s, v = 0.8 m/s
        wild = _dds_imu()  # a rate no gyro measures: dropped, counted (issue 33, low items)
        wild.angular_velocity = Vector3_(0.0, 1e200, 0.0)
        wild.header = header(499.99, "imu")
        imu_w.write(wild)  # type: ignore[attr-defined]
        for k in range(50):
            imu.header = header(500.0 + 0.01 * k, "imu")
            imu_w.write(imu)  # type: ignore[attr-defined]
            if k % 5 == 0:
                odom.header = header(500.0 + 0.01 * k, "odom")
                odom_w.write(odom)  # type: ignore[attr-defined]

        def arrived() -> bool:
            s = feed.samples(0.0, 1e9)
            return s.t_rate.size == 50 and s.t_velocity.size == 10

        _wait_for(arrived, 30, "the IMU and odometry samples")
    finally:
        live.close()
    s = feed.samples(500.0, 500.49)
    assert s.t_rate == pytest.approx(500.0 + 0.01 * np.arange(50))
    assert np.all(s.rate == [0.5, -0.25, 1.5]) and np.all(s.velocity == [0.8, 0.0, 0.0])
    c = platform_check(s, 500.0, 500.49, focal_px=500.0, threshold_px=0.32, max_gap_s=1.0)
    assert c is not None and c.moving and c.speed_mps == pytest.approx(0.8)
    assert c.angular_rate_dps == pytest.approx(math.degrees(math.sqrt(0.25 + 0.0625 + 2.25)))
    assert live.warnings == [
        "--imu-topic /robot/imu: 1 samples no robot can measure (beyond 35 rad/s, or not a "
        "number; up to 1e+200 rad/s) were dropped; the others are used"
    ]
    with pytest.raises(InputError, match=r"/robot/odom: not a sensor_msgs/msg/Imu topic.*"
                       r"carries nav_msgs/msg/Odometry.*present: /robot/imu"):  # fmt: skip
        open_platform(["ros2:/cam"], "/robot/odom", None)


def test_transport_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    from rrmon.sources.ros2 import resolve_transport

    monkeypatch.setitem(sys.modules, "rclpy", None)
    assert resolve_transport("auto") == "dds"
    assert resolve_transport("dds") == "dds"
    with pytest.raises(InputError, match="rclpy cannot be imported"):
        resolve_transport("rclpy")
    with pytest.raises(UsageError, match="auto, rclpy, dds"):
        resolve_transport("zenoh")


def test_ros_domain_id_is_read_like_ros2() -> None:
    from rrmon.sources.dds import domain_id

    assert domain_id({}) == 0 and domain_id({"ROS_DOMAIN_ID": ""}) == 0
    assert domain_id({"ROS_DOMAIN_ID": " 42 "}) == 42
    for bad in ("-1", "233", "one"):
        with pytest.raises(UsageError, match="ROS_DOMAIN_ID"):
            domain_id({"ROS_DOMAIN_ID": bad})


def test_ros2_options_need_a_ros2_input(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam": ("mono8", breathing_frames(1.0))})
    with pytest.raises(UsageError, match="--ros2-qos applies to ros2: inputs"):
        _run(str(bag), "--roi", ROI, "--ros2-qos", "reliable", "-q")
    with pytest.raises(UsageError, match="--ros2-transport applies"):
        _run(str(bag), "--roi", ROI, "--ros2-transport", "dds", "-q")
    with pytest.raises(UsageError, match="sensor_data, reliable"):
        open_source("ros2:/cam", ros2_transport="dds", ros2_qos="fast")


def test_monitor_on_a_bag_publishes_over_dds_with_a_namespace(
    tmp_path: Path, dds_env: dict[str, str]
) -> None:
    from rrmon.sources.ros2_types import Float32_

    rr = _reader("/ward/rr_bpm", Float32_)
    bag = write_bag(tmp_path / "bag", {"/cam": ("mono8", breathing_frames(19.0))})
    out = _run(
        str(bag), "--roi", ROI, "--ros-namespace", "/ward", "--ros2-transport", "dds",
        "--jsonl", str(tmp_path / "u.jsonl"), "--json", str(tmp_path / "r.json"),
    )  # fmt: skip
    assert "[ROS 2 via dds]" in " ".join(out.split())  # the table title, wrapped
    (update,) = _records(tmp_path / "u.jsonl")
    # the reader matched the writer while the bag was read; the writer waited for its ack
    assert [s.data for s in rr.take(N=10)] == pytest.approx([update["rolling_rr_bpm"]])  # type: ignore[attr-defined]
    section = json.loads((tmp_path / "r.json").read_text())["ros2"]
    assert section == {
        "transport": "dds",
        "domain_id": int(dds_env["ROS_DOMAIN_ID"]),
        "subscribed": [],
        "qos": None,
        "published": ["/ward/rr_bpm", "/ward/status", "/ward/events"],
    }


# ----------------------------------------------------------------- casualty location, live


def _fix(t: float, lat: float, status: int = 0) -> object:
    from rrmon.sources.ros2_types import NavSatFix_, NavSatStatus_, header

    return NavSatFix_(header(t, "gps"), NavSatStatus_(status, 1), lat, 11.5, 520.0, [0.0] * 9, 0)


def _camera_info(t: float) -> object:
    from rrmon.sources.ros2_types import CameraInfo_, RegionOfInterest_, header

    k = [457.0, 0.0, 320.0, 0.0, 457.0, 180.0, 0.0, 0.0, 1.0]
    return CameraInfo_(
        header(t, "cam"), 360, 640, "plumb_bob", [0.0] * 5, k, [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
        [0.0] * 12, 0, 0, RegionOfInterest_(0, 0, 0, 0, False),
    )  # fmt: skip


def test_live_fixes_and_intrinsics_over_dds_skip_no_fix_and_nan(
    dds_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import rrmon.sources.dds as dds
    from rrmon.sources.dds import DdsGeo
    from rrmon.sources.ros2_types import CameraInfo_, NavSatFix_

    fixes, infos = _writer("/gps/fix", NavSatFix_), _writer("/cam/camera_info", CameraInfo_)
    geo = DdsGeo("/gps/fix", "/cam/camera_info", "reliable")
    try:
        for w in (fixes, infos):
            matched = w.get_publication_matched_status  # type: ignore[attr-defined]
            _wait_for(lambda m=matched: m().current_count == 1, 60, "the readers to match")
        fixes.write(_fix(100.0, 48.1))  # type: ignore[attr-defined]
        _wait_for(lambda: geo.live.received == 1, 30, "the first fix")
        assert geo.live.geo() is None  # no intrinsics yet: nobody can be placed
        infos.write(_camera_info(100.0))  # type: ignore[attr-defined]
        fixes.write(_fix(102.0, 0.0, status=-1))  # type: ignore[attr-defined]  # NO_FIX
        fixes.write(_fix(104.0, math.nan))  # type: ignore[attr-defined]
        fixes.write(_fix(106.0, 48.2))  # type: ignore[attr-defined]
        _wait_for(lambda: geo.live.received == 2 and geo.live.ignored == 2, 30, "the fixes")
        _wait_for(lambda: geo.live.geo() is not None, 30, "the CameraInfo")
        g = geo.live.geo()
        assert g is not None and g.intrinsics == (457.0, 457.0, 320.0, 180.0)
        assert [f.lat for _t, f in g.fixes] == [48.1, 48.2]
        assert g.fix_at(103.0).lat == g.fix_at(105.9).lat == 48.1  # type: ignore[union-attr]
        assert g.fix_at(106.0).lat == 48.2 and g.fix_at(99.0) is None  # type: ignore[union-attr]
        assert g.fix_at(116.5) is None  # older than 10 s: where the robot was
        assert geo.warnings() == [  # refused, and said (issue 33, item 12)
            "--fix-topic /gps/fix: 2 fixes not used (1 NaN or infinite, 1 without a fix (NO_FIX))"
        ]
    finally:
        geo.close()
    monkeypatch.setattr(dds, "DISCOVER_S", 1.0)
    with pytest.raises(InputError, match=r"--fix-topic /fix: no .*NavSatFix topics present: /gps"):
        DdsGeo("/fix", "/cam/camera_info")
    with pytest.raises(
        InputError, match=r"--camera-info-topic /gps/fix: .*\(it carries sensor_msgs/msg/Nav"
    ):
        DdsGeo("/gps/fix", "/gps/fix")


@pytest.fixture(scope="module")
def located_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One simulated person standing 4 m north, 40 s: NavSatFix without a fix or NaN
    until 32 s (status -1 at 0, 0; NaN with status 0), then a fix every 2 s; CameraInfo."""
    import av
    from test_casualty_report import _geo_bag

    tmp = tmp_path_factory.mktemp("located")
    video = tmp / "one.mp4"
    sim = [sys.executable, "-m", "rrmon", "simulate", str(video), "--distance", "4"]
    sim += ["--resolution", "640x360", "--fps", "10", "--duration", "40"]
    subprocess.run([*sim, "--breathing", "steady:15"], check=True, capture_output=True, timeout=600)
    with av.open(str(video)) as container:
        frames = [(1000.0 + i / 10, f.to_ndarray(format="rgb24"))
                  for i, f in enumerate(container.decode(video=0))]  # fmt: skip
    nan = math.nan
    fixes = [
        (1000.0 + s, 0.0, 0.0, 0.0, -1) if s % 4 else (1000.0 + s, nan, nan, nan, 0)
        for s in range(0, 33, 2)
    ]
    fixes += [(1000.0 + s, 48.1, 11.5, 520.0, 0) for s in range(34, 41, 2)]
    return _geo_bag(tmp / "bag", frames, fixes)


@pytest.mark.slow
def test_monitor_places_casualties_from_live_fix_and_camera_info_topics(
    tmp_path: Path, dds_env: dict[str, str], procs: list[subprocess.Popen], located_bag: Path
) -> None:
    from test_casualty_report import GEO, _north_east

    from rrmon.triage.casualty import report_errors

    image = "/cam/image_raw/compressed"
    camera = subprocess.Popen(
        [sys.executable, str(PEER), "publish", str(located_bag), image, "/gps/fix",
         "/cam/camera_info", "--reliable"],
        env=dds_env, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    procs.append(camera)
    live, lines = tmp_path / "live.jsonl", tmp_path / "live_reports.jsonl"
    monitor = subprocess.Popen(
        [sys.executable, "-m", "rrmon", "monitor", f"ros2:{image}", "--ros2-transport", "dds",
         "--ros2-qos", "reliable", "--stall", "1.5", "-q", "--jsonl", str(live),
         "--casualty-reports", str(lines), "--json", str(tmp_path / "live.json"), *GEO,
         "--casualty-format", "scorer"],
        # a mission of its own: the bag read beside it numbers its casualty from 1 too
        env=dds_env | {"XDG_STATE_HOME": str(tmp_path / "live-state")},
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    procs.append(monitor)
    # the same bag read directly, while the robot publishes it live
    bag_lines = tmp_path / "bag_reports.jsonl"
    _run(str(located_bag), "-q", "--casualty-reports", str(bag_lines), *GEO,
         "--casualty-format", "scorer")  # fmt: skip
    expected = _lines(bag_lines)
    assert camera.wait(timeout=120) == 0
    _wait_for(lambda: any(r.get("event") == "source_lost" for r in _lines(live)), 60, "loss")
    monitor.send_signal(signal.SIGINT)
    assert monitor.wait(timeout=60) == 0

    reports = _lines(lines)
    assert reports == expected  # the bag's reports: the same fixes, boxes and times
    # (the scorer layout: its times are the session's, not ages that grow while it runs)
    assert len(reports) == 2 and all(report_errors(r) == [] for r in reports)
    # before 32 s only NO_FIX (at 0, 0) and NaN fixes came: no location, never 0, 0 or NaN
    assert "location" not in reports[0] and reports[0]["assessment_time"] < 34.0
    north, east = _north_east(reports[1])
    assert north == pytest.approx(4.0, rel=0.3) and abs(east) < 1.0
    assert reports[1]["location"]["alt"] == 520.0
    report = json.loads((tmp_path / "live.json").read_text())
    assert report["ros2"]["subscribed"] == [image, "/gps/fix", "/cam/camera_info"]
    # the fixes left out are said, not silent (issue 33, item 12)
    (note,) = report["warnings"]
    assert note.startswith("--fix-topic /gps/fix: 17 fixes not used (9 NaN or infinite, 8 ")


def test_live_fix_topics_need_the_dds_transport(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from test_casualty_report import GEO

    import rrmon.sources.ros2 as ros2

    out = ["--casualty-reports", str(tmp_path / "r.jsonl")]
    with pytest.raises(UsageError, match="go together"):
        _run("ros2:/cam", *out, "--fix-topic", "/gps/fix")
    with pytest.raises(UsageError, match="not with --location"):
        _run("ros2:/cam", *out, *GEO, "--location", "48.1,11.5")
    monkeypatch.setattr(ros2, "resolve_transport", lambda choice: "rclpy")  # a sourced ROS 2
    with pytest.raises(UsageError, match="needs --ros2-transport dds"):
        _run("ros2:/cam", *out, *GEO)
