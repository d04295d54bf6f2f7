"""The monitor's live view: on a terminal the rolling rate and the latest updates (a rich
live table, ``LiveDisplay``); into a log or a pipe one plain line per update as it happens
(``LogLines``: a live table there would print only at the end, its last rows alone).
``terminal_sink`` picks the one for the console.
"""

from __future__ import annotations

from collections import deque

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from rrmon.sinks import Record


def _fmt(v: float | None, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def _rate(v: float | None, ci: float | None) -> str:
    """A rate with its 90 % half-width: ``16.7 ± 2.3``; ``—`` without a rate."""
    return _fmt(v, ".1f") if v is None or ci is None else f"{v:.1f} ± {ci:.1f}"


def terminal_sink(console: Console, title: str) -> LiveDisplay | LogLines:
    """The live table on a terminal, a line per update elsewhere (issue 33, item 19)."""
    return LiveDisplay(console, title) if console.is_terminal else LogLines(console, title)


def hr_text(record: Record) -> str:
    """An update's heart rate (the last 10 s), or why there is none; empty where heart
    rate is off.

    >>> hr_text({"hr_status": "ok", "hr_10s_bpm": 71.6, "hr_reason": None})
    'HR 72 BPM'
    >>> hr_text({"hr_status": "unknown", "hr_10s_bpm": None, "hr_reason": "sqi"})
    'HR — (sqi)'
    >>> hr_text({})
    ''
    """
    if "hr_status" not in record:
        return ""
    hr = record.get("hr_10s_bpm")
    if hr is None:
        return f"HR — ({record.get('hr_reason') or record['hr_status']})"
    return f"HR {round(hr)} BPM"


def update_line(record: Record) -> str:
    """One update as a log's line: a window's rates and SQI, an event, a switch; the
    heart rate beside the rates where it is measured (``hr_text``).

    >>> update_line({"kind": "window", "t_s": 20.0, "window_start_s": 5.0,
    ...     "window_end_s": 20.0, "sqi": 0.57, "spectral_flatness": 0.21,
    ...     "peak_prominence": 5.25, "autocorr": 0.61, "accepted": False,
    ...     "reason": "slower_motion", "rr_bpm": None, "rolling_rr_bpm": 16.7,
    ...     "rolling_rr_ci_bpm": 2.6, "status": "uncertain", "modality": "rgb"})
    't=20.0 s  window 5–20 s  SQI 0.57 (SF 0.21 / P 5.2 / Rac 0.61)  slower_motion  RR —  \
rolling 16.7 ± 2.6 BPM  uncertain  rgb'
    """
    t = f"t={_fmt(record.get('t_s'), '.1f')} s"
    if record["kind"] == "switch":
        return f"{t}  switch {record['from']} → {record['to']} ({record.get('reason', '')})"
    if record["kind"] != "window":
        return f"{t}  {record.get('event', record['kind'])}: {record.get('detail', '')}"
    r = record
    parts = (
        f"SF {_fmt(r['spectral_flatness'], '.2f')} / P {_fmt(r['peak_prominence'], '.1f')}"
        f" / Rac {_fmt(r['autocorr'], '.2f')}"
    )
    verdict = "accepted" if r["accepted"] else (r["reason"] or "rejected")
    who = f"person {r['person_id']}  " if r.get("person_id") is not None else ""
    hr = hr_text(r)
    return (
        f"{t}  {who}window {r['window_start_s']:.0f}–{r['window_end_s']:.0f} s  "
        f"SQI {_fmt(r['sqi'], '.2f')} ({parts})  {verdict}  RR {_fmt(r['rr_bpm'], '.1f')}  "
        f"rolling {_rate(r['rolling_rr_bpm'], r.get('rolling_rr_ci_bpm'))} BPM  "
        f"{hr + '  ' if hr else ''}{r['status']}  {r['modality']}"
    )


class LogLines:
    """One plain line per update, printed (and flushed) as it happens."""

    def __init__(self, console: Console, title: str) -> None:
        self.console = console
        self._print(title)
        self._print("waiting for the first full window…")

    def _print(self, line: str) -> None:
        self.console.print(line, markup=False, highlight=False, emoji=False, soft_wrap=True)

    def emit(self, record: Record) -> None:
        self._print(update_line(record))

    def close(self) -> None:
        pass


class LiveDisplay:
    """A live-refreshing rich table of the latest updates and the rolling rate."""

    STATUS_STYLE = {
        "ok": "green",
        "uncertain": "yellow",
        "source_lost": "bold red",
        "low_frame_rate": "red",
    }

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
            rr = _rate(record["rolling_rr_bpm"], record.get("rolling_rr_ci_bpm"))
            self._head = Text.assemble(
                ("RR ", "bold"),
                (f"{rr} BPM", "bold green" if record["status"] == "ok" else "bold yellow"),
                f"  (last {record['horizon_s']:g} s, {record['rolling_windows']} windows)  ",
                (hr_text(record) + "  ", "bold") if hr_text(record) else "",
                (record["status"], style),
                f"  {record['modality']}  t={record['t_s']:.0f} s",
            )
        elif record["kind"] == "event" and "status" in record:
            self._head = Text(f"{record['status']}: {record['detail']}", style="bold red")
        elif record["kind"] == "event":  # apnea, hypopnea, resumed; the robot moving, settled
            resumed = record["event"] in ("breathing_resumed", "robot_settled")
            self._head = Text(record["detail"], style="bold green" if resumed else "bold red")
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
                _rate(r["rolling_rr_bpm"], r.get("rolling_rr_ci_bpm")),
                Text(r["status"], style=self.STATUS_STYLE.get(r["status"], "yellow")),
            )
        return table

    def close(self) -> None:
        self._live.stop()
        if not self.console.is_terminal:
            self.console.line()  # a non-terminal Live leaves its last line open
