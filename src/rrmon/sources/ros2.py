"""Live ROS 2 image topics: one source, two transports (rclpy or plain DDS).

``ros2:/topic`` is a ``rrmon.sources.topic.TopicSource`` (the type discovered from the
graph, frames timed by ``header.stamp``, stall events, QoS) on one of two transports
that carry the same messages:

* ``rclpy`` (``Ros2Source``, here): a ROS 2 node; rclpy comes with a ROS 2
  installation, not from PyPI.
* ``dds`` (``rrmon.sources.dds.DdsSource``): the ``cyclonedds`` package speaking ROS 2's
  wire conventions (``rt/`` topics, ROS 2 IDL types, CDR), so ``pip install`` is enough.

``resolve_transport("auto")`` picks rclpy when it can be imported, DDS otherwise;
``open_ros2_source`` opens the topic on the chosen one. The shared interface lives in
``rrmon.sources.topic``, so neither transport imports the other.
"""

from __future__ import annotations

import threading
import time
from types import ModuleType
from typing import Any

from rrmon.errors import InputError, UsageError
from rrmon.sources.rosbag import COMPRESSED, IMAGE_TYPES
from rrmon.sources.topic import (
    DISCOVER_S,
    RELIABLE_DEPTH,
    SENSOR_DATA,
    TRANSPORT_CHOICES,
    TopicSource,
    Transport,
)

NO_RCLPY = (
    "ROS 2 is not available: rclpy cannot be imported. Source your ROS 2 installation "
    "(e.g. `source /opt/ros/humble/setup.bash`) in this shell, with a Python that matches "
    "it; rclpy is not installable from PyPI. Without it, --ros2-transport dds talks to "
    "ROS 2 over DDS directly; recorded bags work without ROS 2."
)


def require_rclpy() -> ModuleType:
    """The ``rclpy`` module, initialised, or an ``InputError`` explaining how to get it."""
    try:
        import rclpy
    except ImportError:
        raise InputError(NO_RCLPY) from None
    if not rclpy.ok():
        rclpy.init()
    return rclpy


def _rclpy_importable() -> bool:
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_transport(choice: str = "auto") -> Transport:
    """``auto`` → ``rclpy`` when it imports, else ``dds``; ``rclpy``/``dds`` are checked."""
    if choice not in TRANSPORT_CHOICES:
        raise UsageError(f"--ros2-transport {choice}: use one of {', '.join(TRANSPORT_CHOICES)}")
    if choice == "rclpy" or (choice == "auto" and _rclpy_importable()):
        require_rclpy()
        return "rclpy"
    from rrmon.sources.dds import require_cyclonedds

    require_cyclonedds()
    return "dds"


def _spin(rclpy: ModuleType, node: Any, stop: threading.Event) -> None:
    while not stop.is_set() and rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)


class Ros2Source(TopicSource):
    """A live ROS 2 image topic through rclpy; iterate to get ``Frame`` objects."""

    transport: Transport = "rclpy"

    def __init__(self, topic: str, stall_s: float = 5.0, qos: str = SENSOR_DATA) -> None:
        super().__init__(topic, stall_s, qos)
        rclpy = require_rclpy()
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

        self._rclpy = rclpy
        self._node = rclpy.create_node("rrmon_monitor")
        msgtype = self._discover()
        if msgtype == COMPRESSED:
            from sensor_msgs.msg import CompressedImage as MsgClass
        else:
            from sensor_msgs.msg import Image as MsgClass
        self._start(msgtype)
        profile = (
            qos_profile_sensor_data
            if self.qos == SENSOR_DATA
            else QoSProfile(depth=RELIABLE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        )
        self._node.create_subscription(MsgClass, topic, self._offer, profile)
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=_spin, args=(rclpy, self._node, self._stop), daemon=True
        )
        self._thread.start()

    def _discover(self) -> str:
        """The topic's message type, waiting up to ``DISCOVER_S`` for it to be advertised."""
        deadline = time.monotonic() + DISCOVER_S
        images: dict[str, str] = {}
        while time.monotonic() < deadline:
            found = dict(self._node.get_topic_names_and_types())
            images = {n: t for n, ts in found.items() for t in ts if t in IMAGE_TYPES}
            if self.topic in images:
                return images[self.topic]
            self._rclpy.spin_once(self._node, timeout_sec=0.2)
        present = ", ".join(sorted(images)) or "none"
        self._node.destroy_node()
        raise InputError(
            f"{self.name}: no image topic '{self.topic}' within {DISCOVER_S:g} s; "
            f"image topics present: {present}"
        )

    def _shutdown(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._node.destroy_node()


def open_ros2_source(
    topic: str, transport: str = "auto", stall_s: float = 5.0, qos: str = SENSOR_DATA
) -> TopicSource:
    """``ros2:TOPIC`` on the chosen transport (see ``resolve_transport``)."""
    if resolve_transport(transport) == "rclpy":
        return Ros2Source(topic, stall_s=stall_s, qos=qos)
    from rrmon.sources.dds import DdsSource

    return DdsSource(topic, stall_s=stall_s, qos=qos)
