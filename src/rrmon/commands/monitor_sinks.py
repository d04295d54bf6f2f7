"""``rrmon monitor``'s own part of a session: its live options and its sinks.

``check_live_options`` checks what only a live session has (ROS 2, Foxglove, delivery
of casualty reports over HTTP, the casualty board) before anything is opened;
``LiveSinks`` opens the sinks in their order — ``--jsonl`` first (a file another
session writes is refused before any input is opened), then ROS 2 (``rrmon.sinks.ros2``),
Foxglove (``rrmon.sinks.foxglove``), the casualty reports (``rrmon.sinks.casualty``), the
board (``rrmon.triage.board``) and the terminal's live table (a line per update in a
log) — and says in the report how the session talked to each. Every sink module is
imported when it is opened: nothing listens on a port, and no DDS or Foxglove library is
loaded, unless asked.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.markup import escape

from rrmon.errors import UsageError
from rrmon.sinks import Sink

if TYPE_CHECKING:
    from rrmon.session.builder import Triage
    from rrmon.session.live import Monitor

DEFAULT_NAMESPACE = "/rrmon"


@dataclass(frozen=True)
class Ros2:
    """How the session talks to ROS 2: its ``ros2:`` inputs (``specs``), the transport
    (None: it does not), the subscriptions' QoS and the namespace it publishes under."""

    specs: tuple[str, ...]
    transport: str | None
    qos: str | None
    namespace: str | None

    @property
    def source_options(self) -> dict[str, Any]:
        """What the ``ros2:`` inputs are opened with."""
        return {"ros2_transport": self.transport, "ros2_qos": self.qos}

    @property
    def prefix(self) -> str:
        """The namespace the topics are published under."""
        from rrmon.sinks.ros2 import namespace_prefix

        return namespace_prefix(self.namespace or DEFAULT_NAMESPACE)


@dataclass(frozen=True)
class LiveOptions:
    """``monitor``'s own options, checked: ``foxglove`` and ``board`` as (host, port),
    ``delivery`` as (URL, token, outbox) for ``--report-url``; ``notices``: what to warn
    of at the start and in the report (a token file other users can read)."""

    jsonl: Path | None
    ros2: Ros2
    foxglove: tuple[str, int] | None
    mcap: Path | None
    casualty_reports: Path | None
    delivery: tuple[str, str, Any] | None
    board: tuple[str, int] | None
    board_token: str | None
    quiet: bool
    realtime: bool
    new_mission: bool = False
    notices: tuple[str, ...] = ()

    @property
    def reporting(self) -> bool:
        """Whether casualty reports go anywhere (a file, a URL)."""
        return self.casualty_reports is not None or self.delivery is not None

    @property
    def numbering(self) -> bool:
        """Whether casualties get the mission's ids (reports or the board)."""
        return self.reporting or self.board is not None


def check_live_options(params: dict[str, Any], inputs: list[str]) -> LiveOptions:
    """``monitor``'s own options from its parameters, checked (UsageError, exit 2)."""
    from rrmon.sinks.foxglove import parse_endpoint
    from rrmon.sinks.http import token_file_notice

    p = params
    ros2 = check_ros2(inputs, p["ros2_transport"], p["ros2_qos"], p["ros_namespace"])
    foxglove = parse_endpoint(p["foxglove"]) if p["foxglove"] is not None else None
    delivery = delivery_options(p["report_url"], p["report_token_file"], p["report_outbox"])
    board = parse_endpoint(p["board"], "--board") if p["board"] is not None else None
    board_token = None
    if p["board_token_file"] is not None:
        from rrmon.sinks.http import read_token

        if board is None:
            raise UsageError("--board-token-file applies to --board only")
        board_token = read_token(p["board_token_file"], "--board-token-file")
    if ros2.namespace is not None:
        from rrmon.sinks.ros2 import namespace_prefix

        namespace_prefix(ros2.namespace)  # a name ROS 2 refuses: exit 2 now, not later
    tokens = {"--report-token-file": p["report_token_file"]}  # each read by now
    tokens["--board-token-file"] = p["board_token_file"]
    notices = (token_file_notice(path, name) for name, path in tokens.items() if path)
    live = LiveOptions(
        p["jsonl"], ros2, foxglove, p["mcap"], p["casualty_reports"], delivery, board,
        board_token, p["quiet"], p["realtime"], p["new_mission"], tuple(filter(None, notices)),
    )  # fmt: skip
    if live.new_mission and not live.numbering:
        raise UsageError("--new-mission applies to --casualty-reports, --report-url and --board")
    return live


def check_ros2(inputs: list[str], transport: str, qos: str | None, namespace: str | None) -> Ros2:
    """``--ros2-transport``, ``--ros2-qos`` and ``--ros-namespace`` against the inputs."""
    from rrmon.sources.inputs import is_ros2

    specs = tuple(s for s in inputs if is_ros2(s))
    publish = namespace is not None or bool(specs)
    if qos is not None and not specs:
        raise UsageError("--ros2-qos applies to ros2: inputs only")
    if transport != "auto" and not publish:
        raise UsageError("--ros2-transport applies to ros2: inputs and --ros-namespace only")
    if not publish:
        return Ros2(specs, None, qos, namespace)
    from rrmon.sources.ros2 import resolve_transport

    return Ros2(specs, resolve_transport(transport), qos, namespace)


def delivery_options(
    url: str | None, token_file: Path | None, outbox: Path | None
) -> tuple[str, str, Any] | None:
    """``--report-url``, its token and its outbox, checked before the session starts."""
    from rrmon.sinks.http import check_report_url, read_token
    from rrmon.sinks.outbox import Outbox, default_outbox

    if url is None:
        if token_file is not None or outbox is not None:
            raise UsageError("--report-token-file and --report-outbox apply to --report-url")
        return None
    if token_file is None:
        raise UsageError("--report-url needs --report-token-file (the endpoint's token)")
    check_report_url(url)
    return url, read_token(token_file), Outbox(outbox or default_outbox(url))


class LiveSinks:
    """The sinks of one live session, opened on an ``ExitStack`` in their order.

    ``monitor`` is the session they serve, set once it is built (the casualty reports
    ask it where each casualty is, and when the session began).
    """

    def __init__(self, live: LiveOptions, triage: Triage, console: Console) -> None:
        self.live, self.triage, self.console = live, triage, console
        self.sinks: list[Sink] = []
        self.monitor: Monitor | None = None
        self.jsonl: Any = None
        self.geo: Any = None  # the fixes and intrinsics subscribed to live (ros2: inputs)
        self.publisher: Any = None
        self.fox: Any = None
        self.reporter: Any = None
        self.reports_file: Any = None
        self.http: Any = None
        self.board: Any = None
        self.board_state: Any = None  # the board's cards, a sink of the session
        self.placing = False  # casualties placed from the robot's fixes (--fix-topic)
        self.ids: Any = None  # the mission's casualty ids (rrmon.sinks.outbox.MissionIds)

    def open_first(self, stack: ExitStack, fix_topic: str | None, info_topic: str | None) -> None:
        """``--jsonl`` and the live fixes, before the images: a file another session
        writes is refused here, and no fix is missed."""
        self.placing = fix_topic is not None
        if self.live.jsonl is not None:
            from rrmon.sinks.jsonl import JsonlSink

            self.jsonl = JsonlSink(self.live.jsonl)
            stack.callback(self.jsonl.close)  # closing twice (in ``open``) is harmless
            self.sinks.append(self.jsonl)
        if fix_topic is not None and self.triage.geo is None:
            from rrmon.sources.dds import DdsGeo
            from rrmon.sources.topic import SENSOR_DATA

            assert info_topic is not None
            self.geo = DdsGeo(fix_topic, info_topic, self.live.ros2.qos or SENSOR_DATA)
            stack.callback(self.geo.close)

    def open(self, stack: ExitStack, title: str) -> None:
        """ROS 2, Foxglove, the casualty reports, the board and the live table."""
        ros2 = self.live.ros2
        if ros2.transport is not None:
            from rrmon.sinks.ros2 import open_publisher

            self.publisher = open_publisher(ros2.namespace or DEFAULT_NAMESPACE, ros2.transport)
            self.sinks.append(self.publisher)
            title += f"  [ROS 2 via {ros2.transport}]"
        if self.live.foxglove is not None or self.live.mcap is not None:
            from rrmon.sinks.foxglove import FoxgloveSink

            self.fox = FoxgloveSink(self.live.foxglove, self.live.mcap)
            self.sinks.append(self.fox)
            if self.fox.url:
                self.console.print(
                    f"Foxglove live view: {self.fox.url} (Open connection → Foxglove WebSocket)"
                )
        if self.live.numbering:
            from rrmon.sinks.outbox import MissionIds

            self.ids = MissionIds()
            if self.live.new_mission:
                self.ids.reset()
        if self.live.reporting:
            self._open_reporter()
        if self.live.board is not None:
            self._open_board(stack)
        if not self.live.quiet:  # a live table on a terminal, a line per update in a log
            from rrmon.sinks.terminal import terminal_sink

            self.sinks.append(terminal_sink(self.console, title))
        for sink in self.sinks:
            stack.callback(sink.close)

    def _open_reporter(self) -> None:
        """The casualty reports to a file, the ROS 2 topic and ``--report-url``."""
        from rrmon.sinks.casualty import CasualtyReporter, FileDelivery, TopicDelivery
        from rrmon.sinks.http import HttpDelivery

        deliveries: list[Any] = []
        if self.live.casualty_reports is not None:
            self.reports_file = FileDelivery(self.live.casualty_reports)
            deliveries.append(self.reports_file)
        if self.publisher is not None:
            deliveries.append(TopicDelivery(self.publisher))
        if self.live.delivery is not None:
            self.http = HttpDelivery(*self.live.delivery)
            deliveries.append(self.http)
            pending = len(self.http.outbox.pending())
            if pending:
                self.console.print(f"casualty reports: replaying {pending} from the outbox")
            self._print_stranded()
        self.reporter = CasualtyReporter(
            deliveries,
            layout=self.triage.layout,
            location=self.triage.where,
            locate=self._locate if self.placing else None,
            source_t0=lambda: self._session().t0,
            ids=self.ids,
        )
        self.sinks.append(self.reporter)

    def _print_stranded(self) -> None:
        """One line for each other URL's outbox that still holds reports (a --report-url
        typo fixed leaves them there): how many, for which URL, and what to do."""
        from rrmon.sinks.outbox import stranded_outboxes

        assert self.http is not None
        for folder, n, url in stranded_outboxes(self.http.outbox.folder):
            was = url if url is not None else "an earlier --report-url (not recorded)"
            self.console.print(
                f"[yellow]casualty reports: {n} for {escape(was)} wait unsent in "
                f"{escape(str(folder))}[/]: add --report-outbox {escape(str(folder))} to send "
                "them to this --report-url, or remove that folder",
                highlight=False,
                soft_wrap=True,
            )

    def _open_board(self, stack: ExitStack) -> None:
        """The casualty board's server, fed by its state as a sink."""
        from rrmon.triage.board.app import BoardServer
        from rrmon.triage.board.state import CasualtyBoard

        assert self.live.board is not None
        state = self.board_state = CasualtyBoard(self.ids)
        self.board = BoardServer(state, *self.live.board, token=self.live.board_token)
        stack.callback(self.board.close)
        self.sinks.append(state)
        self.console.print(f"casualty board: {self.board.url}", highlight=False)

    def _session(self) -> Monitor:
        assert self.monitor is not None, "the sinks serve a session once it is built"
        return self.monitor

    def _locate(self, cid: int, t_s: float) -> Any:
        """Where casualty ``cid`` is at session time ``t_s``: its box now, the fix then
        (none without fixes: no CameraInfo yet from a live topic)."""
        from rrmon.sources.navsat import locate_people
        from rrmon.triage.casualty import SINGLE_SUBJECT_ID

        monitor = self._session()
        geo = self.geo.live.geo() if self.geo is not None else self.triage.geo
        engine = monitor.segment.engine
        if engine.profile.pose.people == "all":
            subject = next((s for s in engine.tracker.subjects() if s.track_id == cid), None)
        else:
            subject = engine.subject if cid == SINGLE_SUBJECT_ID else None
        person = subject.record.person if subject is not None else None
        if geo is None or person is None or monitor.t0 is None:
            return None
        heading = self.triage.heading
        return locate_people(geo, heading, {cid: person.box}, {cid: monitor.t0 + t_s}).get(cid)

    @property
    def warnings(self) -> list[str]:
        """What the live fixes' subscription, or the bag's fixes, warn of."""
        if self.geo is not None:
            return self.geo.warnings()
        return list(getattr(self.triage.geo, "warnings", None) or [])

    def describe_links(self, report: dict[str, Any]) -> None:
        """The report's ``ros2`` and ``foxglove``: how the session talked to them."""
        ros2 = self.live.ros2
        if ros2.transport is not None:
            from rrmon.sinks.ros2 import REPORT_TOPIC, TOPICS
            from rrmon.sources.dds import domain_id
            from rrmon.sources.topic import SENSOR_DATA

            section = {
                "transport": ros2.transport,
                "domain_id": domain_id(),
                "subscribed": [s.removeprefix("ros2:") for s in ros2.specs],
                "qos": (ros2.qos or SENSOR_DATA) if ros2.specs else None,
                "published": [f"{ros2.prefix}/{t}" for t in TOPICS],
            }
            if self.geo is not None:
                section["subscribed"] += [self.geo.fix_topic, self.geo.info_topic]
            if self.reporter is not None:
                section["published"].append(f"{ros2.prefix}/{REPORT_TOPIC}")
            report["ros2"] = section
        if self.fox is not None:
            report["foxglove"] = self.fox.describe()

    def describe_deliveries(self, report: dict[str, Any]) -> str | None:
        """The report's ``casualty_reports`` and ``board``, and every output's problems as
        warnings (the reporter's deliveries, outbox and schema notes; the recording; the
        board; a token file others can read); returns the first output that failed to
        write (``--jsonl``, the reports file, ``--mcap``), which ends the command with
        exit 5."""
        found = list(self.live.notices)
        if self.reporter is not None:
            path = self.live.casualty_reports
            report["casualty_reports"] = {
                "reports": self.reporter.reports,
                "file": str(path) if path is not None else None,
                "http": self.http.describe() if self.http is not None else None,
            }
            found += self.reporter.warnings
        if self.board is not None:
            report["board"] = {"url": self.board.url, "token": self.board.token is not None}
            found += self.board_state.warnings
        if self.ids is not None:
            report["casualty_ids"] = {
                "counter": str(self.ids.path),
                "ids": {str(pid): cid for pid, cid in sorted(self.ids.assigned.items())},
            }
            found += [self.ids.error] if self.ids.error else []
        if self.fox is not None:
            found += self.fox.warnings
        failed = [
            error
            for error in (
                self.jsonl.error if self.jsonl is not None else None,
                self.reports_file.error if self.reports_file is not None else None,
                self.fox.error if self.fox is not None else None,
            )
            if error
        ]
        report["warnings"] = list(dict.fromkeys([*report["warnings"], *found, *failed]))
        return failed[0] if failed else None

    def print_pending(self, report: dict[str, Any]) -> None:
        """Reports ``--report-url`` has not acknowledged yet, kept for the next start."""
        if self.http is None or not report["casualty_reports"]["http"]["pending"]:
            return
        h = report["casualty_reports"]["http"]
        self.console.print(
            f"[yellow]casualty reports: {h['pending']} not yet acknowledged by {h['url']}, "
            f"kept in {h['outbox']} and sent on the next start[/] ({h['last_error']})",
            highlight=False,
        )
