"""``rrmon monitor``: a rolling respiratory rate from a camera, stream, bag, topic or file.

Every 5 s step after the first full 15 s window prints one update (rich live table),
appends it to ``--jsonl``, for ROS 2 publishes it (``rrmon.sinks.ros2``, over rclpy or
DDS) and with ``--foxglove`` / ``--mcap`` serves or records it for Foxglove
(``rrmon.sinks.foxglove``); Ctrl-C ends the session with a summary and the report
``rrmon analyze`` writes (``--out``, ``--json``). See ``rrmon.session.live`` for the update
records and ``rrmon.sources`` for the SOURCE forms. Casualty reports in the DARPA Triage
Challenge's layouts go to ``--casualty-reports``, ``--report-url`` and, when publishing,
ROS 2 (``rrmon.sinks.casualty``); ``--board`` serves the casualty board
(``rrmon.triage.board``). Nothing listens on a port unless ``--foxglove`` or ``--board`` is
given.

The session is built by ``rrmon.session.builder`` from the options ``monitor`` shares
with ``analyze``; what is this command's own is the stream's pace (``--realtime``), its
reconnects and its live sinks (``rrmon.commands.monitor_sinks``).
"""

from __future__ import annotations

from contextlib import ExitStack
from typing import TYPE_CHECKING, Any

import typer
from rich.console import Console

from rrmon.commands import options as opt
from rrmon.config import AUTO
from rrmon.errors import OutputError, UsageError

if TYPE_CHECKING:
    from rrmon.commands.monitor_sinks import LiveSinks
    from rrmon.session.builder import Session
    from rrmon.session.live import Monitor

console = Console(emoji=False)
TO = "--casualty-reports or --report-url"
STREAMED = frozenset({"--jsonl", "--json", "--mcap", "--casualty-reports"})


def _summary(report: dict[str, Any]) -> None:
    live = report["live"]
    rr = report["rr_bpm"]
    acc = sum(w["accepted"] for w in report["windows"])
    rr_txt = f"[bold green]{rr:.1f} BPM[/]" if rr is not None else "[bold yellow]no rate[/]"
    console.print(
        f"session ended ({live['ended_by']}): RR {rr_txt}   status: [bold]{report['status']}[/]"
    )
    console.print(
        f"updates: {live['updates']}   accepted windows: {acc}/{len(report['windows'])}"
        f"   last rolling RR: {live['rolling_rr_bpm']}"
    )
    console.print(f"modality: {report['modality']} — {report['modality_reason']}")
    for s in live["modality_switches"]:
        console.print(f"switched {s['from']} → {s['to']} at t={s['t_s']:.1f} s ({s['reason']})")
    lost = [e for e in live["source_events"] if e["event"] != "source_resumed"]
    if lost:
        console.print(f"[yellow]source lost {len(lost)} time(s)[/]")


def monitor_command(
    ctx: typer.Context,
    source: opt.Source = None,
    rgb: opt.RgbSource = None,
    nir: opt.NirSource = None,
    thermal: opt.ThermalSource = None,
    lowlight: opt.LowlightSource = None,
    topic: opt.MonitorTopic = None,
    realtime: opt.Realtime = False,
    width: opt.Width = None,
    height: opt.Height = None,
    fps: opt.CameraFps = None,
    stall: opt.Stall = None,
    modality: opt.Modality = AUTO,
    platform: opt.Platform = "generic",
    config: opt.Config = None,
    horizon: opt.Horizon = None,
    pose_model: opt.PoseModel = None,
    device: opt.Device = None,
    roi: opt.Roi = None,
    people: opt.People = "one",
    max_people: opt.MaxPeople = 8,
    redetect: opt.Redetect = None,
    imu_topic: opt.ImuTopic = None,
    odom_topic: opt.OdomTopic = None,
    out: opt.Out = None,
    json_path: opt.FinalJson = None,
    jsonl: opt.Jsonl = None,
    no_blur: opt.NoBlurLive = False,
    telemetry: opt.Telemetry = None,
    telemetry_interval: opt.TelemetryInterval = 0.5,
    quiet: opt.QuietLive = False,
    casualty_reports: opt.CasualtyReports = None,
    location: opt.Location = None,
    casualty_format: opt.CasualtyFormat = None,
    team: opt.Team = None,
    system: opt.System = None,
    report_url: opt.ReportUrl = None,
    report_token_file: opt.ReportTokenFile = None,
    report_outbox: opt.ReportOutbox = None,
    new_mission: opt.NewMission = False,
    fix_topic: opt.LiveFixTopic = None,
    camera_info_topic: opt.LiveCameraInfoTopic = None,
    heading: opt.Heading = None,
    foxglove: opt.Foxglove = None,
    mcap: opt.Mcap = None,
    board: opt.Board = None,
    board_token_file: opt.BoardTokenFile = None,
    ros_namespace: opt.RosNamespace = None,
    ros2_transport: opt.Ros2Transport = "auto",
    ros2_qos: opt.Ros2Qos = None,
) -> None:
    """Monitor the respiratory rate live, with an update every 5 s."""
    # the heavy stack is imported here, not at start-up (see ``rrmon.commands.analyze``)
    from rrmon.commands.monitor_sinks import LiveSinks, check_live_options
    from rrmon.commands.summary import print_reasons, print_written, warn
    from rrmon.session import builder
    from rrmon.session.analysis import Run, input_fields
    from rrmon.session.options import SessionOptions
    from rrmon.sinks.foxglove import check_mcap_path

    # every parameter named as a field of SessionOptions reaches the session: ctx.params
    options = SessionOptions.of(ctx.params, video=source)
    session = builder.build_session(options, profile_first=True)
    live = check_live_options(ctx.params, list(session.request.inputs.values()))
    reporting = builder.Reporting(
        asked=live.reporting,
        to=TO,
        unplaced=f"--fix-topic places casualties for {TO}",
        located="--fix-topic places casualties; not with --location",
        source="SOURCE",
    )
    triage = session.triage(reporting, live=bool(live.ros2.specs))
    if session.options.placing and live.ros2.specs and live.ros2.transport != "dds":
        raise UsageError("--fix-topic with a ros2: input needs --ros2-transport dds")
    files = {"--jsonl": jsonl, **session.files, "--mcap": mcap}
    files["--casualty-reports"] = casualty_reports
    notices = session.check_outputs(files, STREAMED)
    if mcap is not None:
        check_mcap_path(mcap)  # before the notices: an existing file is refused, not replaced
    warn([*notices, *live.notices])
    sinks = LiveSinks(live, triage, console)
    monitor, sources, ended, warnings, tel = _run(session, sinks)
    seg = monitor.segment
    report = monitor.report(str(session.request.inputs[seg.modality]), ended, warnings)
    report.update(input_fields(session.request.inputs, sources[seg.modality]))
    sinks.describe_links(report)
    csv = session.attach_telemetry(report, tel)  # drawn into --out only
    jsonl_error = sinks.describe_deliveries(report)
    _summary(report)  # the result first: it is shown even if it cannot be written
    if not sinks.live.quiet:  # the reasons the live rows showed, explained
        windows = [*report["windows"], *(w for p in report.get("people", []) for w in p["windows"])]
        print_reasons(w["reason"] for w in windows if not w["accepted"])
    sinks.print_pending(report)
    print_written(session.write(report, Run(seg.engine, seg.log), csv))
    for error in (jsonl_error, tel.error if tel is not None else None):
        if error:
            raise OutputError(error)


def _run(session: Session, sinks: LiveSinks) -> tuple[Monitor, dict, str, list[str], Any]:
    """Open the inputs, the robot's motion and the sinks, and run the session until its
    source ends or Ctrl-C: (monitor, sources, how it ended, warnings, telemetry sampler)."""
    from rrmon.session.live import run_monitor
    from rrmon.sources.multi import MultiSource, Pacer

    o = session.options
    try:
        with ExitStack() as stack:
            sinks.open_first(stack, o.fix_topic, o.camera_info_topic)
            sources = session.open_inputs(stack, sinks.live.ros2.source_options)
            platform = session.open_platform()
            if platform is not None:
                stack.callback(platform.close)
            cameras = session.choose(sources)
            merged = MultiSource(sources)
            stack.callback(merged.close)
            sinks.open(stack, f"rrmon monitor — {merged.name}")
            monitor = sinks.monitor = session.monitor(cameras, sinks.sinks)
            pacer = Pacer(merged, merged.name) if sinks.live.realtime and not merged.live else None
            tel = stack.enter_context(session.telemetry())
            ended = run_monitor(pacer or merged, monitor)  # Ctrl-C from here on ends it
            warnings = [w for s in sources.values() for w in s.warnings] + sinks.warnings
            warnings += (pacer or merged).warnings  # frames dropped to keep up
            warnings += platform.warnings if platform is not None else []
    except KeyboardInterrupt:  # before the session started (opening a slow stream …)
        raise session.interrupted() from None
    return monitor, sources, ended, warnings, tel


def register(app: typer.Typer) -> None:
    """Add ``monitor`` to the app."""
    app.command("monitor", cls=opt.InputCommand)(monitor_command)
