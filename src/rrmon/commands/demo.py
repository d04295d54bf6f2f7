"""``rrmon demo``: simulate a short recording with known breathing and analyse it.

The analysis is the session ``rrmon analyze`` builds (``rrmon.session.builder``) for
the video alone, with ``--out``; what is the demo's own is the simulated recording and
its printout of every window against the truth.

No download and no flags: the subject's photograph and the pose model (YOLO11n-pose as
ONNX) ship inside rrmon. The video follows the paper's protocol (normal breathing
0–30 s, breath-hold 30–50 s, deep breathing 50–70 s) on SPOT's RGB camera at 2 m,
scaled to 960×540 at 15 fps to keep the demo quick, so the report shows what happens to
the hold's windows.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from rrmon.commands.summary import console, phase_line, print_breathing, print_reasons

DEMO_VIDEO = "demo.mp4"
DEMO_SCENARIO = {
    "camera": "spot-rgb",
    "resolution": (960, 540),
    "fps": 15.0,
    "breathing": "paper",
    "duration_s": 70.0,
    "distance_m": 2.0,
    "pose": "standing",
    "seed": 7,
}


def demo_video(out: Path) -> tuple[Path, dict]:
    """The demo recording in ``out`` (simulated once, then reused) and its truth."""
    from rrmon.commands.progress import Step, written_since
    from rrmon.simulate import Scenario, simulate

    video = out / DEMO_VIDEO
    truth_path = video.with_suffix(".json")
    if video.exists() and truth_path.exists():
        truth = json.loads(truth_path.read_text())
        if truth.get("scenario", {}).get("seed") == DEMO_SCENARIO["seed"]:
            console.print(f"using the demo video already at {video}")
            return video, truth
    console.print("simulating a 70 s recording (normal / breath-hold / deep breathing)…")
    since = time.time() - 1.0  # a coarse file clock may stamp a new file a little early
    with Step(console, f"rendering {video.name}", written=lambda: written_since([video], since)):
        return video, simulate(Scenario(**DEMO_SCENARIO), video)


def demo_command(
    out: Path = typer.Option(Path("demo-output"), help="Folder for the video and report."),
) -> None:
    """Simulate a 70 s video of a person breathing (paper protocol) and analyse it."""
    from rrmon.commands.progress import analyse
    from rrmon.commands.summary import warn
    from rrmon.session.builder import build_session
    from rrmon.session.options import SessionOptions

    session = build_session(SessionOptions(video=str(out / DEMO_VIDEO), out=out))
    # a file for --out: exit 2, not 4 (demo.mp4 there is reused, not replaced)
    warn(session.check_outputs({}, streamed=frozenset()))
    _video, truth = demo_video(out)
    report, run, _tel = analyse(session, console)
    session.write(report, run, telemetry_csv=None)
    print_demo(report, truth)
    console.print(f"\nreport: {out / 'report.json'}", highlight=False)
    console.print(f"figures: {out / 'signals.png'}, {out / 'roi.png'}", highlight=False)


def print_demo(report: dict, truth: dict) -> None:
    """The demo's printout: the rate against the truth, every window, the breathing
    verdict and events, the phases, and a footnote for each reason code printed."""
    rr = report["rr_bpm"]
    console.print(
        f"\nRR: [bold green]{rr:.1f} BPM[/]" if rr is not None else "\nRR: [bold]no rate[/]",
        f"  status: [bold]{report['status']}[/]   true: {_phase_rates(truth)}",
    )
    for w in report["windows"]:
        verdict = f"{w['rr_bpm']:5.1f} BPM" if w["accepted"] else f"rejected ({w['reason']})"
        span = f"{w['start_s']:5.1f}–{w['end_s']:5.1f} s"
        console.print(f"  window {span}  SQI {w['sqi']:.2f}  {verdict}")
    print_breathing(report)
    for p in report["phases"]:  # spans that overlap neither each other nor an apnea
        console.print(f"  {phase_line(p)}")
    print_reasons(w["reason"] for w in report["windows"] if not w["accepted"])


def _phase_rates(truth: dict) -> str:
    """Mean true rate of each breathing phase of the simulated protocol."""
    rates, phases = truth["truth"]["rate_bpm"], truth["truth"]["phase"]
    parts = []
    for phase in ("normal", "hold", "deep"):
        r = [x for x, p in zip(rates, phases, strict=True) if p == phase]
        if r:
            mean = sum(r) / len(r)
            parts.append(f"{phase} {mean:.1f} BPM" if mean > 0 else f"{phase} (no breathing)")
    return ", ".join(parts)


def register(app: typer.Typer) -> None:
    """Add ``demo`` to the app."""
    app.command("demo")(demo_command)
