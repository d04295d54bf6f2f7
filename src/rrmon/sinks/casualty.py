"""Casualty reports from the monitor's updates, delivered without loss (beyond the paper).

``CasualtyReporter`` is a sink: from each window update it builds the casualty's report
(``rrmon.triage.casualty``, in the layout of ``--casualty-format``) and hands it on when the
casualty is first assessed and whenever a reported value changes. What it hands on is a
draft, timed by the absolute assessment time: each delivery finishes it
(``rrmon.triage.casualty.finish_report``: ``time_ago`` from that time to now, validated) at the
moment it writes or sends it. Where it goes:

* ``--casualty-reports FILE.jsonl``: one report per line, flushed (``JsonlSink``);
* a ROS 2 topic, ``<namespace>/casualty_reports``, JSON in ``std_msgs/String``, over the
  publisher the monitor already has (``rrmon.sinks.ros2``, rclpy or DDS);
* ``--report-url URL``: ``rrmon.sinks.http.HttpDelivery``, a POST per report with the
  bearer token of ``--report-token-file``, through the on-disk outbox of
  ``rrmon.sinks.outbox``.

The reporter is an output: a delivery that fails (a full disk, a publisher gone) or a
report off its schema is a warning (``warnings``), never the end of the session.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from typing import Any, Protocol

from rrmon.sinks import Record
from rrmon.sinks.jsonl import JsonlSink
from rrmon.sinks.outbox import _why
from rrmon.triage.casualty import (
    DEFAULT_LAYOUT,
    EARTH_RADIUS_M,
    SINGLE_SUBJECT_ID,
    Location,
    ReportLayout,
    assessed_at,
    finish_report,
    hr_assessed,
    report_errors,
    reported_rr,
    stamp_report,
)
from rrmon.triage.start import whole_breaths

log = logging.getLogger(__name__)

MOVED_M = 1.0  # a casualty placed this much farther away is a changed location


class Delivery(Protocol):
    """Where casualty reports go: ``send`` takes a draft and finishes it when it writes
    or sends it (``rrmon.triage.casualty.finish_report``)."""

    def send(self, report: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


def iso_seconds(text: str) -> float:
    """An update's wall ``time`` (ISO 8601, ``rrmon.session.live.wall_time``) in seconds since
    the epoch.

    Examples
    --------
    >>> iso_seconds("1970-01-01T00:01:40.500+00:00")
    100.5
    """
    return datetime.fromisoformat(text).timestamp()


def moved(a: dict[str, float] | None, b: dict[str, float] | None) -> bool:
    """Whether report location ``b`` differs from ``a``: one of them unknown, or farther
    apart than ``MOVED_M`` (a box jittering by a pixel moves a casualty by centimetres).

    Examples
    --------
    >>> moved({"lat": 48.1, "lon": 11.5}, {"lat": 48.100005, "lon": 11.5})  # 0.56 m
    False
    >>> moved({"lat": 48.1, "lon": 11.5}, {"lat": 48.10002, "lon": 11.5}), moved(None, None)
    (True, False)
    """
    if a is None or b is None:
        return a is not b
    north = math.radians(b["lat"] - a["lat"]) * EARTH_RADIUS_M
    east = math.radians(b["lon"] - a["lon"]) * EARTH_RADIUS_M * math.cos(math.radians(a["lat"]))
    return math.hypot(north, east) > MOVED_M


class CasualtyReporter:
    """A sink that turns window updates into casualty reports on change (module doc).

    ``location`` is everyone's; ``locate(person_id, t_s)`` each one's at session time
    ``t_s`` (None: not known). ``source_t0()``: the source time of the session's first
    frame (``rrmon.triage.casualty.assessed_at``; None: not a wall clock). ``ids`` maps a
    person's id in the session to the casualty id reported (``MissionIds``; None: the
    session's own ids). ``warnings``: what went wrong, for the session's report.
    """

    def __init__(
        self,
        deliveries: Sequence[Delivery],
        *,
        layout: ReportLayout = DEFAULT_LAYOUT,
        location: Location | None = None,
        locate: Callable[[int, float], Location | None] | None = None,
        source_t0: Callable[[], float | None] | None = None,
        ids: Callable[[int], int] | None = None,
    ) -> None:
        self.deliveries = list(deliveries)
        self.layout, self.location, self.locate = layout, location, locate
        self.source_t0 = source_t0
        self.ids = ids
        self.reports = 0
        self._last: dict[int, tuple[Any, ...]] = {}
        self._notes: list[str] = []
        self._failing: set[int] = set()  # deliveries (by index) that failed already

    @property
    def warnings(self) -> list[str]:
        """Every problem of the reporter and its deliveries, once each."""
        out = list(self._notes)
        for d in self.deliveries:
            out += getattr(d, "warnings", [])
            error = getattr(d, "error", None)
            if isinstance(error, str):
                out.append(error)
        return list(dict.fromkeys(out))

    def _note(self, text: str) -> None:
        if text not in self._notes:
            self._notes.append(text)
            log.warning(text)

    def emit(self, record: Record) -> None:
        if record.get("kind") != "window":
            return
        pid = record.get("person_id", SINGLE_SUBJECT_ID)
        minute = record.get("rr_60s") or {}
        t_s = minute.get("t_s", record["t_s"])
        rr, distress = reported_rr(record), record.get("respiratory_distress")
        hr, hr_t = record.get("hr_10s_bpm"), record.get("hr_end_s")
        where = self.locate(pid, t_s) if self.locate is not None else self.location
        t0 = self.source_t0() if self.source_t0 is not None else None
        made = time.time() if "time" not in record else iso_seconds(record["time"])
        values = (
            None if rr is None else whole_breaths(rr),
            distress,
            None if hr is None else whole_breaths(hr),
            None if where is None else where.to_dict(),
        )
        last = self._last.get(pid)
        if last is not None and last[:3] == values[:3] and not moved(last[3], values[3]):
            return
        if rr is None and distress is None and hr is None:
            return  # nothing assessed: no report (and nothing to compare the next with)
        cid = self.ids(pid) if self.ids is not None else pid
        draft = self.layout.draft(
            cid,
            rr_bpm=rr,
            t_s=t_s,
            observed_from_s=minute.get("observed_from_s"),
            distress=distress,
            location=where,
            assessed_at=assessed_at(t0, t_s, made),
            hr_bpm=hr,
            hr_assessed_at=hr_assessed(t0, hr_t, float(record["t_s"]), made),
        )
        if draft is None:
            return
        errors = report_errors(stamp_report(draft))  # the last line: never sent, never a crash
        if errors:
            self._note(f"casualty {cid}: a report off its schema was not made ({errors[0]})")
            return
        self._last[pid] = values
        self.reports += 1
        for i, d in enumerate(self.deliveries):
            try:
                d.send(draft)
            except Exception as exc:  # an output: the others and the session go on
                if i not in self._failing:
                    self._failing.add(i)
                    name = getattr(d, "option", type(d).__name__)
                    self._note(f"casualty reports ({name}): {_why(exc)}; later reports may be lost")

    def close(self) -> None:
        for d in self.deliveries:
            try:
                d.close()
            except Exception as exc:  # one delivery's failure leaves the others to close
                self._note(f"casualty reports: closing {type(d).__name__} failed ({_why(exc)})")


class FileDelivery(JsonlSink):
    """``--casualty-reports FILE.jsonl``: one report per line, flushed (``JsonlSink``)."""

    option = "--casualty-reports"

    def send(self, report: dict[str, Any]) -> None:
        self.emit(finish_report(report))


class TopicDelivery:
    """Reports as JSON on the ROS 2 publisher's ``casualty_reports`` topic."""

    option = "ROS 2 topic"

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher

    def send(self, report: dict[str, Any]) -> None:
        self.publisher.publish_report(json.dumps(finish_report(report), allow_nan=False))

    def close(self) -> None:
        """The publisher is the monitor's own sink, closed with it."""
