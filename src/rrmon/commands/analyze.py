"""``rrmon analyze``: a recorded video (or several cameras) in, a respiratory rate out."""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.console import Console

from rrmon.config import AUTO, MODALITY_CHOICES, PLATFORMS, load_profile
from rrmon.errors import Interrupted
from rrmon.timing import StageTimer

if TYPE_CHECKING:
    from rrmon.analysis import Request

console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)
DEMO_DIR = Path("demo-output")


def warn(lines: list[str]) -> None:
    """Print notices (e.g. outputs about to be replaced) on stderr, one line each."""
    for line in lines:
        err_console.print(f"[yellow]warning:[/] {line}", highlight=False)


def kept_telemetry(path: Path | None, since: float) -> str:
    """What an interrupted run kept of its telemetry CSV (renamed into place at exit)."""
    if path is not None and path.is_file() and path.stat().st_mtime >= since:
        return f" but the telemetry samples so far ({path})"
    return ""


def telemetry_context(path: Path | None, interval: float, timer: StageTimer) -> Any:
    """A telemetry sampler labelled by the timer's stage, or a no-op without ``path``."""
    if path is None:
        return nullcontext(None)
    from rrmon.telemetry import TelemetrySampler

    return TelemetrySampler(path, interval, stage=lambda: timer.current)


def attach_telemetry(report: dict[str, Any], tel: Any) -> Path | None:
    """Put the telemetry summary in the report; returns the CSV its figure is drawn from."""
    if tel is None:
        return None
    report["telemetry"] = tel.summary()
    return Path(tel.path)


def print_summary(report: dict[str, Any], written: Sequence[Path] = ()) -> None:
    """The short human summary: RR, status, valid windows, modality and why."""
    rr = report["rr_bpm"]
    n = len(report["windows"])
    acc = sum(w["accepted"] for w in report["windows"])
    console.print(f"RR: {_rate(rr)}   status: [bold]{report['status']}[/]")
    console.print(f"valid windows: {acc}/{n} ({100 * report['valid_window_fraction']:.0f} %)")
    console.print(f"modality: {report['modality']} — {report['modality_reason']}")
    if report.get("failure_stage"):
        console.print(f"failure stage: {report['failure_stage']}")
    print_breathing(report)
    for w in report.get("warnings", []):
        console.print(f"[yellow]warning:[/] {w}", highlight=False)
    print_written(written)


def _rate(rr: float | None) -> str:
    return f"[bold green]{rr:.1f} BPM[/]" if rr is not None else "[bold yellow]no rate[/]"


def _events(events: list[dict[str, Any]], indent: str) -> None:
    for e in events:
        end = f"{e['end_s']:.1f} s" if e["end_s"] is not None else "still going"
        console.print(
            f"{indent}[bold red]{e['type']}[/] from {e['start_s']:.1f} s to {end} "
            f"(depth {100 * e['depth']:.0f} %)"
        )


def print_breathing(report: dict[str, Any]) -> None:
    """Whether the subject breathes, each apnea or hypopnea, and with ``--people all``
    one line per person with their rate, verdict and START hint."""
    console.print(f"breathing at the end: [bold]{report['breathing']}[/]")
    _events(report["events"], "  ")
    for p in report.get("people", []):
        console.print(
            f"person {p['id']}: {_rate(p['rr_bpm'])}   status: {p['status']}   "
            f"breathing: {p['breathing']}   triage: {p['triage']}",
            highlight=False,
        )
        _events(p["events"], "    ")


def print_written(written: Sequence[Path]) -> None:
    """One ``wrote PATH`` line per file."""
    for p in written:
        console.print(f"wrote {p}", highlight=False)


def analyze_command(
    video: str = typer.Argument(
        None, help="Video file or SOURCE (bag, stream); 'demo' for the demo recording."
    ),
    modality: str = typer.Option(AUTO, help=f"One of {', '.join(MODALITY_CHOICES)}."),
    platform: str = typer.Option("generic", help=f"One of {', '.join(PLATFORMS)}."),
    pose_model: str = typer.Option(None, "--pose-model", help="Pose weights: path or name."),
    device: str = typer.Option(None, help="Pose device: cpu, cuda, cuda:0 …"),
    roi: str = typer.Option(None, help="Fixed ROI x0,y0,x1,y1 (pixels, or fractions ≤ 1)."),
    people: str = typer.Option(
        "one", help="one: the subject (largest person); all: every person in view."
    ),
    max_people: int = typer.Option(
        8, "--max-people", min=1, max=64, help="With --people all: at most this many."
    ),
    out: Path = typer.Option(None, help="Folder for report.json, windows.csv and figures."),
    json_path: Path = typer.Option(None, "--json", help="Write the report JSON here."),
    config: Path = typer.Option(None, help="YAML file overriding profile settings."),
    rgb: str = typer.Option(None, help="RGB camera recording (multi-camera selection)."),
    nir: str = typer.Option(None, help="NIR camera recording."),
    thermal: str = typer.Option(None, help="Thermal camera recording."),
    lowlight: str = typer.Option(None, help="Low-light camera recording."),
    topic: str = typer.Option(None, help="Image topic, for ROS 2 bag inputs."),
    fps: float = typer.Option(
        None,
        min=0.5,
        max=1000.0,
        help="The camera's frame rate: time the frames index/fps (raw .h264, bad timestamps).",
    ),
    no_blur: bool = typer.Option(False, "--no-blur", help="Do not blur faces in images."),
    telemetry: Path = typer.Option(None, help="Write CPU/GPU/memory/power samples (CSV)."),
    telemetry_interval: float = typer.Option(0.5, help="Telemetry sampling interval (s)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Estimate the respiratory rate of the person in a recorded video."""
    # the heavy stack (numpy, scipy, PyAV, OpenCV, matplotlib) is imported here, not at
    # start-up: `rrmon --help` and usage errors answer without it
    from rrmon.analysis import Request
    from rrmon.commands.inputs import make_inputs, parse_roi, people_overrides
    from rrmon.destinations import Outputs, check_destinations
    from rrmon.outputs import OUT_FILES, write_outputs

    demo = video == "demo" and not Path(video).exists()
    if demo:
        load_profile(platform, config)  # configuration errors before the demo's simulation
        video = str(DEMO_DIR / "demo.mp4")
    req = Request(
        inputs=make_inputs(video, modality, rgb, nir, thermal, lowlight),
        modality=modality,
        platform=platform,
        config_file=config,
        overrides=people_overrides(people, max_people),
        pose_model=pose_model,
        device=device,
        roi=parse_roi(roi),
        source_options={"topic": topic, "fps": fps},
    )
    outputs = Outputs(
        files={"--json": json_path, "--telemetry": telemetry},
        folders={"--out": (out, OUT_FILES)},
    )
    warn(check_destinations([*req.inputs.values(), config, pose_model], outputs))
    started = time.time()
    try:
        if demo:
            from rrmon.commands.demo import demo_video

            demo_video(DEMO_DIR)
        report, result, tel = _run(req, telemetry, telemetry_interval, quiet)
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted; nothing written{kept_telemetry(telemetry, started)}"
        ) from None
    csv = attach_telemetry(report, tel)
    print_summary(report)  # the result first: it is shown even if it cannot be written
    try:
        written = write_outputs(
            report, result, out, json_path, blur=not no_blur, telemetry_csv=csv if out else None
        )
    except KeyboardInterrupt:
        raise Interrupted(
            "interrupted while writing; nothing of this run written, the previous files "
            "are unchanged"
        ) from None
    print_written(written)


def _run(req: Request, telemetry: Path | None, interval: float, quiet: bool) -> tuple[Any, ...]:
    """The analysis with its progress bar and telemetry: (report, run, sampler)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from rrmon.analysis import analyze

    timer = StageTimer()
    progress = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        disable=quiet,
    )
    task = progress.add_task("decoding", total=None)

    def on_start(source: Any) -> None:
        progress.update(task, total=source.expected_frames, description=f"analysing {source.name}")

    def on_frame(_t: float) -> None:
        progress.advance(task)

    with telemetry_context(telemetry, interval, timer) as tel, progress:
        report, result = analyze(req, on_start=on_start, on_frame=on_frame, timer=timer)
    return report, result, tel


def register(app: typer.Typer) -> None:
    """Add ``analyze`` to the app."""
    app.command("analyze")(analyze_command)
