"""Casualty reports: the challenge's two layouts, their schemas, time_ago, --location,
the report options, and end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rrmon.errors import UsageError
from rrmon.triage.casualty import (
    EARTH_RADIUS_M,
    Location,
    ReportLayout,
    casualty_report,
    finish_report,
    locate_casualty,
    parse_location,
    report_errors,
    report_layout,
    reports_from,
    systems_report,
    validate_report,
)

FULL = {
    "casualty_id": 3,
    "drone_id": 1,
    "observation_start": 10.0,
    "observation_end": 70.0,
    "assessment_time": 70.0,
    "location": {"lat": 48.1, "lon": 11.5, "alt": 520.0},
    "vitals": {"respiration_rate": 14},
    "injuries": {"respiratory_distress": False},
}


def test_a_full_scorer_report_fits_its_schema_and_the_scorers_field_names() -> None:
    assert report_errors(FULL) == []
    # the DTC scorer's top-level names (triage_scorer/schemas/schema.json), no others
    scorer = {"observation_start", "observation_end", "assessment_time", "casualty_id"}
    scorer |= {"drone_id", "location", "vitals", "injuries"}
    assert set(FULL) <= scorer


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"vitals": {"respiration_rate": 14.5}}, "vitals/respiration_rate"),  # an integer
        ({"vitals": {"respiration_rate": -1}}, "vitals/respiration_rate"),
        ({"injuries": {"respiratory_distress": 1}}, "injuries/respiratory_distress"),
        ({"location": {"lat": 91.0, "lon": 0.0}}, "location/lat"),
        ({"casualty_id": "a"}, "casualty_id"),
        ({"team": "x"}, "(report)"),  # closed, as the scorer's is
        ({"vitals": {"respiration_rate": 14, "confidence": 0.9}}, "vitals"),
    ],
)
def test_the_schema_rejects_what_the_scorer_would(change: dict, where: str) -> None:
    errors = report_errors(FULL | change)
    assert errors and errors[0].startswith(where)
    with pytest.raises(AssertionError):
        validate_report(FULL | change)


def test_a_report_needs_a_vital_or_an_injury() -> None:
    bare = {k: FULL[k] for k in ("casualty_id", "observation_start", "observation_end")}
    assert report_errors(bare | {"assessment_time": 1.0})


def test_what_was_not_assessed_is_left_out() -> None:
    r = casualty_report(5, rr_bpm=None, t_s=40.0, observed_from_s=None, distress=True)
    assert r == {
        "casualty_id": 5,
        "observation_start": 40.0,
        "observation_end": 40.0,
        "assessment_time": 40.0,
        "injuries": {"respiratory_distress": True},
    }
    r = casualty_report(5, rr_bpm=31.5, t_s=90.0, observed_from_s=30.0, distress=None)
    assert r is not None and "injuries" not in r and r["vitals"] == {"respiration_rate": 32}
    assert "location" not in r and "drone_id" not in r
    assert validate_report(r) is r


def test_reports_from_an_analysis_report() -> None:
    minute = {"t_s": 70.0, "observed_from_s": 10.0}
    people = [
        {"id": 1, "rr_60s_bpm": 16.2, "rr_60s": minute, "respiratory_distress": False},
        {"id": 4, "rr_60s_bpm": None, "rr_60s": minute, "respiratory_distress": None},
        {"id": 7, "rr_60s_bpm": 6.0, "rr_60s": minute, "respiratory_distress": True},
    ]
    scorer = ReportLayout("scorer", system="2")
    out = reports_from({"people": people}, layout=scorer, location=Location(1.0, 2.0, 3.0))
    assert [r["casualty_id"] for r in out] == [1, 7]  # 4 was not assessed
    assert out[0]["location"] == {"lat": 1.0, "lon": 2.0, "alt": 3.0}
    assert out[0]["drone_id"] == 2 and out[1]["injuries"] == {"respiratory_distress": True}
    single = {"rr_60s_bpm": 12.0, "rr_60s": minute, "respiratory_distress": False}
    assert [r["casualty_id"] for r in reports_from(single)] == [0]
    assert reports_from({"people": []}) == []
    nobody = {"rr_60s_bpm": None, "rr_60s": None, "respiratory_distress": None}
    assert reports_from(nobody) == []


def test_an_uncertain_rate_is_never_a_casualtys_rate() -> None:
    """Issue 31, item 3: an ``uncertain`` minute keeps its rate in the report, not in a
    casualty report; the distress verdict still goes."""
    minute = {"t_s": 70.0, "observed_from_s": 10.0}
    entry = {"rr_60s_status": "uncertain", "rr_60s_bpm": 16.2, "rr_60s": minute,
             "respiratory_distress": False}  # fmt: skip
    (report,) = reports_from(entry)
    assert "rr" not in report and report["respiratory_distress"] == 0
    (report,) = reports_from({**entry, "rr_60s_status": "ok"})
    assert report["rr"]["value"] == 16
    assert reports_from({**entry, "respiratory_distress": None}) == []


# ----------------------------------------------------------------- the systems layout

SYSTEMS = {
    "casualty_id": 3,
    "team": "ARA",
    "system": "uav-2",
    "rr": {"value": 14, "time_ago": 12.5},
    "respiratory_distress": 0,
    "location": {"latitude": 48.1, "longitude": 11.5, "time_ago": 14.0},
}


def test_a_systems_report_with_every_field_is_the_known_answer() -> None:
    draft = systems_report(
        3,
        rr_bpm=13.5,  # halves round up
        distress=False,
        location=Location(48.1, 11.5, 520.0, age_s=1.5),  # fixed 1.5 s before the minute's end
        assessed_at=1000.0,
        team="ARA",
        system="uav-2",
    )
    assert draft is not None
    assert finish_report(draft, now=1012.5) == SYSTEMS
    assert report_errors(SYSTEMS) == []


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"rr": {"value": 14.5, "time_ago": 1.0}}, "rr/value"),  # an integer
        ({"rr": {"value": 14}}, "rr"),  # how long ago it was assessed is part of it
        ({"rr": {"value": 14, "time_ago": -0.5}}, "rr/time_ago"),
        ({"respiratory_distress": True}, "respiratory_distress"),  # 0/1, not a boolean
        ({"respiratory_distress": 2}, "respiratory_distress"),
        ({"location": {"lat": 48.1, "lon": 11.5, "time_ago": 1.0}}, "location"),
        ({"location": {"latitude": 91.0, "longitude": 0.0, "time_ago": 1.0}}, "location/latitude"),
        ({"drone_id": 1}, "(report)"),  # closed: the scorer's fields are not the systems'
        ({"team": ""}, "team"),
        ({"casualty_id": -1}, "casualty_id"),
    ],
)
def test_the_systems_schema_rejects_what_the_field_list_does_not_allow(
    change: dict, where: str
) -> None:
    errors = report_errors(SYSTEMS | change)
    assert errors and errors[0].startswith(where), errors
    with pytest.raises(AssertionError):
        validate_report(SYSTEMS | change)


def test_a_systems_report_leaves_out_what_was_not_assessed() -> None:
    r = systems_report(5, rr_bpm=None, distress=True, location=None, assessed_at=40.0)
    assert r is not None and finish_report(r, now=40.0) == {
        "casualty_id": 5,
        "respiratory_distress": 1,
    }
    r = systems_report(5, rr_bpm=31.5, distress=None, location=None, assessed_at=40.0)
    assert r is not None and finish_report(r, now=41.0) == {
        "casualty_id": 5,
        "rr": {"value": 32, "time_ago": 1.0},
    }
    assert systems_report(5, rr_bpm=None, distress=None, location=None, assessed_at=1.0) is None
    assert report_errors({"casualty_id": 5}) and report_errors({"rr": SYSTEMS["rr"]})


def test_time_ago_is_never_negative_and_grows_as_the_same_report_is_written_later() -> None:
    draft = systems_report(
        1, rr_bpm=18.0, distress=False, location=Location(1.0, 2.0, age_s=4.0), assessed_at=1e9
    )
    assert draft is not None
    ages = [finish_report(draft, now=1e9 + dt) for dt in (-2.0, 0.0, 10.0, 70.25)]
    assert [r["rr"]["time_ago"] for r in ages] == [0.0, 0.0, 10.0, 70.25]
    assert [r["location"]["time_ago"] for r in ages] == [2.0, 4.0, 14.0, 74.25]
    assert draft["rr"] == {"value": 18, "assessed_at": 1e9}  # the draft is left as it was
    # reports_from: the wall clock from the source's clock when it is one, else when made
    entry = {"rr_60s_bpm": 12.0, "rr_60s": {"t_s": 70.0}, "respiratory_distress": None}
    (r,) = reports_from(entry, source_t0=1.7e9, now=1.7e9 + 100.0)
    assert r == {"casualty_id": 0, "rr": {"value": 12, "time_ago": 30.0}}
    (r,) = reports_from(entry, source_t0=0.0, made_at=500.0, now=508.0)
    assert r["rr"]["time_ago"] == 8.0
    # a fixed --location has no age: it is as old as the assessment
    (r,) = reports_from(entry, location=Location(48.1, 11.5), source_t0=1.7e9, now=1.7e9 + 75)
    assert r["location"] == {"latitude": 48.1, "longitude": 11.5, "time_ago": 5.0}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("xml", None, None), "--casualty-format 'xml': expected systems or scorer"),
        (("scorer", "ARA", None), "--team: the scorer layout has no team field"),
        (("scorer", None, "uav"), "--system 'uav': the scorer layout's drone_id is a whole"),
        ((None, " ", None), "--team: expected a name"),
    ],
)
def test_report_options_that_do_not_fit_are_usage_errors(args: tuple, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        report_layout(*args, reporting=True, to="--casualty-report")
    assert report_layout(None, None, None, reporting=False, to="x") == ReportLayout()
    assert report_layout("scorer", None, "7", reporting=True, to="x").system == "7"


@pytest.mark.parametrize(
    ("command", "args", "message"),
    [
        ("analyze", ["--team", "ARA"], "apply to --casualty-report"),
        ("analyze", ["--casualty-report", "r.json", "--casualty-format", "xml"], "'xml'"),
        ("monitor", ["--casualty-format", "scorer"], "apply to --casualty-reports or"),
        ("monitor", ["--casualty-reports", "r.jsonl", "--casualty-format", "scorer", "--team", "A"],
         "no team field"),
    ],
)  # fmt: skip
def test_report_options_errors_exit_2_with_one_line(
    tmp_path: Path, command: str, args: list[str], message: str
) -> None:
    (tmp_path / "v.mp4").write_bytes(b"")
    cmd = [sys.executable, "-m", "rrmon", command, "v.mp4", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in lines[0]
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "r.jsonl").exists()


@pytest.mark.parametrize("text", ["48.1", "a,b", "91,0", "0,181", "1,2,3,4", "nan,1"])
def test_bad_locations_are_usage_errors(text: str) -> None:
    with pytest.raises(UsageError, match="--location"):
        parse_location(text)


def test_locating_a_casualty_from_the_fix_heading_and_size() -> None:
    cam = (600.0, 600.0, 320.0, 180.0)
    # 1.7 m tall at 204 px: 5 m ahead; the camera looks east
    loc, rng = locate_casualty(Location(10.0, 20.0, 5.0), 90.0, cam, (300, 0, 340, 204))
    assert rng == pytest.approx(5.0)
    east = math.radians(loc.lon - 20.0) * EARTH_RADIUS_M * math.cos(math.radians(10.0))
    assert east == pytest.approx(5.0, abs=0.01) and loc.lat == pytest.approx(10.0, abs=1e-7)
    assert loc.alt == 5.0
    # 45 degrees to the right of a north-looking axis; lying: the shoulder width
    loc, rng = locate_casualty(Location(0.0, 0.0), 0.0, cam, (880, 0, 960, 30), upright=False)
    assert rng == pytest.approx(600 * 0.4 / 80 * math.sqrt(2))
    north = math.radians(loc.lat) * EARTH_RADIUS_M
    east = math.radians(loc.lon) * EARTH_RADIUS_M
    assert north == pytest.approx(3.0, abs=0.01) and east == pytest.approx(3.0, abs=0.01)


@pytest.mark.slow
def test_three_simulated_casualties_give_three_valid_reports(tmp_path: Path) -> None:
    video = tmp_path / "three.mp4"
    sim = [sys.executable, "-m", "rrmon", "simulate", str(video), "--people", "3"]
    sim += ["--resolution", "640x360", "--fps", "10", "--duration", "70"]
    subprocess.run(sim, check=True, capture_output=True, timeout=600)
    out = tmp_path / "reports.json"
    cmd = [sys.executable, "-m", "rrmon", "analyze", str(video), "--people", "all", "-q"]
    cmd += ["--casualty-report", str(out), "--location", "48.1,11.5,520", "--system", "2"]
    cmd += ["--casualty-format", "scorer", "--platform", "dtc"]  # the challenge's 3 BPM
    cmd += ["--json", str(tmp_path / "report.json")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    reports = json.loads(out.read_text())
    assert len(reports) == 3 and all(report_errors(r) == [] for r in reports)
    assert len({r["casualty_id"] for r in reports}) == 3
    assert all(r["drone_id"] == 2 and r["location"]["alt"] == 520.0 for r in reports)
    truth = json.loads(video.with_suffix(".json").read_text())
    analysis = json.loads((tmp_path / "report.json").read_text())
    for person, report in zip(analysis["people"], reports, strict=True):
        assert report["vitals"]["respiration_rate"] == round(person["rr_60s_bpm"])
    # each reported rate within the scorer's 3 BPM of some person's true 60 s mean
    t = int(reports[0]["assessment_time"])
    means = [sum(p["truth"]["rate_bpm"][t - 60 : t]) / 60 for p in truth["people"]]
    for r in reports:
        assert min(abs(r["vitals"]["respiration_rate"] - m) for m in means) < 3


def _geo_bag(
    path: Path, frames=(), fixes=((1000.0, 48.1, 11.5, 520.0, 0),), infos=((457.0, 640),)
) -> Path:
    """A rosbag2 with NavSatFix ``fixes`` (stamp, lat, lon, alt, status), CameraInfos
    (``infos``: fx = fy, width; 360 px tall, centred) and jpeg ``frames`` (t, rgb) on
    /cam/image_raw/compressed."""
    import cv2
    from rosbags.rosbag2 import StoragePlugin, Writer
    from test_live_data import TYPESTORE, _stamp

    T = TYPESTORE.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        fix_c = writer.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=TYPESTORE)
        info_c = writer.add_connection(
            "/cam/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TYPESTORE
        )
        img_c = writer.add_connection(
            "/cam/image_raw/compressed", "sensor_msgs/msg/CompressedImage", typestore=TYPESTORE
        )
        for t, lat, lon, alt, status in fixes:
            msg = T["sensor_msgs/msg/NavSatFix"](
                T["std_msgs/msg/Header"](stamp=_stamp(t), frame_id="gps"),
                T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
                lat, lon, alt, np.zeros(9), 0,
            )  # fmt: skip
            writer.write(fix_c, int(t * 1e9), TYPESTORE.serialize_cdr(msg, msg.__msgtype__))
        for i, (f, width) in enumerate(infos):
            k = np.array([f, 0, 320.0, 0, f, 180.0, 0, 0, 1.0])
            roi = T["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
            info = T["sensor_msgs/msg/CameraInfo"](
                T["std_msgs/msg/Header"](stamp=_stamp(1000.0 + i), frame_id="cam"),
                360, width, "plumb_bob", np.zeros(5), k, np.eye(3).ravel(), np.zeros(12), 0, 0,
                roi,
            )  # fmt: skip
            raw = TYPESTORE.serialize_cdr(info, info.__msgtype__)
            writer.write(info_c, int((1000.0 + i) * 1e9), raw)
        for t, rgb in frames:
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            msg = T["sensor_msgs/msg/CompressedImage"](
                T["std_msgs/msg/Header"](stamp=_stamp(t), frame_id="cam"), "jpeg",
                np.frombuffer(jpg.tobytes(), np.uint8),
            )  # fmt: skip
            writer.write(img_c, int(t * 1e9), TYPESTORE.serialize_cdr(msg, msg.__msgtype__))
    return path


def test_fixes_and_intrinsics_from_a_bag(tmp_path: Path) -> None:
    from rrmon.errors import InputError
    from rrmon.sources.navsat import locate_people, read_geo

    fixes = [
        (1000.0, 48.1, 11.5, 520.0, 0),
        (1005.0, 0.0, 0.0, 0.0, -1),
        (1010.0, 48.2, 11.5, 521.0, 0),
    ]
    bag = _geo_bag(tmp_path / "geo", fixes=fixes)
    geo = read_geo(bag, "/gps/fix", "/cam/camera_info")
    assert geo.intrinsics == (457.0, 457.0, 320.0, 180.0)
    assert [f.lat for _, f in geo.fixes] == [48.1, 48.2]  # the one without a fix is left out
    assert geo.fix_at(1007.0).lat == 48.1 and geo.fix_at(1015.0).alt == 521.0
    assert geo.fix_at(999.0) is None and geo.fix_at(1030.0) is None  # none yet, too old
    # a standing person 1.7 m tall at 194 px in the middle: 4 m along a heading of 90 deg
    where = locate_people(geo, 90.0, {1: (300, 10, 340, 204), 2: (0, 0, 9, 9)}, {1: 1012.0})
    assert set(where) == {1}  # casualty 2 has no assessment time: no location
    east = math.radians(where[1].lon - 11.5) * EARTH_RADIUS_M * math.cos(math.radians(48.2))
    assert east == pytest.approx(457 * 1.7 / 194, rel=1e-3) and where[1].alt == 521.0
    with pytest.raises(InputError, match="--fix-topic /nope"):
        read_geo(bag, "/nope", "/cam/camera_info")
    with pytest.raises(InputError, match="--camera-info-topic /gps/fix"):
        read_geo(bag, "/gps/fix", "/gps/fix")


def test_fixes_off_the_globe_are_refused_and_every_refusal_is_said(tmp_path: Path) -> None:
    """Issue 33, items 3 and 12: latitude 95 crashed the report (AssertionError, exit 4);
    NaN, infinite and NO_FIX fixes were left out silently."""
    from rrmon.sources.navsat import locate_people, read_geo

    fixes = [
        (1000.0, 95.0, 11.5, 520.0, 0),  # off the globe
        (1001.0, 48.1, 200.0, 520.0, 0),
        (1002.0, math.nan, 11.5, 520.0, 0),
        (1003.0, 48.1, math.inf, 520.0, 0),
        (1004.0, 0.0, 0.0, 0.0, -1),  # NO_FIX
    ]
    geo = read_geo(_geo_bag(tmp_path / "geo", fixes=fixes), "/gps/fix", "/cam/camera_info")
    assert geo.fixes == ()  # none used
    (note,) = geo.warnings
    assert "5 fixes not used" in note and "2 off the globe" in note
    assert "2 NaN or infinite" in note and "1 without a fix (NO_FIX)" in note
    assert locate_people(geo, 0.0, {1: (300, 10, 340, 204)}, {1: 1004.5}) == {}
    # and were one placed off the schema anyway, the report leaves it out, no crash
    report = {"rr_60s_bpm": 14.0, "respiratory_distress": False, "rr_60s": {"t_s": 30.0}}
    assert reports_from(report, located={0: Location(95.0, 11.5)}) == []


def test_live_fixes_off_the_globe_are_counted() -> None:
    from types import SimpleNamespace as M

    from rrmon.sources.navsat import LiveGeo

    live = LiveGeo()
    for lat, status in ((95.0, 0), (math.nan, 0), (48.1, -1), (48.1, 0)):
        live.offer_fix(
            M(status=M(status=status), latitude=lat, longitude=11.5, altitude=5.0,
              header=M(stamp=M(sec=1000, nanosec=0)))
        )  # fmt: skip
    (note,) = live.warnings("/gps/fix", "/cam/camera_info")[:1]
    assert "3 fixes not used" in note and "1 off the globe" in note


@pytest.mark.parametrize(
    ("fx", "width", "why"),
    [
        (1e12, 640, "horizontal field of view"),  # the casualty 11,000 km away
        (1e-3, 640, "horizontal field of view"),  # the casualty on the robot
        (457.0, 0, "0 × 360"),  # no image size: K cannot be checked
    ],
)
def test_intrinsics_no_camera_has_are_refused_with_the_reason(
    tmp_path: Path, fx: float, width: int, why: str
) -> None:
    """Issue 33, item 4: fx = fy = 1e12 moved the casualty 11,000 km, with exit 0."""
    from rrmon.errors import InputError
    from rrmon.sources.navsat import read_geo

    bag = _geo_bag(tmp_path / "geo", infos=((fx, width),))
    with pytest.raises(InputError, match=why):
        read_geo(bag, "/gps/fix", "/cam/camera_info")
    # a later CameraInfo that fits is taken, and the refused one is said
    good = _geo_bag(tmp_path / "good", infos=((fx, width), (457.0, 640)))
    geo = read_geo(good, "/gps/fix", "/cam/camera_info")
    assert geo.intrinsics[0] == 457.0 and any(why in w for w in geo.warnings)


def test_a_range_past_the_plausible_gives_no_location(tmp_path: Path) -> None:
    from rrmon.sources.navsat import locate_people, read_geo
    from rrmon.triage.casualty import MAX_RANGE_M

    geo = read_geo(_geo_bag(tmp_path / "geo"), "/gps/fix", "/cam/camera_info")
    tall = 457.0 * 1.7 / (MAX_RANGE_M * 0.9)  # the box of a person just inside the range
    near = locate_people(geo, 0.0, {1: (300, 10, 310, 10 + tall)}, {1: 1001.0})
    far = locate_people(geo, 0.0, {1: (300, 10, 301, 10 + tall / 2)}, {1: 1001.0})
    assert set(near) == {1} and far == {}


def test_fix_topic_on_a_video_is_a_usage_error(tmp_path: Path) -> None:
    """Issue 33, item 13: ``--fix-topic`` on an MP4 was an internal error (exit 4)."""
    from rrmon.sources.navsat import read_geo

    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\x00" * 64)
    with pytest.raises(UsageError, match="read a ROS bag SOURCE"):
        read_geo(video, "/gps/fix", "/cam/camera_info")
    proc = subprocess.run(
        [sys.executable, "-m", "rrmon", "analyze", str(video), "--casualty-report",
         str(tmp_path / "r.json"), *GEO],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "ROS bag" in proc.stderr and "Traceback" not in proc.stderr


def test_fix_topic_options_go_together(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "rrmon", "analyze", str(tmp_path / "x.mcap"), "--fix-topic", "/f"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "go together" in proc.stderr


@pytest.fixture(scope="module")
def located_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of one simulated person standing 4 m away, fixes every 2 s, CameraInfo."""
    import av

    tmp = tmp_path_factory.mktemp("located")
    video = tmp / "one.mp4"
    sim = [sys.executable, "-m", "rrmon", "simulate", str(video), "--distance", "4"]
    sim += [
        "--resolution",
        "640x360",
        "--fps",
        "10",
        "--duration",
        "40",
        "--breathing",
        "steady:15",
    ]
    subprocess.run(sim, check=True, capture_output=True, timeout=600)
    with av.open(str(video)) as container:
        frames = [(1000.0 + i / 10, f.to_ndarray(format="rgb24"))
                  for i, f in enumerate(container.decode(video=0))]  # fmt: skip
    fixes = [(1000.0 + s, 48.1, 11.5, 520.0, 0) for s in range(0, 41, 2)]
    return _geo_bag(tmp / "bag", frames, fixes)


GEO = ["--fix-topic", "/gps/fix", "--camera-info-topic", "/cam/camera_info", "--heading", "0"]


def _north_east(report: dict) -> tuple[float, float]:
    """Where ``report`` (either layout) places the casualty from the bag's fix, metres."""
    loc = report["location"]
    lat, lon = loc.get("latitude", loc.get("lat")), loc.get("longitude", loc.get("lon"))
    north = math.radians(lat - 48.1) * EARTH_RADIUS_M
    east = math.radians(lon - 11.5) * EARTH_RADIUS_M * math.cos(0.8395)
    return north, east


@pytest.mark.slow
def test_a_bag_with_a_fix_places_the_casualty(
    tmp_path: Path, located_bag: Path, every_rate_ok: str
) -> None:
    out = tmp_path / "reports.json"
    cmd = [sys.executable, "-m", "rrmon", "analyze", str(located_bag), "-q"]
    cmd += ["--casualty-report", str(out), *GEO, "--config", every_rate_ok]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    (report,) = json.loads(out.read_text())
    assert report["casualty_id"] == 0 and report_errors(report) == []
    north, east = _north_east(report)
    print(f"placed {north:.2f} m north, {east:.2f} m east; simulated 4 m north")
    assert north == pytest.approx(4.0, rel=0.3) and abs(east) < 1.0
    # the fix (every 2 s) is at most 2 s older than the assessment it placed
    fix_age = report["location"]["time_ago"] - report["rr"]["time_ago"]
    assert 0.0 <= fix_age < 2.0 + 1e-3 and report["rr"]["time_ago"] >= 0.0


@pytest.mark.slow
def test_the_monitor_places_the_casualty_from_the_bag(tmp_path: Path, located_bag: Path) -> None:
    out = tmp_path / "reports.jsonl"
    cmd = [sys.executable, "-m", "rrmon", "monitor", str(located_bag), "-q"]
    cmd += ["--casualty-reports", str(out), *GEO]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    reports = [json.loads(line) for line in out.read_text().splitlines()]
    assert reports and all(report_errors(r) == [] and "location" in r for r in reports)
    for r in reports:
        north, east = _north_east(r)
        assert north == pytest.approx(4.0, rel=0.3) and abs(east) < 1.0


# ----------------------------------------------------------------- heart rate (issue 32)


def test_the_heart_rate_is_reported_only_where_it_was_measured() -> None:
    minute = {"t_s": 70.0, "observed_from_s": 10.0}
    measured = {"rr_60s_bpm": 16.2, "rr_60s": minute, "respiratory_distress": False,
                "hr_10s_bpm": 71.5, "hr_end_s": 66.0}  # fmt: skip
    unmeasured = measured | {"hr_10s_bpm": None, "hr_bpm": None, "hr_reason": "sqi"}
    [systems] = reports_from(measured, now=1000.0)
    assert systems["hr"] == {"value": 72, "time_ago": 4.0}  # 4 s before the minute's end
    assert "hr" not in reports_from(unmeasured, now=1000.0)[0]
    assert "hr" not in reports_from({k: v for k, v in measured.items() if "hr" not in k})[0]
    scorer = ReportLayout("scorer")
    [r] = reports_from(measured, layout=scorer)
    assert r["vitals"] == {"respiration_rate": 16, "heart_rate": 72}
    [r] = reports_from(unmeasured, layout=scorer)
    assert r["vitals"] == {"respiration_rate": 16}
    assert validate_report(r) is r


def test_a_heart_rate_alone_makes_a_report_in_either_layout() -> None:
    only = {"rr_60s_bpm": None, "rr_60s": None, "respiratory_distress": None,
            "hr_10s_bpm": 58.0, "hr_end_s": 20.0}  # fmt: skip
    [systems] = reports_from(only, now=10.0)
    assert systems == {"casualty_id": 0, "hr": {"value": 58, "time_ago": 0.0}}
    [scorer] = reports_from(only, layout=ReportLayout("scorer"))
    assert scorer["vitals"] == {"heart_rate": 58}
    assert report_errors(scorer | {"vitals": {}})  # an empty vitals block is refused
    assert report_errors(systems | {"hr": {"value": 58}})  # hr carries its age


def test_the_monitor_reports_the_heart_rate_when_it_changes() -> None:
    from rrmon.sinks.casualty import CasualtyReporter

    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(finish_report(report))

        def close(self) -> None: ...

    rep = CasualtyReporter([Keep()])
    base = {"kind": "window", "person_id": 1, "rr_60s_bpm": 15.0, "respiratory_distress": False}
    for t, hr in ((30.0, None), (35.0, 72.2), (40.0, 71.9), (45.0, 80.0)):
        rec = base | {"t_s": t, "rr_60s": {"t_s": t}, "hr_10s_bpm": hr, "hr_end_s": t - 1}
        rep.emit(rec | {"time": "2026-12-18T18:00:00.000+00:00"})
    assert ["hr" in r for r in got] == [False, True, True]  # 72.2 and 71.9 are both 72
    assert [r["hr"]["value"] for r in got[1:]] == [72, 80]
