"""Publishing the monitor's updates on ROS 2 topics, over rclpy or plain DDS.

Under ``<namespace>`` (``/rrmon`` by default):

* ``rr_bpm``: the rolling rate as ``std_msgs/msg/Float32`` on every window update, NaN
  while there is none;
* ``status``: every record (windows, events, modality switches) as JSON in
  ``std_msgs/msg/String``;
* ``events``: the ``event`` records only (source lost and resumed; apnea and other
  alarms as they are added), as JSON in ``std_msgs/msg/String``;
* ``casualty_reports``: with casualty reports on, each report (``rrmon.sinks.casualty``)
  as JSON in ``std_msgs/msg/String``, made on the first one (``publish_report``).

``open_publisher(namespace, transport)`` builds the sink for ``rclpy`` (``Ros2Publisher``,
a ROS 2 node) or ``dds`` (``DdsPublisher``, ``cyclonedds`` with ROS 2's conventions, see
``rrmon.sources.dds``). Both use ROS 2's default publisher QoS: reliable, keep last 10.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from rrmon.errors import UsageError
from rrmon.sinks import Record
from rrmon.sources.ros2 import require_rclpy, resolve_transport
from rrmon.sources.topic import RELIABLE_DEPTH, Transport

TOPICS = ("rr_bpm", "status", "events")
REPORT_TOPIC = "casualty_reports"
ACK_S = 1.0


_NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def namespace_prefix(namespace: str) -> str:
    """``rrmon``, ``/rrmon/`` → ``/rrmon``; ``/`` or empty → the root (``""``).

    Raises ``UsageError`` for a name ROS 2 refuses (a space, ``-``, a token that starts
    with a digit, ``//``): ROS 2 names are tokens of letters, digits and ``_``.
    """
    ns = namespace.strip("/")
    bad = [t for t in ns.split("/") if not _NAME_TOKEN.fullmatch(t)] if ns else []
    if bad:
        raise UsageError(
            f"--ros-namespace {namespace!r}: not a ROS 2 name ({bad[0]!r}); use letters, "
            "digits and _ between slashes, not starting with a digit, e.g. /rrmon/robot_1"
        )
    return "/" + ns if ns else ""


def payloads(record: Record) -> tuple[float | None, str, str | None]:
    """What one record publishes: (rr_bpm or None, status JSON, events JSON or None).

    rr_bpm is given for window records only: the rolling rate, NaN while there is none.
    """
    text = json.dumps(record, allow_nan=False)
    rr = None
    if record["kind"] == "window":
        value = record["rolling_rr_bpm"]
        rr = math.nan if value is None else float(value)
    return rr, text, text if record["kind"] == "event" else None


class Ros2Publisher:
    """The sink over rclpy: a ``rrmon_publisher`` node (needs a sourced ROS 2)."""

    transport: Transport = "rclpy"

    def __init__(self, namespace: str = "/rrmon") -> None:
        rclpy = require_rclpy()
        from std_msgs.msg import Float32, String

        ns = namespace_prefix(namespace)
        self.namespace = ns or "/"
        self._float, self._string = Float32, String
        self._node = rclpy.create_node("rrmon_publisher")
        self._rr = self._node.create_publisher(Float32, f"{ns}/rr_bpm", RELIABLE_DEPTH)
        self._status = self._node.create_publisher(String, f"{ns}/status", RELIABLE_DEPTH)
        self._events = self._node.create_publisher(String, f"{ns}/events", RELIABLE_DEPTH)
        self._reports: Any = None

    def publish_report(self, text: str) -> None:
        """One casualty report (JSON) on ``casualty_reports``."""
        if self._reports is None:
            topic = f"{namespace_prefix(self.namespace)}/{REPORT_TOPIC}"
            self._reports = self._node.create_publisher(self._string, topic, RELIABLE_DEPTH)
        self._reports.publish(self._string(data=text))

    def emit(self, record: Record) -> None:
        rr, status, event = payloads(record)
        if rr is not None:
            self._rr.publish(self._float(data=rr))
        self._status.publish(self._string(data=status))
        if event is not None:
            self._events.publish(self._string(data=event))

    def close(self) -> None:
        self._node.destroy_node()


class DdsPublisher:
    """The sink over DDS: ``rt<ns>/rr_bpm`` etc. with ROS 2's types (no ROS install)."""

    transport: Transport = "dds"

    def __init__(self, namespace: str = "/rrmon") -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        from rrmon.sources.dds import domain_id, participant, writer_qos
        from rrmon.sources.ros2_types import Float32_, String_, dds_topic

        ns = namespace_prefix(namespace)
        self.namespace = ns or "/"
        self.domain_id = domain_id()
        dp = participant(self.domain_id)
        qos = writer_qos()
        self._float, self._string = Float32_, String_

        def writer(name: str, cls: type) -> Any:
            return DataWriter(dp, Topic(dp, dds_topic(f"{ns}/{name}"), cls), qos=qos)

        self._writer = writer
        self._rr = writer("rr_bpm", Float32_)
        self._status = writer("status", String_)
        self._events = writer("events", String_)
        self._reports: Any = None

    def publish_report(self, text: str) -> None:
        """One casualty report (JSON) on ``casualty_reports``."""
        if self._reports is None:
            self._reports = self._writer(REPORT_TOPIC, self._string)
        self._reports.write(self._string(text))

    def emit(self, record: Record) -> None:
        rr, status, event = payloads(record)
        if rr is not None:
            self._rr.write(self._float(rr))
        self._status.write(self._string(status))
        if event is not None:
            self._events.write(self._string(event))

    def close(self) -> None:
        """Give reliable readers up to ``ACK_S`` to acknowledge, then drop the writers."""
        from cyclonedds.util import duration

        for w in (self._rr, self._status, self._events, self._reports):
            if w is not None:
                w.wait_for_acks(duration(seconds=ACK_S))
        self._rr = self._status = self._events = self._reports = None  # deleted with them


def open_publisher(
    namespace: str = "/rrmon", transport: str = "auto"
) -> Ros2Publisher | DdsPublisher:
    """The ROS 2 publishing sink on ``transport`` (``auto``: rclpy if importable, else DDS)."""
    if resolve_transport(transport) == "rclpy":
        return Ros2Publisher(namespace)
    return DdsPublisher(namespace)
