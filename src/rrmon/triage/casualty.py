"""Casualty reports in the DARPA Triage Challenge's layouts (beyond the paper).

rrmon fills the part of a casualty report a camera's breathing measurement can, in one of
two layouts (``--casualty-format``; docs/triage.md compares them):

``systems`` (the default): the Systems track's report as issue 23 lists its fields, each
value with how long ago it was assessed:

* ``casualty_id`` (integer): the person's identity with ``--people all``
  (``rrmon.pose.identity``, stable across re-detections and re-identification), 0 for
  the single subject; ``team`` and ``system`` (strings, ``--team`` / ``--system``);
* ``rr`` ``{value, time_ago}``: ``rr_60s_bpm`` as a whole number
  (``rrmon.breathing.aggregate.minute_rate``, ``rrmon.triage.start.whole_breaths``);
  none where that minute's rate is ``uncertain`` (``rr_60s_status``: its 90 % interval
  wider than the tolerance, ``rate.ok_tolerance_bpm``; ``reported_rr``);
* ``hr`` ``{value, time_ago}``: ``hr_10s_bpm`` as a whole number, the heart rate of the
  last 10 s (what the DTC scores; issue 32, ``rrmon.pulse.aggregate``), only where it
  was measured; its ``time_ago`` from the end of its last window;
* ``respiratory_distress``: 1 or 0 (``rrmon.triage.start.respiratory_distress``), a bare
  integer as the issue says;
* ``location`` ``{latitude, longitude, time_ago}``.

``time_ago`` is the seconds between the assessment and the moment the report is written
or sent. The assessment is the end of the rate's minute, on the wall clock
(``assessed_at``); a location's is its fix's time (``Location.age_s`` before the
assessment; a fixed ``--location`` has no age of its own: the assessment's). So that the
age is true whenever a report goes out, rrmon builds a *draft* whose times are the
absolute ``assessed_at`` and turns each into ``time_ago`` at the last moment
(``finish_report``): on writing the file, on publishing, on each HTTP try.

``scorer``: the virtual-competition scorer's report (``triage_scorer`` of the public
``dtcvc-testbed``: ``schemas/schema.json``, ``scoring.py``): ``casualty_id``,
``drone_id`` (``--system``, an integer), ``observation_start`` / ``observation_end`` /
``assessment_time`` (seconds on the session's clock), ``vitals.respiration_rate``
(integer), ``vitals.heart_rate`` (integer, ``hr_10s_bpm``, only where measured),
``injuries.respiratory_distress`` (boolean) and ``location`` (``lat``, ``lon``,
``alt``).

A field rrmon could not assess is left out, never guessed; a casualty with no rate,
no heart rate and no distress verdict gets no report. Every report is checked against its layout's
schema in ``schemas/`` (``validate_report``) before it is written or sent.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from functools import cache
from importlib.resources import files
from typing import Any

from rrmon.errors import UsageError
from rrmon.triage.start import whole_breaths

log = logging.getLogger(__name__)

LAYOUTS = ("systems", "scorer")  # --casualty-format, the default first
SCHEMAS = {
    "systems": "schemas/casualty_report_systems.schema.json",
    "scorer": "schemas/casualty_report.schema.json",
}
WALL_CLOCK_FROM_S = 1e9  # a source time past this (2001-09-09) is on the wall clock
SINGLE_SUBJECT_ID = 0  # the casualty id of ``--people one``'s subject
EARTH_RADIUS_M = 6_371_008.8  # IUGG mean radius: metres to degrees near the robot
BODY_HEIGHT_M = 1.70  # assumed stature of a standing casualty (adult mean, both sexes)
SHOULDER_WIDTH_M = 0.40  # assumed biacromial breadth, for a casualty lying or seated
# the farthest a casualty is placed: 5 times the ~6 m to which the paper measures breathing
# (§V); a range estimate past it comes from implausible intrinsics or a box, not a casualty
MAX_RANGE_M = 30.0


@dataclass(frozen=True, slots=True)
class Location:
    """A WGS 84 position: degrees, and metres of altitude when known; ``age_s``: how
    much older than the assessment it goes with the position is (its fix's age; 0 for a
    fixed ``--location``)."""

    lat: float
    lon: float
    alt: float | None = None
    age_s: float = 0.0

    def to_dict(self) -> dict[str, float]:
        """The scorer layout's ``location`` (``alt`` left out when unknown)."""
        d = {"lat": round(self.lat, 7), "lon": round(self.lon, 7)}
        return d if self.alt is None else d | {"alt": round(self.alt, 2)}

    def draft(self, assessed_at: float) -> dict[str, float]:
        """The systems layout's ``location``, timed by its fix (``finish_report``)."""
        lat, lon = round(self.lat, 7), round(self.lon, 7)
        return {"latitude": lat, "longitude": lon, "assessed_at": assessed_at - self.age_s}


def parse_location(text: str) -> Location:
    """``LAT,LON`` or ``LAT,LON,ALT`` (degrees, metres) from ``--location``.

    Examples
    --------
    >>> parse_location("48.1,11.5")
    Location(lat=48.1, lon=11.5, alt=None, age_s=0.0)
    >>> parse_location("48.1, 11.5, 520").alt
    520.0
    """
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) not in (2, 3) or not all(math.isfinite(p) for p in parts):
        raise UsageError(f"--location {text!r}: expected LAT,LON or LAT,LON,ALT in degrees")
    lat, lon = parts[0], parts[1]
    if not (-90 <= lat <= 90 and -180 < lon <= 180):
        raise UsageError(f"--location {text!r}: latitude -90…90, longitude -180…180")
    return Location(lat, lon, parts[2] if len(parts) == 3 else None)


@dataclass(frozen=True, slots=True)
class ReportLayout:
    """How casualty reports are laid out (``--casualty-format``) and signed (``--team``,
    ``--system``; the scorer layout's ``drone_id`` is ``system`` as an integer)."""

    name: str = LAYOUTS[0]
    team: str | None = None
    system: str | None = None

    def draft(
        self,
        casualty_id: int,
        *,
        rr_bpm: float | None,
        t_s: float,
        observed_from_s: float | None,
        distress: bool | None,
        location: Location | None,
        assessed_at: float,
        hr_bpm: float | None = None,
        hr_assessed_at: float | None = None,
    ) -> dict[str, Any] | None:
        """One casualty's draft in this layout (``finish_report`` makes it a report);
        None when nothing was assessed. ``assessed_at`` is ``t_s`` on the wall clock;
        ``hr_bpm`` the last 10 s's heart rate (None: not measured), assessed at
        ``hr_assessed_at`` (default: ``assessed_at``)."""
        if self.name == "scorer":
            drone = int(self.system) if self.system is not None else None
            return casualty_report(
                casualty_id,
                rr_bpm=rr_bpm,
                t_s=t_s,
                observed_from_s=observed_from_s,
                distress=distress,
                location=location,
                drone_id=drone,
                hr_bpm=hr_bpm,
            )
        return systems_report(
            casualty_id,
            rr_bpm=rr_bpm,
            distress=distress,
            location=location,
            assessed_at=assessed_at,
            team=self.team,
            system=self.system,
            hr_bpm=hr_bpm,
            hr_assessed_at=hr_assessed_at,
        )


DEFAULT_LAYOUT = ReportLayout()


def report_layout(
    name: str | None, team: str | None, system: str | None, *, reporting: bool, to: str
) -> ReportLayout:
    """``--casualty-format``, ``--team`` and ``--system`` checked (UsageError, exit 2);
    ``reporting``: whether a report destination (named ``to``) was given.

    Examples
    --------
    >>> report_layout(None, "ARA", "uav-2", reporting=True, to="--casualty-report")
    ReportLayout(name='systems', team='ARA', system='uav-2')
    >>> report_layout("scorer", None, "x", reporting=True, to="--casualty-report")
    Traceback (most recent call last):
    ...
    rrmon.errors.UsageError: --system 'x': the scorer layout's drone_id is a whole number ≥ 0
    """
    if not reporting and (name, team, system) != (None, None, None):
        raise UsageError(f"--casualty-format, --team and --system apply to {to}")
    name = name if name is not None else LAYOUTS[0]
    if name not in LAYOUTS:
        raise UsageError(f"--casualty-format {name!r}: expected {' or '.join(LAYOUTS)}")
    for option, value in (("--team", team), ("--system", system)):
        if value is not None and not value.strip():
            raise UsageError(f"{option}: expected a name, not an empty string")
    if name == "scorer":
        if team is not None:
            raise UsageError("--team: the scorer layout has no team field (--casualty-format)")
        if system is not None and not (system.isascii() and system.isdigit()):
            raise UsageError(
                f"--system {system!r}: the scorer layout's drone_id is a whole number ≥ 0"
            )
    return ReportLayout(name, team, system)


def assessed_at(source_t0: float | None, t_s: float, made_at: float) -> float:
    """The wall-clock time (seconds since the epoch) of session time ``t_s``.

    On the source's clock when that is the wall clock (``source_t0``, the source time of
    the first frame, past ``WALL_CLOCK_FROM_S``: cameras, streams and ROS 2 topics and
    bags stamp frames so); otherwise (a video file's timestamps start at 0) the moment
    rrmon made the assessment, ``made_at``.

    Examples
    --------
    >>> assessed_at(1.7e9, 95.0, 1.8e9), assessed_at(0.0, 95.0, 1.8e9)
    (1700000095.0, 1800000000.0)
    """
    if source_t0 is not None and source_t0 >= WALL_CLOCK_FROM_S:
        return source_t0 + t_s
    return made_at


def hr_assessed(
    source_t0: float | None, hr_t_s: float | None, t_s: float, made_at: float
) -> float | None:
    """The wall-clock time of the heart rate measured up to session time ``hr_t_s``
    (``assessed_at``), where ``made_at`` is the wall clock of the later of ``t_s`` and
    ``hr_t_s``: a video file's heart rate is as much older than the assessment as its
    last window ends before it. None without ``hr_t_s``.

    >>> hr_assessed(0.0, 90.0, 95.0, 1.8e9), hr_assessed(1.7e9, 90.0, 95.0, 1.8e9)
    (1799999995.0, 1700000090.0)
    """
    if hr_t_s is None:
        return None
    return assessed_at(source_t0, hr_t_s, made_at - max(0.0, t_s - hr_t_s))


def systems_report(
    casualty_id: int,
    *,
    rr_bpm: float | None,
    distress: bool | None,
    location: Location | None,
    assessed_at: float,
    team: str | None = None,
    system: str | None = None,
    hr_bpm: float | None = None,
    hr_assessed_at: float | None = None,
) -> dict[str, Any] | None:
    """One casualty's draft in the systems layout (module doc); None when nothing was
    assessed. Its times are ``assessed_at`` (wall clock; the heart rate's
    ``hr_assessed_at``, default the same) until ``finish_report``.

    Examples
    --------
    >>> d = systems_report(2, rr_bpm=17.5, distress=False, location=None,
    ...                    assessed_at=1000.0, team="ARA")
    >>> d
    {'casualty_id': 2, 'team': 'ARA', 'rr': {'value': 18, 'assessed_at': 1000.0}, \
'respiratory_distress': 0}
    >>> finish_report(d, now=1012.5)["rr"]
    {'value': 18, 'time_ago': 12.5}
    >>> d = systems_report(2, rr_bpm=None, distress=None, location=None, assessed_at=1000.0,
    ...                    hr_bpm=71.5, hr_assessed_at=998.0)
    >>> finish_report(d, now=1012.5)
    {'casualty_id': 2, 'hr': {'value': 72, 'time_ago': 14.5}}
    """
    if rr_bpm is None and distress is None and hr_bpm is None:
        return None
    report: dict[str, Any] = {"casualty_id": int(casualty_id)}
    if team is not None:
        report["team"] = team
    if system is not None:
        report["system"] = system
    if rr_bpm is not None:
        report["rr"] = {"value": whole_breaths(rr_bpm), "assessed_at": assessed_at}
    if hr_bpm is not None:
        at = assessed_at if hr_assessed_at is None else hr_assessed_at
        report["hr"] = {"value": whole_breaths(hr_bpm), "assessed_at": at}
    if distress is not None:
        report["respiratory_distress"] = int(bool(distress))
    if location is not None:
        report["location"] = location.draft(assessed_at)
    return report


def casualty_report(
    casualty_id: int,
    *,
    rr_bpm: float | None,
    t_s: float,
    observed_from_s: float | None,
    distress: bool | None,
    location: Location | None = None,
    drone_id: int | None = None,
    hr_bpm: float | None = None,
) -> dict[str, Any] | None:
    """One casualty's report in the scorer layout (module doc); None when nothing was
    assessed.

    ``rr_bpm`` is the last minute's rate ending at ``t_s``, ``observed_from_s`` its first
    measured instant; ``distress`` None when unknown; ``hr_bpm`` the last 10 s's heart
    rate (``vitals.heart_rate``), None when not measured.

    Examples
    --------
    >>> casualty_report(2, rr_bpm=17.6, t_s=95.0, observed_from_s=35.0, distress=False)
    ... # doctest: +NORMALIZE_WHITESPACE
    {'casualty_id': 2, 'observation_start': 35.0, 'observation_end': 95.0,
     'assessment_time': 95.0, 'vitals': {'respiration_rate': 18},
     'injuries': {'respiratory_distress': False}}
    >>> casualty_report(0, rr_bpm=None, t_s=20.0, observed_from_s=5.0, distress=None) is None
    True
    >>> casualty_report(1, rr_bpm=16.0, t_s=20.0, observed_from_s=5.0, distress=None,
    ...                 hr_bpm=129.6)["vitals"]
    {'respiration_rate': 16, 'heart_rate': 130}
    """
    if rr_bpm is None and distress is None and hr_bpm is None:
        return None
    start = t_s if observed_from_s is None else observed_from_s
    report: dict[str, Any] = {
        "casualty_id": int(casualty_id),
        "observation_start": round(max(0.0, start), 3),
        "observation_end": round(max(0.0, t_s), 3),
        "assessment_time": round(max(0.0, t_s), 3),
    }
    if drone_id is not None:
        report["drone_id"] = int(drone_id)
    if location is not None:
        report["location"] = location.to_dict()
    vitals = {}
    if rr_bpm is not None:
        vitals["respiration_rate"] = whole_breaths(rr_bpm)
    if hr_bpm is not None:
        vitals["heart_rate"] = whole_breaths(hr_bpm)
    if vitals:
        report["vitals"] = vitals
    if distress is not None:
        report["injuries"] = {"respiratory_distress": bool(distress)}
    return report


def layout_of(report: Any) -> str:
    """The layout of ``report``: ``scorer`` when it has the scorer's required
    ``observation_start`` (which the systems layout does not admit), else ``systems``."""
    return "scorer" if isinstance(report, dict) and "observation_start" in report else "systems"


@cache
def _validator(layout: str) -> Any:
    from jsonschema import Draft202012Validator

    text = files("rrmon").joinpath(SCHEMAS[layout]).read_text(encoding="utf-8")
    schema = json.loads(text)
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def report_errors(report: Any) -> list[str]:
    """Why ``report`` does not fit its layout's schema (empty when it does)."""
    return [
        f"{'/'.join(map(str, e.absolute_path)) or '(report)'}: {e.message}"
        for e in _validator(layout_of(report)).iter_errors(report)
    ]


def validate_report(report: dict[str, Any]) -> dict[str, Any]:
    """``report`` itself when it fits its layout's schema; a report rrmon built that does
    not is a bug (AssertionError), never sent."""
    errors = report_errors(report)
    assert not errors, f"casualty report off its schema: {'; '.join(errors)}"
    return report


def stamp_report(draft: dict[str, Any], now: float | None = None) -> dict[str, Any]:
    """``draft`` with each ``assessed_at`` (its own, or a field's) replaced by
    ``time_ago``, the seconds from it to ``now`` (the wall clock; never below 0, in
    milliseconds); a draft without one (the scorer layout) comes back as it is."""
    now = time.time() if now is None else now
    out: dict[str, Any] = {}
    for k, v in draft.items():
        if k == "assessed_at":
            out["time_ago"] = round(max(0.0, now - v), 3)
        else:
            out[k] = stamp_report(v, now) if isinstance(v, dict) else v
    return out


def finish_report(draft: dict[str, Any], now: float | None = None) -> dict[str, Any]:
    """The report to write or send ``now`` (``stamp_report``), validated."""
    return validate_report(stamp_report(draft, now))


def reported_rr(entry: Mapping[str, Any]) -> float | None:
    """The rate a casualty report may carry for ``entry`` (a report, a person of it, or a
    monitor's window update): its ``rr_60s_bpm``, or None where that rate is
    ``uncertain`` (``rr_60s_status``; issue 31: an uncertain rate is shown to a person
    with its interval, never sent as a casualty's rate).

    Examples
    --------
    >>> reported_rr({"rr_60s_status": "ok", "rr_60s_bpm": 14.2})
    14.2
    >>> reported_rr({"rr_60s_status": "uncertain", "rr_60s_bpm": 14.2}) is None
    True
    """
    return None if entry.get("rr_60s_status") == "uncertain" else entry.get("rr_60s_bpm")


def reports_from(
    report: dict[str, Any],
    *,
    layout: ReportLayout | None = None,
    location: Location | None = None,
    located: Mapping[int, Location] | None = None,
    source_t0: float | None = None,
    made_at: float | None = None,
    now: float | None = None,
    ids: Callable[[int], int] | None = None,
) -> list[dict[str, Any]]:
    """The casualty reports of an analysis report (``report.json``): one per person
    assessed (``people`` with ``--people all``, else the single subject), finished at
    ``now`` (the wall clock) and validated: one off its schema is left out with a warning,
    never a crash. ``location`` is everyone's; ``located`` each casualty's own, by id.
    ``source_t0`` and ``made_at``: see ``assessed_at`` (``made_at`` defaults to ``now``).
    ``ids`` maps a person's id to the casualty id reported (``rrmon.sinks.outbox.
    MissionIds``; None: the report's own ids)."""
    layout = DEFAULT_LAYOUT if layout is None else layout
    now = time.time() if now is None else now
    made_at = now if made_at is None else made_at
    people = report.get("people")
    entries = (
        [(p["id"], p) for p in people] if people is not None else [(SINGLE_SUBJECT_ID, report)]
    )
    out = []
    for cid, entry in entries:
        minute = entry.get("rr_60s") or {}
        t_s = minute.get("t_s", 0.0)
        hr_bpm, hr_t = entry.get("hr_10s_bpm"), entry.get("hr_end_s")
        r = layout.draft(
            ids(cid) if ids is not None else cid,
            rr_bpm=reported_rr(entry),
            t_s=t_s,
            observed_from_s=minute.get("observed_from_s"),
            distress=entry.get("respiratory_distress"),
            location=(located or {}).get(cid, location),
            assessed_at=assessed_at(source_t0, t_s, made_at),
            hr_bpm=hr_bpm,
            hr_assessed_at=hr_assessed(source_t0, hr_t, t_s, made_at),
        )
        if r is None:
            continue
        report = stamp_report(r, now)
        errors = report_errors(report)
        if errors:  # the schema is the last line: a report off it is left out, said
            log.warning("casualty %s: a report off its schema was left out (%s)", cid, errors[0])
            continue
        out.append(report)
    return out


def locate_casualty(
    fix: Location,
    heading_deg: float,
    camera: tuple[float, float, float, float],
    box: tuple[float, float, float, float],
    *,
    upright: bool = True,
) -> tuple[Location, float]:
    """Where a person seen in ``box`` is, from the camera's fix and a pinhole model.

    ``fix`` is the camera's position (``sensor_msgs/NavSatFix``), ``heading_deg`` the
    compass bearing of its optical axis (clockwise from north; NavSatFix has none: it
    comes from the robot's orientation), ``camera`` the intrinsics ``(fx, fy, cx, cy)``
    in pixels (``sensor_msgs/CameraInfo``'s K), ``box`` the person's ``x0, y0, x1, y1``.
    The range is the assumed size over its size in pixels: ``BODY_HEIGHT_M`` over the
    box's height for a standing person, ``SHOULDER_WIDTH_M`` over its width otherwise
    (a rough stand-in: the box of a lying person is wider than their shoulders). Returns
    the location (the fix's altitude and age) and the range in metres. Accuracy: see
    docs/triage.md; a flat local approximation, good to well under a metre at 50 m.

    Examples
    --------
    >>> loc, r = locate_casualty(Location(0.0, 0.0), 0.0, (500, 500, 320, 240),
    ...                          (300, 70, 340, 410))  # 340 px tall, centred: 2.5 m north
    >>> round(r, 2), round(loc.lat * EARTH_RADIUS_M * math.pi / 180, 2), round(loc.lon, 9)
    (2.5, 2.5, 0.0)
    """
    fx, fy, cx, _cy = camera
    x0, y0, x1, y1 = box
    if upright:
        depth = fy * BODY_HEIGHT_M / max(y1 - y0, 1.0)
    else:
        depth = fx * SHOULDER_WIDTH_M / max(x1 - x0, 1.0)
    off = math.atan2((x0 + x1) / 2 - cx, fx)  # to the right of the optical axis
    rng = depth / math.cos(off)
    bearing = math.radians(heading_deg) + off
    north, east = rng * math.cos(bearing), rng * math.sin(bearing)
    lat = fix.lat + math.degrees(north / EARTH_RADIUS_M)
    lon = fix.lon + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(fix.lat))))
    lat = min(90.0, max(-90.0, lat))
    return replace(fix, lat=lat, lon=180.0 - (180.0 - lon) % 360.0), rng  # in (-180, 180]
