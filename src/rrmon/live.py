"""Live monitoring: the engine's windows as rolling updates, and where they go.

The same ``Engine`` as offline analysis produces one window every 5 s step once the
first 15 s window is full (paper §III-D). Each window becomes one *update*: its SQI and
the SQI's parts, whether it was accepted, its rate, and the *rolling* rate, the
SQI-weighted median (paper §III-E) over the accepted windows that end within the last
``rate.horizon_s`` seconds (default 60). Paper §III-E aggregates a whole recording; the
horizon is what makes the same rule follow a rate that changes during a session.

Updates are dictionaries (``kind`` = ``window``; source events and modality switches
are ``event`` and ``switch`` records) handed to sinks: a JSON-lines file flushed after
every record, a rich live table, ROS 2 topics (``rrmon.sources.ros2``). Times ``*_s``
are seconds since the session's first frame; ``time`` is the wall clock (UTC).
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol, TextIO

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from rrmon.aggregate import weighted_median
from rrmon.config import Modality, Profile
from rrmon.engine import Engine, WindowResult
from rrmon.frames import Frame
from rrmon.modality import select_modality
from rrmon.report import build_report
from rrmon.sources import Source, SourceEvent
from rrmon.sources.multi import Item, ModalitySwitcher, Switch, probe_modality

Record = dict[str, Any]
EndedBy = str  # "end_of_input" | "interrupted" | "source_lost"


class Sink(Protocol):
    """Where update records go."""

    def emit(self, record: Record) -> None: ...

    def close(self) -> None: ...


def wall_time() -> str:
    """Now, as ISO 8601 UTC with milliseconds."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _num(v: float | None, nd: int = 4) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), nd)


def rolling_rr(
    windows: Iterable[tuple[float, WindowResult]], now_s: float, horizon_s: float
) -> tuple[float | None, int]:
    """SQI-weighted median RR of accepted windows ending in ``(now - horizon, now]``.

    ``windows`` are (end time in session seconds, window) pairs. Returns the rate (None
    when no accepted window is in the horizon) and how many windows it rests on.
    """
    acc = [
        w
        for end, w in windows
        if now_s - horizon_s < end <= now_s + 1e-9 and w.accepted and w.rr_bpm is not None
    ]
    return weighted_median([w.rr_bpm for w in acc], [w.sqi for w in acc]), len(acc)


def choose_live_input(
    sources: Mapping[Modality, Source], modality: str, profile: Profile
) -> tuple[Modality, str]:
    """The modality to start with and why (paper §III-A), read from the opened sources.

    Like ``rrmon.analysis.choose_input`` but on sources that are already open, because a
    camera cannot be opened twice: a live probe camera's first frames are read once and
    replayed to its consumer.
    """
    if modality != "auto":
        return Modality(modality), f"set by --modality {modality}"
    if len(sources) == 1:
        (only,) = sources
        return only, "single input treated as the RGB camera"
    probe = probe_modality(sources.keys())
    b = sources[probe].first_frame(profile.signal.discard_frames).brightness()
    choice = select_modality(b, profile, sources.keys())
    via = "" if probe == Modality.RGB else f" (B read from the {probe} camera: no RGB input)"
    return choice.modality, choice.reason + via


@dataclass
class Segment:
    """One stretch of the session on one camera, with its own engine."""

    modality: Modality
    reason: str
    engine: Engine
    start_s: float


class Monitor:
    """Drives the engine(s) of a live session and turns windows into update records.

    ``engine_for(modality)`` builds an engine (``rrmon.analysis.build_engine``); a new one
    starts when ``switcher`` moves the session to another camera.
    """

    def __init__(
        self,
        profile: Profile,
        engine_for: Callable[[Modality], Engine],
        modality: Modality,
        reason: str,
        sinks: Sequence[Sink] = (),
        switcher: ModalitySwitcher | None = None,
    ) -> None:
        self.profile = profile
        self.horizon_s = profile.rate.horizon_s
        self._engine_for = engine_for
        self.sinks = list(sinks)
        self.switcher = switcher
        self.segments = [Segment(modality, reason, engine_for(modality), 0.0)]
        self.t0: float | None = None  # source time of the session's first frame
        self.t_s = 0.0  # session time of the newest frame
        self.updates = 0
        self.rolling: float | None = None
        self.events: list[Record] = []
        self.source_ended = False
        self._recent: deque[tuple[float, WindowResult]] = deque()
        self._lost: list[list[float]] = []  # [start, end] session seconds; end inf while lost

    @property
    def segment(self) -> Segment:
        """The segment now running."""
        return self.segments[-1]

    def _emit(self, record: Record) -> Record:
        for sink in self.sinks:
            sink.emit(record)
        return record

    def push(self, modality: Modality, frame: Frame) -> list[Record]:
        """Consume one frame of camera ``modality``; returns the updates it completed."""
        if self.t0 is None:
            self.t0 = frame.t
        t = frame.t - self.t0
        self.t_s = max(self.t_s, t)
        if self.switcher is not None:
            switch = self.switcher.observe(modality, frame, t)
            if switch is not None:
                self._switch(switch)
        if modality != self.segment.modality:
            return []
        return [self._update(w) for w in self.segment.engine.push(frame)]

    def _switch(self, switch: Switch) -> None:
        old = self.segment
        for w in old.engine.finish():
            self._update(w, old)
        self.segments.append(
            Segment(switch.target, switch.reason, self._engine_for(switch.target), switch.t)
        )
        self._emit({"kind": "switch", "time": wall_time(), **switch.to_dict()})

    def _offset(self, seg: Segment) -> float:
        assert self.t0 is not None and seg.engine.t_first is not None
        return seg.engine.t_first - self.t0

    def _update(self, w: WindowResult, seg: Segment | None = None) -> Record:
        seg = seg or self.segment
        off = self._offset(seg)
        start, end = w.start_s + off, w.end_s + off
        self._recent.append((end, w))
        while self._recent and self._recent[0][0] <= end - self.horizon_s:
            self._recent.popleft()
        self.rolling, n = rolling_rr(self._recent, end, self.horizon_s)
        self.updates += 1
        rec = {
            "kind": "window",
            "time": wall_time(),
            "t_s": _num(end, 3),
            "window_start_s": _num(start, 3),
            "window_end_s": _num(end, 3),
            "modality": str(seg.modality),
            **{k: v for k, v in w.to_dict().items() if k not in ("start_s", "end_s")},
            "rolling_rr_bpm": _num(self.rolling, 2),
            "rolling_windows": n,
            "horizon_s": self.horizon_s,
            "status": self._status(w, seg.engine, start, end),
        }
        return self._emit(rec)

    def _status(self, w: WindowResult, engine: Engine, start: float, end: float) -> str:
        if any(a < end and b > start for a, b in self._lost):
            return "source_lost"
        if w.reason == "low_frame_rate":
            return "low_frame_rate"  # below profile.window.min_fps: unusable, no number
        if self.rolling is not None:
            return "ok"
        return "no_person" if engine.roi is None else "no_reliable_signal"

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
            "t_s": _num(t, 3),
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
        return [self._update(w) for w in self.segment.engine.finish()]

    def report(
        self, input_name: str, ended_by: EndedBy, warnings: Iterable[str] = ()
    ) -> dict[str, Any]:
        """The report ``rrmon analyze`` writes, for the segment running at the end.

        ``live`` adds the session: how it ended, updates, the last rolling rate, source
        events, modality switches and the earlier segments' windows. A session that
        ended because its source was lost has status ``source_lost``.
        """
        seg = self.segment
        reason = seg.reason
        if seg.engine.brightness is not None and "B=" not in reason:
            reason += f"; B={seg.engine.brightness:.1f}"
        switches = self.switcher.switches if self.switcher else []
        report = build_report(
            seg.engine,
            input_name=input_name,
            modality_reason=reason,
            warnings=warnings,
            extra={
                "live": {
                    "ended_by": ended_by,
                    "updates": self.updates,
                    "rolling_rr_bpm": _num(self.rolling, 2),
                    "horizon_s": self.horizon_s,
                    "source_events": self.events,
                    "modality_switches": [s.to_dict() for s in switches],
                    "segments": [
                        {
                            "modality": str(s.modality),
                            "start_s": _num(s.start_s, 3),
                            "windows": [w.to_dict() for w in s.engine.windows],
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


def paced(
    stream: Iterable[Item],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Iterator[Item]:
    """Release recorded frames at their own pace (``--realtime``): frame t at wall t."""
    origin: tuple[float, float] | None = None
    for modality, item in stream:
        if isinstance(item, SourceEvent):
            yield modality, item
            continue
        if origin is None:
            origin = (clock(), item.t)
        delay = (item.t - origin[1]) - (clock() - origin[0])
        if delay > 0:
            sleep(delay)
        yield modality, item


class JsonlSink:
    """One JSON object per line, flushed after each record (``--jsonl FILE``)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: TextIO = self.path.open("w", encoding="utf-8")

    def emit(self, record: Record) -> None:
        self._fh.write(json.dumps(record, allow_nan=False) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _fmt(v: float | None, spec: str) -> str:
    return "—" if v is None else format(v, spec)


class LiveDisplay:
    """A live-refreshing rich table of the latest updates and the rolling rate."""

    STATUS_STYLE = {"ok": "green", "source_lost": "bold red", "low_frame_rate": "red"}

    def __init__(self, console: Console, title: str, rows: int = 8) -> None:
        self.console = console
        self.title = title
        self._rows: deque[Record] = deque(maxlen=rows)
        self._head = Text("waiting for the first full window…")
        self._live = Live(console=console, auto_refresh=False, transient=False)
        self._live.start()

    def emit(self, record: Record) -> None:
        self._rows.append(record)
        if record["kind"] == "window":
            style = self.STATUS_STYLE.get(record["status"], "yellow")
            rr = _fmt(record["rolling_rr_bpm"], ".1f")
            self._head = Text.assemble(
                ("RR ", "bold"),
                (f"{rr} BPM", "bold green" if record["status"] == "ok" else "bold yellow"),
                f"  (last {record['horizon_s']:g} s, {record['rolling_windows']} windows)  ",
                (record["status"], style),
                f"  {record['modality']}  t={record['t_s']:.0f} s",
            )
        elif record["kind"] == "event" and "status" in record:
            self._head = Text(f"{record['status']}: {record['detail']}", style="bold red")
        self._live.update(Group(self._head, self._table()), refresh=True)

    def _table(self) -> Table:
        table = Table(title=self.title, expand=False)
        for col in ("t (s)", "window (s)", "SQI", "SF / P / Rac", "ok", "RR", "rolling", "status"):
            table.add_column(col)
        for r in self._rows:
            if r["kind"] != "window":
                what = r.get("event") or f"switch {r['from']} → {r['to']}"
                table.add_row(_fmt(r["t_s"], ".1f"), "", "", "", "", "", "", f"{what}")
                continue
            parts = (
                f"{_fmt(r['spectral_flatness'], '.2f')} / {_fmt(r['peak_prominence'], '.1f')}"
                f" / {_fmt(r['autocorr'], '.2f')}"
            )
            table.add_row(
                _fmt(r["t_s"], ".1f"),
                f"{r['window_start_s']:.0f}–{r['window_end_s']:.0f}",
                _fmt(r["sqi"], ".2f"),
                parts,
                "✓" if r["accepted"] else (r["reason"] or "✗"),
                _fmt(r["rr_bpm"], ".1f"),
                _fmt(r["rolling_rr_bpm"], ".1f"),
                Text(r["status"], style=self.STATUS_STYLE.get(r["status"], "yellow")),
            )
        return table

    def close(self) -> None:
        self._live.stop()
        if not self.console.is_terminal:
            self.console.line()  # a non-terminal Live leaves its last line open
