"""The terminal summary of a report, shared by ``analyze``, ``demo`` and ``monitor``.

Rate, status, valid windows, modality and why, the breathing verdict with each apnea or
hypopnea, one line per person with ``--people all``, warnings, the files written; and
notices on stderr. Each reason code a summary prints (a failure stage, a rejected window's
reason) is explained in a footnote from the table of gates (``reason_notes``). Its own
module so that the commands that print it import it, not each other.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape

# emoji off and the user's text escaped: "x:smile:.mp4" and "localhost:abc" print as typed
console = Console(soft_wrap=True, emoji=False)
err_console = Console(stderr=True, soft_wrap=True, emoji=False)


def warn(lines: list[str]) -> None:
    """Print notices (e.g. outputs about to be replaced) on stderr, one line each."""
    for line in lines:
        err_console.print(f"[yellow]warning:[/] {escape(line)}", highlight=False)


def print_summary(report: dict[str, Any], written: Sequence[Path] = ()) -> None:
    """The short human summary: RR, status, valid windows, modality and why."""
    rr = report["rr_bpm"]
    n = len(report["windows"])
    acc = sum(w["accepted"] for w in report["windows"])
    rate = _rate(rr, report.get("rr_ci_bpm"), report["status"])
    console.print(f"RR: {rate}   status: [bold]{report['status']}[/]")
    if "hr_status" in report:
        console.print(heart_rate_line(report), highlight=False)
    console.print(f"valid windows: {acc}/{n} ({100 * report['valid_window_fraction']:.0f} %)")
    if len(report.get("phases") or []) > 1:  # the rate changed: each span's own rate
        for p in report["phases"]:
            console.print(f"  {phase_line(p)}", highlight=False)
    console.print(f"modality: {report['modality']} — {report['modality_reason']}")
    if report.get("failure_stage"):
        console.print(f"failure stage: {report['failure_stage']}")
    print_breathing(report)
    for w in report.get("warnings", []):
        console.print(f"[yellow]warning:[/] {escape(w)}", highlight=False)
    print_reasons([report.get("failure_stage")])
    print_written(written)


def reason_notes(codes: Iterable[str | None]) -> list[str]:
    """What each reason code of ``codes`` means, one line per distinct code in order of
    appearance, from the doc of the gate that gives it (``rrmon.breathing.gates``); a
    code no gate gives (None, a stage's name) has no line.

    >>> reason_notes(["peak_prominence", None, "peak_prominence", "nonsense"])
    ['peak_prominence: Without a prominent peak there is no rhythm to count. A hard gate, \
as above.']
    """
    from rrmon.breathing.gates import GATES

    lines = []
    for code in dict.fromkeys(c for c in codes if c):
        gates = GATES.giving(code)
        if not gates:
            continue
        note = gates[0].doc
        if len(gates) > 1:
            first = note.split(". ")[0].rstrip(".")
            others = ", ".join(g.name for g in gates[1:])
            note = f"{first}; or one of {len(gates) - 1} other gates ({others})."
        lines.append(f"{code}: {note}")
    return lines


def print_reasons(codes: Iterable[str | None]) -> None:
    """A footnote explaining each reason code printed above (``reason_notes``)."""
    lines = reason_notes(codes)
    if not lines:
        return
    console.print("reasons (`rrmon explain REASON` for what each gate reads, and its threshold):")
    for line in lines:
        console.print(f"  {escape(line)}", highlight=False)


def _rate(rr: float | None, ci: float | None = None, status: str = "ok") -> str:
    """A rate with its 90 % interval: green when ``ok``, yellow when ``uncertain``."""
    if rr is None:
        return "[bold yellow]no rate[/]"
    style = "bold green" if status == "ok" else "bold yellow"
    return f"[{style}]{rr:.1f}{'' if ci is None else f' ± {ci:.1f}'} BPM[/]"


def phase_line(phase: dict[str, Any]) -> str:
    """One phase of ``phases`` (a span of consistent breathing) with its interval and
    status, for a person to read.

    >>> phase_line({"start_s": 2.0, "end_s": 28.5, "rr_bpm": 16.7, "rr_ci_bpm": 0.62,
    ...             "status": "ok"})
    'phase   2.0– 28.5 s: [bold green]16.7 ± 0.6 BPM[/] (ok)'
    """
    rr, status = phase.get("rr_bpm"), phase.get("status")
    rate = _rate(rr, phase.get("rr_ci_bpm"), status or "ok") if rr is not None else "no rate"
    span = f"{phase['start_s']:5.1f}–{phase['end_s']:5.1f} s"
    return f"phase {span}: {rate}{f' ({status})' if status else ''}"


def heart_rate_line(entry: dict[str, Any]) -> str:
    """The heart rate beside RR: the session's rate, the last 10 s and the flags, or
    what it is and why where unmeasured.

    >>> heart_rate_line({"hr_bpm": 71.5, "hr_10s_bpm": 72.0, "hr_status": "ok",
    ...                  "hr_reason": None, "hr_flags": [], "hr_windows": [{}, {}]})
    'HR: [bold green]71.5 BPM[/]   last 10 s: 72 BPM   rated windows: 0/2'
    >>> heart_rate_line({"hr_bpm": None, "hr_10s_bpm": None, "hr_status": "not_measurable",
    ...                  "hr_reason": "thermal", "hr_flags": [], "hr_windows": []})
    'HR: [bold yellow]not_measurable[/] (thermal)'
    """
    hr = entry.get("hr_bpm")
    if hr is None:
        return f"HR: [bold yellow]{entry.get('hr_status')}[/] ({entry.get('hr_reason')})"
    recent = entry.get("hr_10s_bpm")
    windows = entry.get("hr_windows", [])
    rated = sum(w.get("status") == "ok" for w in windows)
    flags = ", ".join(entry.get("hr_flags") or [])
    return (
        f"HR: [bold green]{hr:.1f} BPM[/]   last 10 s: "
        f"{'–' if recent is None else round(recent)} BPM   rated windows: {rated}/{len(windows)}"
        + (f"   [bold red]{flags}[/]" if flags else "")
    )


def _events(events: list[dict[str, Any]], indent: str) -> None:
    for e in events:
        end = f"{e['end_s']:.1f} s" if e["end_s"] is not None else "still going"
        console.print(
            f"{indent}[bold red]{e['type']}[/] from {e['start_s']:.1f} s to {end} "
            f"(depth {100 * e['depth']:.0f} %)"
        )


def _minute(entry: dict[str, Any]) -> str:
    """The last minute's rate and respiratory distress, as the casualty report has them."""
    from rrmon.triage.start import whole_breaths

    rr = entry.get("rr_60s_bpm")
    distress = {True: "present", False: "absent", None: "unknown"}[
        entry.get("respiratory_distress")
    ]
    return f"last minute: {'–' if rr is None else whole_breaths(rr)} BPM, distress {distress}"


def print_breathing(report: dict[str, Any]) -> None:
    """Whether the subject breathes, each apnea or hypopnea, the last minute's rate and
    distress, and with ``--people all`` one line per person with their rate, verdict,
    START hint and last minute."""
    console.print(f"breathing at the end: [bold]{report['breathing']}[/]")
    if "people" not in report:
        console.print(_minute(report), highlight=False)
    _events(report["events"], "  ")
    for p in report.get("people", []):
        console.print(
            f"person {p['id']}: {_rate(p['rr_bpm'], p.get('rr_ci_bpm'), p['status'])}   "
            f"status: {p['status']}   "
            f"breathing: {p['breathing']}   triage: {p['triage']}   {_minute(p)}",
            highlight=False,
        )
        if "hr_status" in p:
            console.print(f"    {heart_rate_line(p)}", highlight=False)
        _events(p["events"], "    ")


def print_written(written: Sequence[Path]) -> None:
    """One ``wrote PATH`` line per file."""
    for p in written:
        console.print(f"wrote {escape(str(p))}", highlight=False)
