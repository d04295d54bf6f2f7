"""Casualty reports in the DARPA Triage Challenge's layout (beyond the paper).

The challenge's virtual-competition scorer (``triage_scorer`` of the public
``dtcvc-testbed``: ``schemas/schema.json``, ``scoring.py``) takes one report per
casualty assessment. rrmon fills the part a camera's breathing measurement can, with the
scorer's field names and encodings:

* ``casualty_id`` (integer): the person's identity with ``--people all``
  (``rrmon.pose.identity``, stable across re-detections and re-identification), 0 for
  the single subject;
* ``drone_id`` (integer, ``--system``): the reporting system;
* ``observation_start`` / ``observation_end``: the first measured instant of the minute
  and its end; ``assessment_time``: the instant the rate refers to (the minute's end);
  seconds on the session's clock;
* ``vitals.respiration_rate`` (integer): ``rr_60s_bpm``, the time-weighted rate of the
  last minute (``rrmon.aggregate.minute_rate``). The scorer counts it right when within
  3 per minute of the true rate averaged over the 60 s before ``assessment_time``;
* ``injuries.respiratory_distress`` (boolean): ``rrmon.triage.respiratory_distress``;
* ``location`` (``lat``, ``lon``, ``alt``): from ``--location``, or placed from the
  robot's fix and the person's size in the image (``locate_casualty``).

A field rrmon could not assess is left out, never guessed; a casualty with neither a
rate nor a distress verdict gets no report. Every report is checked against
``schemas/casualty_report.schema.json`` (``validate_report``) before it is written or
sent. See docs/triage.md for how it differs from the scorer's own schema.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from importlib.resources import files
from typing import Any

from rrmon.errors import UsageError
from rrmon.triage import whole_breaths

SCHEMA = "schemas/casualty_report.schema.json"
SINGLE_SUBJECT_ID = 0  # the casualty id of ``--people one``'s subject
EARTH_RADIUS_M = 6_371_008.8  # IUGG mean radius: metres to degrees near the robot
BODY_HEIGHT_M = 1.70  # assumed stature of a standing casualty (adult mean, both sexes)
SHOULDER_WIDTH_M = 0.40  # assumed biacromial breadth, for a casualty lying or seated


@dataclass(frozen=True, slots=True)
class Location:
    """A WGS 84 position: degrees, and metres of altitude when known."""

    lat: float
    lon: float
    alt: float | None = None

    def to_dict(self) -> dict[str, float]:
        """The report's ``location`` (``alt`` left out when unknown)."""
        d = {"lat": round(self.lat, 7), "lon": round(self.lon, 7)}
        return d if self.alt is None else d | {"alt": round(self.alt, 2)}


def parse_location(text: str) -> Location:
    """``LAT,LON`` or ``LAT,LON,ALT`` (degrees, metres) from ``--location``.

    Examples
    --------
    >>> parse_location("48.1,11.5")
    Location(lat=48.1, lon=11.5, alt=None)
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


def casualty_report(
    casualty_id: int,
    *,
    rr_bpm: float | None,
    t_s: float,
    observed_from_s: float | None,
    distress: bool | None,
    location: Location | None = None,
    drone_id: int | None = None,
) -> dict[str, Any] | None:
    """One casualty's report (see the module doc); None when nothing was assessed.

    ``rr_bpm`` is the last minute's rate ending at ``t_s``, ``observed_from_s`` its first
    measured instant; ``distress`` None when unknown.

    Examples
    --------
    >>> casualty_report(2, rr_bpm=17.6, t_s=95.0, observed_from_s=35.0, distress=False)
    ... # doctest: +NORMALIZE_WHITESPACE
    {'casualty_id': 2, 'observation_start': 35.0, 'observation_end': 95.0,
     'assessment_time': 95.0, 'vitals': {'respiration_rate': 18},
     'injuries': {'respiratory_distress': False}}
    >>> casualty_report(0, rr_bpm=None, t_s=20.0, observed_from_s=5.0, distress=None) is None
    True
    """
    if rr_bpm is None and distress is None:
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
    if rr_bpm is not None:
        report["vitals"] = {"respiration_rate": whole_breaths(rr_bpm)}
    if distress is not None:
        report["injuries"] = {"respiratory_distress": bool(distress)}
    return report


@cache
def _validator() -> Any:
    from jsonschema import Draft202012Validator

    schema = json.loads(files("rrmon").joinpath(SCHEMA).read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def report_errors(report: Any) -> list[str]:
    """Why ``report`` does not fit the casualty-report schema (empty when it does)."""
    return [
        f"{'/'.join(map(str, e.absolute_path)) or '(report)'}: {e.message}"
        for e in _validator().iter_errors(report)
    ]


def validate_report(report: dict[str, Any]) -> dict[str, Any]:
    """``report`` itself when it fits the schema; a report rrmon built that does not is a
    bug (AssertionError), never sent."""
    errors = report_errors(report)
    assert not errors, f"casualty report off its schema: {'; '.join(errors)}"
    return report


def reports_from(
    report: dict[str, Any],
    *,
    location: Location | None = None,
    drone_id: int | None = None,
    located: Mapping[int, Location] | None = None,
) -> list[dict[str, Any]]:
    """The casualty reports of an analysis report (``report.json``): one per person
    assessed (``people`` with ``--people all``, else the single subject), validated.
    ``location`` is everyone's; ``located`` each casualty's own, by id."""
    people = report.get("people")
    entries = (
        [(p["id"], p) for p in people] if people is not None else [(SINGLE_SUBJECT_ID, report)]
    )
    out = []
    for cid, entry in entries:
        minute = entry.get("rr_60s") or {}
        r = casualty_report(
            cid,
            rr_bpm=entry.get("rr_60s_bpm"),
            t_s=minute.get("t_s", 0.0),
            observed_from_s=minute.get("observed_from_s"),
            distress=entry.get("respiratory_distress"),
            location=(located or {}).get(cid, location),
            drone_id=drone_id,
        )
        if r is not None:
            out.append(validate_report(r))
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
    the location (the fix's altitude) and the range in metres. Accuracy: see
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
    return Location(lat, (lon + 180) % 360 - 180, fix.alt), rng
