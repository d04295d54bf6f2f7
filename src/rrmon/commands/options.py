"""The options of ``rrmon analyze`` and ``rrmon monitor``, declared once, grouped by purpose.

Each option is an ``Annotated`` type whose ``rich_help_panel`` puts it in one of the
panels of ``--help`` (``PANELS``): what to read, how to measure, whom, the robot's own
motion, where results go, the casualty reports, and for ``monitor`` the live view, the
casualty board and ROS 2. Where the two commands say the same, the declaration is
shared; where a word differs (a "recording" for ``analyze``, a "SOURCE" for ``monitor``)
each has its own. The parameter names are ``rrmon.session.options.SessionOptions``'s
fields, which the commands build from them.

Square brackets in help texts are escaped (``\\[``): typer reads help as rich markup.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand

from rrmon.config import MODALITY_CHOICES, PLATFORMS

INPUT = "Input"
METHOD = "Method"
PEOPLE = "People"
MOTION = "Robot motion"
OUTPUTS = "Outputs"
REPORTS = "Triage reports"
LIVE = "Live view"
BOARD = "Board"
ROS2 = "ROS 2"
PANELS = (INPUT, METHOD, PEOPLE, MOTION, OUTPUTS, REPORTS, LIVE, BOARD, ROS2)
"""The panels of ``--help``, in the order ``monitor`` shows them (``analyze``: a subset)."""

CAMERAS_INSTEAD = "Required, unless --rgb/--nir/--thermal/--lowlight name the cameras."


class NumberRange:
    """Parse a number option's text and refuse it outside ``[min, max]``, nan and inf first.

    typer's own range check (``min=``, ``max=``) lets a float ``nan`` through (typer
    < 0.17: every comparison with nan is false) or calls it out of range ("Input should be
    less than or equal to 360", typer ≥ 0.17), and takes ``inf`` where only a lower bound
    is set. A value that is not a finite number is refused as such, with the option's
    name (click adds it to ``BadParameter``). ``number`` is the option's type, ``float``
    or ``int``; typer still shows the range in ``--help`` from the same ``min``/``max``.
    """

    def __init__(
        self, min: float | None = None, max: float | None = None, number: type = float
    ) -> None:
        self.min, self.max, self.number = min, max, number
        self.__name__ = number.__name__  # typer names a parser's type after it

    def __call__(self, value: Any) -> Any:
        kind = "a whole number" if self.number is int else "a number"
        try:
            parsed = self.number(value)
        except (TypeError, ValueError):
            raise typer.BadParameter(f"{value!r} is not {kind}") from None
        if not math.isfinite(parsed):
            raise typer.BadParameter(f"{value!r} is not {kind}")
        low = self.min is not None and parsed < self.min
        high = self.max is not None and parsed > self.max
        if low or high:
            raise typer.BadParameter(f"{value} is not in the range {self.describe()}")
        return parsed

    def describe(self) -> str:
        """The range as typer's help writes it: ``0<=x<=360``, ``x>=16.0``."""
        low = "" if self.min is None else f"{self.min}<="
        high = "" if self.max is None else f"<={self.max}"
        return f"{low}x{high}" if low and high else f"x>={self.min}" if low else f"x{high}"


def option(panel: str, help: str, *decls: str, **kwargs: Any) -> Any:
    """A ``typer.Option`` in ``panel`` of ``--help``.

    An option with ``min``/``max`` is parsed by ``NumberRange`` (a float unless
    ``number=int``), which refuses nan and inf as "not a number".
    """
    number = kwargs.pop("number", float)
    if "min" in kwargs or "max" in kwargs:
        kwargs.setdefault("parser", NumberRange(kwargs.get("min"), kwargs.get("max"), number))
    return typer.Option(*decls, help=help, rich_help_panel=panel, **kwargs)


class InputCommand(TyperCommand):
    """A command whose input argument reads as required in its usage line.

    VIDEO (``analyze``) and SOURCE (``monitor``) are optional to the parser only because
    ``--rgb/--nir/--thermal/--lowlight`` may name the cameras instead; a command line
    with neither is refused (``rrmon.session.options.make_inputs``, exit 2). The usage
    line shows the argument as typer shows a required one, and its help says so.
    """

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        """``[OPTIONS]`` and the arguments, the input argument as a required one."""
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument) and not param.required:
                param = copy.copy(param)
                param.required = True
            pieces.extend(param.get_usage_pieces(ctx))
        return pieces


# --- Input -----------------------------------------------------------------------------

Video = Annotated[
    str | None,
    typer.Argument(
        help=f"Video file or SOURCE (bag, stream); 'demo' for the demo recording. "
        f"{CAMERAS_INSTEAD}",
    ),
]
Source = Annotated[
    str | None,
    typer.Argument(
        help=f"Video, camera:N, /dev/videoN, URL, bag or ros2:/topic. {CAMERAS_INSTEAD}",
    ),
]
RgbFile = Annotated[
    str | None, option(INPUT, "RGB camera recording (multi-camera selection).", "--rgb")
]
NirFile = Annotated[str | None, option(INPUT, "NIR camera recording.", "--nir")]
ThermalFile = Annotated[str | None, option(INPUT, "Thermal camera recording.", "--thermal")]
LowlightFile = Annotated[str | None, option(INPUT, "Low-light camera recording.", "--lowlight")]
RgbSource = Annotated[
    str | None, option(INPUT, "RGB camera SOURCE (multi-camera selection).", "--rgb")
]
NirSource = Annotated[str | None, option(INPUT, "NIR camera SOURCE.", "--nir")]
ThermalSource = Annotated[str | None, option(INPUT, "Thermal camera SOURCE.", "--thermal")]
LowlightSource = Annotated[str | None, option(INPUT, "Low-light camera SOURCE.", "--lowlight")]
BagTopic = Annotated[str | None, option(INPUT, "Image topic, for ROS 2 bag inputs.", "--topic")]
MonitorTopic = Annotated[str | None, option(INPUT, "Image topic of a ROS 2 bag.", "--topic")]
FileFps = Annotated[
    float | None,
    option(
        INPUT,
        "The camera's frame rate: time the frames index/fps (raw .h264, bad timestamps).",
        "--fps",
        min=0.5,
        max=1000.0,
    ),
]
CameraFps = Annotated[float | None, option(INPUT, "Camera frame rate to request.", "--fps")]
Width = Annotated[int | None, option(INPUT, "Camera frame width to request.", "--width")]
Height = Annotated[int | None, option(INPUT, "Camera frame height to request.", "--height")]
Realtime = Annotated[bool, option(INPUT, "Replay a recording at its own pace.", "--realtime")]
Stall = Annotated[
    float | None,
    option(INPUT, "Seconds without frames before a live source is lost \\[5].", "--stall"),
]

# --- Method ----------------------------------------------------------------------------

Modality = Annotated[str, option(METHOD, f"One of {', '.join(MODALITY_CHOICES)}.", "--modality")]
Platform = Annotated[str, option(METHOD, f"One of {', '.join(PLATFORMS)}.", "--platform")]
Config = Annotated[
    Path | None, option(METHOD, "YAML file overriding profile settings.", "--config")
]
Horizon = Annotated[
    float | None,
    option(METHOD, "Rolling-RR horizon in seconds \\[profile: 60].", "--horizon"),
]

# --- People ----------------------------------------------------------------------------

PoseModel = Annotated[str | None, option(PEOPLE, "Pose weights: path or name.", "--pose-model")]
Device = Annotated[str | None, option(PEOPLE, "Pose device: cpu, cuda, cuda:0 …", "--device")]
Roi = Annotated[
    str | None, option(PEOPLE, "Fixed ROI x0,y0,x1,y1 (pixels, or fractions ≤ 1).", "--roi")
]
People = Annotated[
    str,
    option(PEOPLE, "one: the subject (largest person); all: every person in view.", "--people"),
]
MaxPeople = Annotated[
    int,
    option(
        PEOPLE, "With --people all: at most this many.", "--max-people", min=1, max=64, number=int
    ),
]
Redetect = Annotated[
    float | None,
    option(PEOPLE, "Re-run pose every SECONDS \\[profile: 10]; 0 = never.", "--redetect"),
]

# --- Robot motion ----------------------------------------------------------------------

ImuTopic = Annotated[
    str | None,
    option(MOTION, "Bag or ros2: input: the robot's sensor_msgs/Imu topic.", "--imu-topic"),
]
OdomTopic = Annotated[
    str | None,
    option(MOTION, "Bag or ros2: input: the robot's nav_msgs/Odometry topic.", "--odom-topic"),
]

# --- Outputs ---------------------------------------------------------------------------

Out = Annotated[
    Path | None,
    option(OUTPUTS, "Folder for report.json, windows.csv and figures.", "--out"),
]
Telemetry = Annotated[
    Path | None,
    option(OUTPUTS, "Write CPU/GPU/memory/power samples (CSV).", "--telemetry"),
]
TelemetryInterval = Annotated[
    float, option(OUTPUTS, "Telemetry sampling interval (s).", "--telemetry-interval")
]

# --- Triage reports --------------------------------------------------------------------

Location = Annotated[
    str | None,
    option(REPORTS, "Casualties' location, for reports.", "--location", metavar="LAT,LON[,ALT]"),
]
CasualtyFormat = Annotated[
    str | None,
    option(
        REPORTS,
        "Casualty report layout: DTC Systems track \\[systems], or the DTC scorer's.",
        "--casualty-format",
        metavar="systems|scorer",
    ),
]
Team = Annotated[str | None, option(REPORTS, "Team name, for systems-layout reports.", "--team")]
System = Annotated[
    str | None,
    option(REPORTS, "Reporting system: a name (systems), the drone_id (scorer).", "--system"),
]
Heading = Annotated[
    float | None,
    option(REPORTS, "Compass bearing of the camera's axis (deg).", "--heading", min=0, max=360),
]

# --- what one command says its own way -------------------------------------------------

ReportJson = Annotated[Path | None, option(OUTPUTS, "Write the report JSON here.", "--json")]
FinalJson = Annotated[Path | None, option(OUTPUTS, "Write the final report JSON here.", "--json")]
Jsonl = Annotated[
    Path | None,
    option(OUTPUTS, "Write one JSON object per update here (flushed).", "--jsonl"),
]
NoBlurFile = Annotated[bool, option(OUTPUTS, "Do not blur faces in images.", "--no-blur")]
NoBlurLive = Annotated[
    bool,
    option(OUTPUTS, "Do not blur the images (roi.png, the Foxglove /rrmon/roi).", "--no-blur"),
]
QuietFile = Annotated[bool, option(OUTPUTS, "No progress bar.", "--quiet", "-q")]
QuietLive = Annotated[bool, option(OUTPUTS, "No live table.", "--quiet", "-q")]
CasualtyReport = Annotated[
    Path | None,
    option(
        REPORTS,
        "Write the casualty reports (DARPA Triage Challenge) here: a JSON list.",
        "--casualty-report",
    ),
]
CasualtyReports = Annotated[
    Path | None,
    option(
        REPORTS,
        "Write casualty reports (DARPA Triage Challenge) here, one JSON per line.",
        "--casualty-reports",
    ),
]
BagFixTopic = Annotated[
    str | None,
    option(REPORTS, "Bag input: NavSatFix topic, to place each casualty.", "--fix-topic"),
]
BagCameraInfoTopic = Annotated[
    str | None,
    option(REPORTS, "Bag input: the camera's CameraInfo topic.", "--camera-info-topic"),
]
LiveFixTopic = Annotated[
    str | None,
    option(REPORTS, "Bag or ros2: input: NavSatFix topic, to place casualties.", "--fix-topic"),
]
LiveCameraInfoTopic = Annotated[
    str | None,
    option(REPORTS, "Bag or ros2: input: the camera's CameraInfo topic.", "--camera-info-topic"),
]

# --- monitor: delivery, live view, board, ROS 2 ----------------------------------------

ReportUrl = Annotated[
    str | None,
    option(REPORTS, "POST each casualty report to this URL (needs a token).", "--report-url"),
]
ReportTokenFile = Annotated[
    Path | None,
    option(REPORTS, "File holding the --report-url bearer token.", "--report-token-file"),
]
NewMission = Annotated[
    bool,
    option(
        REPORTS,
        "Number casualties from 1 again (else a mission's sessions go on counting).",
        "--new-mission",
    ),
]
ReportOutbox = Annotated[
    Path | None,
    option(
        REPORTS,
        "Folder of reports not yet acknowledged \\[~/.local/state/rrmon/outbox/…].",
        "--report-outbox",
    ),
]
Foxglove = Annotated[
    str | None,
    option(
        LIVE,
        "Serve the live view to Foxglove over WebSocket (on 127.0.0.1 unless HOST).",
        "--foxglove",
        metavar="[HOST:]PORT",
    ),
]
Mcap = Annotated[
    Path | None, option(LIVE, "Record the Foxglove channels to this new MCAP file.", "--mcap")
]
Board = Annotated[
    str | None,
    option(
        BOARD,
        "Serve the casualty board on this port (on 127.0.0.1 unless HOST).",
        "--board",
        metavar="[HOST:]PORT",
    ),
]
BoardTokenFile = Annotated[
    Path | None,
    option(BOARD, "File holding the board's token (needed off 127.0.0.1).", "--board-token-file"),
]
RosNamespace = Annotated[
    str | None,
    option(
        ROS2,
        "Publish rr_bpm, status, events under this ROS 2 namespace (default /rrmon).",
        "--ros-namespace",
    ),
]
Ros2Transport = Annotated[
    str,
    option(
        ROS2, "ROS 2 via auto (rclpy if importable, else dds), rclpy or dds.", "--ros2-transport"
    ),
]
Ros2Qos = Annotated[
    str | None,
    option(
        ROS2,
        "ros2: subscription QoS: sensor_data (best effort, keep last 5) or reliable.",
        "--ros2-qos",
    ),
]
