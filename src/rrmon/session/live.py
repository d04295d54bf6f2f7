"""Live monitoring: a session of the engine's windows as rolling updates for the sinks.

The same ``Engine`` as offline analysis produces one window every 5 s step once the
first 15 s window is full (paper §III-D). Each window becomes one *update*: its SQI and
the SQI's parts, whether it was accepted, its rate, and the *rolling* rate, the
SQI-weighted median (paper §III-E) over the accepted windows that end within the last
``rate.horizon_s`` seconds (default 60; ``rrmon.breathing.aggregate.rolling_rr``). Paper §III-E
aggregates a whole recording; the horizon is what makes the same rule follow a rate that
changes during a session. Each window update also carries the rate a medic counting
the last minute would count (``rr_60s_bpm``, ``rr_60s``: ``rrmon.breathing.aggregate.minute_rate``,
the function the report uses) and ``respiratory_distress`` (``rrmon.triage.start``). Every
rate carries its 90 % half-width beside it (``rr_ci_bpm``, ``rolling_rr_ci_bpm``,
``rr_60s_ci_bpm``; ``rrmon.breathing.uncertainty``).

Updates are dictionaries (``kind`` = ``window``; source events, breathing events (an
apnea or hypopnea the moment it is confirmed, and again when breathing resumes) and
modality switches are ``event`` and ``switch`` records) handed to sinks
(``rrmon.sinks``). Each window says whether the camera moved (``camera_moving`` and the
``motion_*`` fields, ``rrmon.motion.camera``); the moment the subject's windows start or stop
moving, an ``event`` record ``robot_moving`` or ``robot_settled`` says so. Times ``*_s``
are seconds since the session's first frame; ``time`` is the wall clock (UTC).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from rrmon.breathing.aggregate import (
    MINUTE_S,
    VERDICT_WINDOWS,
    WindowLog,
    decide_status,
    minute_rate,
    rate_status,
    rolling_ci,
    rolling_rr,
    verdict_of,
)
from rrmon.breathing.presence import Event
from rrmon.breathing.window import WindowResult
from rrmon.config import Modality, Profile
from rrmon.engine import Engine
from rrmon.frames import Box, Frame
from rrmon.jsonfmt import rounded
from rrmon.modality import ModalitySwitcher, Switch
from rrmon.outputs.report import build_report
from rrmon.pose import Person
from rrmon.pulse.aggregate import session_hr
from rrmon.session.analysis import modality_reason
from rrmon.sinks import ImageSink, Record, RegionSink, Sink
from rrmon.sources import SourceEvent
from rrmon.sources.multi import Item
from rrmon.triage.start import respiratory_distress, triage_hint

EndedBy = str  # "end_of_input" | "interrupted" | "source_lost"
TRACE_WINDOWS = 720  # windows whose figure traces a session keeps: an hour at a 5 s step


def wall_time() -> str:
    """Now, as ISO 8601 UTC with milliseconds."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass
class Segment:
    """One stretch of the session on one camera, with its own engine and windows."""

    modality: Modality
    reason: str
    engine: Engine
    start_s: float
    log: WindowLog = field(default_factory=lambda: WindowLog(keep_traces=TRACE_WINDOWS))


class Monitor:
    """Drives the engine(s) of a live session and turns windows into update records.

    ``engine_for(modality)`` builds an engine (``rrmon.session.builder.Session.engine``); a
    new one starts when ``switcher`` moves the session to another camera. ``blur``: the ROI
    overlay is blurred outside what was measured (False: ``--no-blur``).
    """

    def __init__(
        self,
        profile: Profile,
        engine_for: Callable[[Modality], Engine],
        modality: Modality,
        reason: str,
        sinks: Sequence[Sink] = (),
        switcher: ModalitySwitcher | None = None,
        blur: bool = True,
    ) -> None:
        self.profile = profile
        self.blur = blur
        self.horizon_s = profile.rate.horizon_s
        self._engine_for = engine_for
        self.sinks = list(sinks)
        self._image_sinks = [s for s in self.sinks if isinstance(s, ImageSink)]
        self.switcher = switcher
        self.segments = [Segment(modality, reason, engine_for(modality), 0.0)]
        self.t0: float | None = None  # source time of the session's first frame
        self.t_s = 0.0  # session time of the newest frame
        self.updates = 0
        self.rolling: float | None = None
        self.rolling_ci: float | None = None  # its 90 % half-width
        self.events: list[Record] = []
        self.source_ended = False
        # accepted windows of the horizon, per person (None: the single subject)
        self._recent: dict[int | None, deque[tuple[float, WindowResult]]] = {}
        # the last minute of accepted windows (start, end, rate) and apneas, per person,
        # in session seconds (``minute_rate``)
        self._minute: dict[int | None, deque[tuple[float, float, float, float | None]]] = {}
        self._apneas: dict[int | None, dict[int, tuple[float, float | None]]] = {}
        # each person's last windows' breathing, for the report's verdict rule (verdict_of)
        self._breathing: dict[int | None, deque[str]] = {}
        self._minute_rr: dict[int | None, float | None] = {}  # each person's rr_60s_bpm
        self._lost: list[list[float]] = []  # [start, end] session seconds; end inf while lost
        self._moving: bool | None = None  # whether the subject's last window was moving

    @property
    def segment(self) -> Segment:
        """The segment now running."""
        return self.segments[-1]

    def _emit(self, record: Record) -> Record:
        for sink in self.sinks:
            sink.emit(record)
        return record

    def push(self, modality: Modality, frame: Frame) -> list[Record]:
        """Consume one frame of camera ``modality``; returns the updates it completed.

        The frame passes the session's stages in order: the session clock, the
        modality switcher, the running camera's engine, one update per window it
        completed, and the overlay for the sinks that show one.
        """
        t = self._clock(frame)
        self._follow_light(modality, frame, t)
        if modality != self.segment.modality:
            return []
        windows = self.segment.engine.push(frame)
        self._take_pulse(self.segment)
        records = [self._update(w) for w in windows]
        self._overlay(frame)
        return records

    @staticmethod
    def _take_pulse(seg: Segment) -> None:
        """Log the heart-rate windows ``seg``'s engine completed (``Engine.take_pulse``)."""
        for person_id, pw in seg.engine.take_pulse():
            seg.log.add_pulse(person_id, pw)

    def _hr_fields(self, seg: Segment, w: WindowResult) -> Record:
        """The latest heart rate of ``w``'s person at ``w``'s end: ``hr_bpm`` over the
        rolling horizon, ``hr_10s_bpm`` over the last 10 s (what the DTC scores), its
        status, reason and flags, and ``hr_end_s`` its last window's end (session
        seconds) (``rrmon.pulse.aggregate.session_hr``); nothing where
        heart rate is off."""
        if seg.engine.pulse is None:
            return {}
        end = w.end_s + 1e-9
        recent = [
            p for p in seg.log.pulse_windows(w.person_id) if end - self.horizon_s < p.end_s <= end
        ]
        return session_hr(recent, now_s=w.end_s).fields(self._offset(seg))

    def _clock(self, frame: Frame) -> float:
        """The frame's session time: seconds since the session's first frame."""
        if self.t0 is None:
            self.t0 = frame.t
        t = frame.t - self.t0
        self.t_s = max(self.t_s, t)
        return t

    def _follow_light(self, modality: Modality, frame: Frame, t: float) -> None:
        """Move the session to another camera where the switcher says so."""
        if self.switcher is None:
            return
        switch = self.switcher.observe(modality, frame, t)
        if switch is not None:
            self._switch(switch)

    def _overlay(self, frame: Frame) -> None:
        """The ROI overlay to the sinks that show one, when they want the next.

        Unless ``blur`` is off (``--no-blur``), only what was measured stays sharp: the
        chest ROI of a person the pose model found, with the faces found at the last
        detection blurred all the same; of a fixed ``--roi``, which may hold a face and
        on which no pose runs, only its grid blocks (as ``roi.png`` without a pose
        model). Each ROI is labelled with its person's rate of the last minute, the number the
        board's card shows.
        """
        sinks = [s for s in self._image_sinks if s.wants_image(self.t_s)]
        if not sinks:  # the common case, every frame: nothing more to do
            return
        subjects = [s for s in self.segment.engine.tracker.subjects() if s.roi is not None]
        if not subjects:
            return
        from rrmon.outputs.overlay import draw_roi, roi_label
        from rrmon.signal.blocks import chest_grid

        rgb, signal = frame.rgb(), self.profile.signal
        labels = [(roi_label(s.track_id, self._minute_rr.get(s.track_id)), s.roi) for s in subjects]
        people: list[Person] = []
        keep: list[Box] = []
        for s in subjects:
            found = [s.record.person, *s.record.people]
            people += [p for p in found if p is not None and all(p is not q for q in people)]
            if s.record.person is not None:
                keep.append(s.roi)
            else:
                keep += chest_grid(s.roi, rgb.shape[:2], signal).boxes()
        img = draw_roi(
            rgb, subjects[0].roi, None, signal, self.blur, people, keep=keep, labels=labels
        )
        for sink in sinks:
            if isinstance(sink, RegionSink):
                sink.regions(self.t_s, {s.track_id: s.roi for s in subjects})
            sink.image(self.t_s, img)

    def _switch(self, switch: Switch) -> None:
        old = self.segment
        windows = old.engine.finish()
        self._take_pulse(old)
        for w in windows:
            self._update(w, old)
        self.segments.append(
            Segment(switch.target, switch.reason, self._engine_for(switch.target), switch.t)
        )
        self._emit({"kind": "switch", "time": wall_time(), **switch.to_dict()})

    def _offset(self, seg: Segment) -> float:
        assert self.t0 is not None and seg.engine.clock.t_first is not None
        return seg.engine.clock.t_first - self.t0

    def _update(self, w: WindowResult, seg: Segment | None = None) -> Record:
        seg = seg or self.segment
        off = self._offset(seg)
        start, end = w.start_s + off, w.end_s + off
        rolling, n, rolling_ci_bpm = self._rolling(w, end)
        seg.log.add(w)
        minute_fields = self._minute_fields(w, off, end)
        primary = seg.engine.subject
        if primary is None or w.person_id == primary.track_id:
            self.rolling, self.rolling_ci = rolling, rolling_ci_bpm
        self.updates += 1
        rec = {
            "kind": "window",
            "time": wall_time(),
            "t_s": rounded(end, 3),
            "window_start_s": rounded(start, 3),
            "window_end_s": rounded(end, 3),
            "modality": str(seg.modality),
            **{k: v for k, v in w.to_dict().items() if k not in ("start_s", "end_s")},
            "rolling_rr_bpm": rounded(rolling, 2),
            "rolling_rr_ci_bpm": rounded(rolling_ci_bpm, 2),
            "rolling_windows": n,
            "horizon_s": self.horizon_s,
            **minute_fields,
            **self._hr_fields(seg, w),
            "status": self._status(w, rolling, seg.engine, start, end, rolling_ci_bpm),
        }
        self._emit(rec)
        for e in w.events:
            self._breathing_event(e, off, end, w.person_id)
        if (primary is None or w.person_id == primary.track_id) and w.camera_moving is not None:
            self._robot(w.camera_moving, end)
        return rec

    def _rolling(self, w: WindowResult, end: float) -> tuple[float | None, int, float | None]:
        """The rolling rate of ``w``'s person after ``w`` (paper §III-E over the horizon),
        the number of windows it is drawn from and its 90 % half-width."""
        recent = self._recent.setdefault(w.person_id, deque())
        recent.append((end, w))
        while recent and recent[0][0] <= end - self.horizon_s:
            recent.popleft()
        rolling, n = rolling_rr(recent, end, self.horizon_s)
        return rolling, n, rolling_ci(recent, end, self.horizon_s)

    def _minute_fields(self, w: WindowResult, offset: float, end: float) -> Record:
        """``rr_60s_bpm``, ``rr_60s_ci_bpm``, ``rr_60s`` and ``respiratory_distress`` after
        window ``w``."""
        spans = self._minute.setdefault(w.person_id, deque())
        if w.accepted and w.rr_bpm is not None:
            spans.append((w.start_s + offset, end, w.rr_bpm, w.rr_ci_bpm))
        while spans and spans[0][1] <= end - MINUTE_S:
            spans.popleft()
        apneas = self._apneas.setdefault(w.person_id, {})
        for e in w.events:
            if e.type == "apnea":
                apneas[e.id] = (e.start_s + offset, None if e.end_s is None else e.end_s + offset)
        for k in [k for k, (_, b) in apneas.items() if b is not None and b <= end - MINUTE_S]:
            del apneas[k]
        minute = minute_rate(spans, apneas.values(), end)
        recent = self._breathing.setdefault(w.person_id, deque(maxlen=VERDICT_WINDOWS))
        recent.append(w.breathing)
        breathing = verdict_of(list(recent), any(b is None for _, b in apneas.values()))
        self._minute_rr[w.person_id] = minute.rr_bpm
        return {
            "rr_60s_bpm": rounded(minute.rr_bpm, 2),
            "rr_60s_ci_bpm": rounded(minute.rr_ci_bpm, 2),
            "rr_60s_status": rate_status(
                minute.rr_bpm, minute.rr_ci_bpm, self.profile.rate.ok_tolerance_bpm
            ),
            "rr_60s": minute.to_dict(),
            "breathing_verdict": breathing,
            "triage": triage_hint(breathing, minute.rr_bpm),
            "respiratory_distress": respiratory_distress(breathing, minute),
        }

    def _robot(self, moving: bool, now_s: float) -> None:
        """A ``robot_moving`` or ``robot_settled`` event where the camera started or
        stopped moving (the first window says so only if it moves)."""
        was, self._moving = self._moving, moving
        if moving == bool(was):
            return
        detail = (
            "the robot is moving: windows the camera's motion corrupts give no rate"
            if moving
            else "the robot has settled: measuring again"
        )
        self._emit(
            {
                "kind": "event",
                "time": wall_time(),
                "t_s": rounded(now_s, 3),
                "event": "robot_moving" if moving else "robot_settled",
                "detail": detail,
            }
        )

    def _breathing_event(
        self, e: Event, offset: float, now_s: float, person_id: int | None = None
    ) -> Record:
        """An apnea or hypopnea confirmed, deepened or ended: one ``event`` record."""
        d = e.to_dict()
        d["start_s"] = rounded(e.start_s + offset, 2)
        d["end_s"] = None if e.end_s is None else rounded(e.end_s + offset, 2)
        if e.end_s is not None:
            name, detail = "breathing_resumed", f"breathing resumed at t={d['end_s']:.0f} s"
        else:
            name = e.type
            detail = f"{e.type.upper()}: no breathing since t={d['start_s']:.0f} s"
            if e.type == "hypopnea":
                detail = f"HYPOPNEA: shallow breathing since t={d['start_s']:.0f} s"
        rec: Record = {
            "kind": "event",
            "time": wall_time(),
            "t_s": rounded(now_s, 3),
            "event": name,
            "detail": f"{detail} (depth {100 * e.depth:.0f} %)",
            "breathing_event": d,
        }
        if person_id is not None:
            rec["person_id"] = person_id
            rec["detail"] = f"person {person_id}: " + rec["detail"]
        return self._emit(rec)

    def _status(
        self,
        w: WindowResult,
        rolling: float | None,
        engine: Engine,
        start: float,
        end: float,
        rolling_ci_bpm: float | None = None,
    ) -> str:
        """This update's status: the report's rule on the latest window and rolling rate
        (``uncertain`` where the rolling rate's half-width exceeds the tolerance)."""
        subject = engine.subject
        if w.person_id is not None:
            subject = next(
                (s for s in engine.tracker.subjects() if s.track_id == w.person_id), subject
            )
        failure = subject.record.failure if subject is not None else None
        return decide_status(
            [w],
            rolling,
            subject_found=subject is not None and subject.counted,
            failure_stage=failure.stage if failure is not None else None,
            source_lost=any(a < end and b > start for a, b in self._lost),
            rr_ci=rolling_ci_bpm,
            tolerance_bpm=self.profile.rate.ok_tolerance_bpm,
        )

    def event(self, ev: SourceEvent) -> Record:
        """Record a source's loss, resumption or end (statuses ``source_lost``)."""
        t = self.t_s if ev.t is None or self.t0 is None else ev.t - self.t0
        lost_now = bool(self._lost) and math.isinf(self._lost[-1][1])
        if ev.kind == "source_resumed":
            if lost_now:
                self._lost[-1][1] = t
        elif not lost_now:
            self._lost.append([t, math.inf])
        self.source_ended = ev.kind == "source_ended"
        rec: Record = {
            "kind": "event",
            "time": wall_time(),
            "t_s": rounded(t, 3),
            "event": ev.kind,
            "source": ev.source,
            "detail": ev.detail,
            "retry_in_s": ev.retry_in_s,
        }
        if ev.kind != "source_resumed":
            rec["status"] = "source_lost"
        self.events.append(rec)
        return self._emit(rec)

    def finish(self) -> list[Record]:
        """Flush the last window of the running engine."""
        windows = self.segment.engine.finish()
        self._take_pulse(self.segment)
        return [self._update(w) for w in windows]

    def report(
        self, input_name: str, ended_by: EndedBy, warnings: Iterable[str] = ()
    ) -> dict[str, Any]:
        """The report ``rrmon analyze`` writes, for the segment running at the end.

        ``live`` adds the session: how it ended, updates, the last rolling rate, source
        events, modality switches and the earlier segments' windows. A session that
        ended because its source was lost has status ``source_lost``.
        """
        seg = self.segment
        switches = self.switcher.switches if self.switcher else []
        report = build_report(
            seg.engine,
            seg.log,
            input_name=input_name,
            modality_reason=modality_reason(seg.reason, seg.engine),
            warnings=warnings,
            extra={
                "live": {
                    "ended_by": ended_by,
                    "updates": self.updates,
                    "rolling_rr_bpm": rounded(self.rolling, 2),
                    "rolling_rr_ci_bpm": rounded(self.rolling_ci, 2),
                    "horizon_s": self.horizon_s,
                    "source_events": self.events,
                    "modality_switches": [s.to_dict() for s in switches],
                    "segments": [
                        {
                            "modality": str(s.modality),
                            "start_s": rounded(s.start_s, 3),
                            "windows": [w.to_dict() for w in s.log.windows],
                        }
                        for s in self.segments[:-1]
                    ],
                }
            },
        )
        if ended_by == "source_lost":
            report["status"] = "source_lost"
        return report


def run_monitor(stream: Iterable[Item], monitor: Monitor) -> EndedBy:
    """Feed ``stream`` to ``monitor`` until it ends, the source is lost for good, or Ctrl-C."""
    try:
        for modality, item in stream:
            if isinstance(item, SourceEvent):
                monitor.event(item)
            else:
                monitor.push(modality, item)
    except KeyboardInterrupt:
        ended: EndedBy = "interrupted"
    else:
        ended = "source_lost" if monitor.source_ended else "end_of_input"
    monitor.finish()
    return ended
