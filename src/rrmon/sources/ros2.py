"""Live ROS 2 image topics: one source, two transports (rclpy or plain DDS).

Paper §III-A names "ROS 2 image topics" as an acquisition interface. ``ros2:/topic``
subscribes to a ``sensor_msgs/msg/Image`` or ``CompressedImage`` topic (the type is
discovered from the graph), timing frames by ``header.stamp``; messages are decoded
exactly as in recorded bags (``rrmon.sources.rosbag``). No message for ``stall_s`` emits
``source_lost`` (DDS reconnects by itself, so the subscriber simply keeps waiting) and
the next message ``source_resumed``.

Two transports carry the same messages:

* ``rclpy`` (``Ros2Source``): a ROS 2 node; rclpy comes with a ROS 2 installation, not
  from PyPI.
* ``dds`` (``rrmon.sources.dds.DdsSource``): the ``cyclonedds`` package speaking ROS 2's
  wire conventions (``rt/`` topics, ROS 2 IDL types, CDR), so ``pip install`` is enough.

``resolve_transport("auto")`` picks rclpy when it can be imported, DDS otherwise;
``open_ros2_source`` opens the topic on the chosen one. QoS is the sensor-data profile
(best effort, keep last 5) unless ``qos="reliable"`` (reliable, keep last 10); a best-
effort subscriber matches publishers of either kind, a reliable one only reliable ones.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Iterator
from types import ModuleType
from typing import Any, Literal

from rrmon.errors import InputError, UsageError
from rrmon.frames import Frame
from rrmon.sources import EventHandler, SourceEvent
from rrmon.sources.rosbag import COMPRESSED, IMAGE_TYPES, ImageDecoder, stamp_s

log = logging.getLogger(__name__)

Transport = Literal["rclpy", "dds"]
TRANSPORT_CHOICES = ("auto", "rclpy", "dds")
SENSOR_DATA, RELIABLE = "sensor_data", "reliable"
QOS_CHOICES = (SENSOR_DATA, RELIABLE)
SENSOR_DEPTH, RELIABLE_DEPTH = 5, 10  # rmw's sensor-data and default profiles
DISCOVER_S = 10.0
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


def check_qos(qos: str) -> str:
    """``qos`` when it is one of ``QOS_CHOICES``, else a ``UsageError``."""
    if qos not in QOS_CHOICES:
        raise UsageError(f"--ros2-qos {qos}: use one of {', '.join(QOS_CHOICES)}")
    return qos


class TopicSource:
    """What both transports share: a message queue, replay buffer, stall events.

    A transport calls ``_offer(msg)`` from its receiving thread for every message and
    ``_start(msgtype)`` once it knows the topic's type; ``_shutdown`` releases it.
    """

    live = True
    expected_frames = None
    transport: Transport

    def __init__(self, topic: str, stall_s: float = 5.0, qos: str = SENSOR_DATA) -> None:
        if not topic.startswith("/"):
            raise InputError(f"ros2:{topic}: give the topic's full name, e.g. ros2:/camera/image")
        self.topic = topic
        self.name = f"ros2:{topic}"
        self.stall_s = stall_s
        self.qos = check_qos(qos)
        self.on_event: EventHandler | None = None
        self.dropped = 0
        self._warnings: list[str] = []
        self._queue: queue.Queue = queue.Queue(maxsize=64)
        self._pending: list[Frame] = []
        self._decoder: ImageDecoder | None = None
        self._closed = False

    @property
    def warnings(self) -> list[str]:
        """Problems met so far, including messages dropped because processing was behind."""
        extra = []
        if self.dropped:
            extra = [f"{self.name}: processing fell behind; {self.dropped} message(s) dropped"]
        return self._warnings + extra

    def _start(self, msgtype: str) -> None:
        assert msgtype in IMAGE_TYPES, msgtype
        self._decoder = ImageDecoder(msgtype)

    def _offer(self, msg: Any) -> None:
        try:
            self._queue.put_nowait(msg)
        except queue.Full:
            self.dropped += 1
            log.debug("%s: processing is behind; message dropped", self.name)

    def _fail(self, exc: BaseException) -> None:
        """Hand a receiving thread's error to the consumer (raised by iteration)."""
        self._queue.put(exc)

    def _frame(self, msg: Any) -> Frame:
        if isinstance(msg, BaseException):
            raise InputError(f"{self.name}: receiving failed ({msg})") from msg
        assert self._decoder is not None
        t = stamp_s(msg)
        if t is None:
            t = time.time()
            note = f"{self.name}: header.stamp is zero; using arrival times"
            if note not in self._warnings:
                self._warnings.append(note)
        return self._decoder.frame(msg, t)

    def _emit(self, kind: str, t: float | None, detail: str) -> None:
        if self.on_event is not None:
            self.on_event(SourceEvent(kind, self.name, t, detail))  # type: ignore[arg-type]

    def __iter__(self) -> Iterator[Frame]:
        t_last, lost = None, False
        try:
            while not self._closed:  # closed from another thread: the session has ended
                if self._pending:
                    frame = self._pending.pop(0)
                else:
                    try:
                        msg = self._queue.get(timeout=self.stall_s)
                    except queue.Empty:
                        if not lost:
                            lost = True
                            self._emit("source_lost", t_last, f"no message for {self.stall_s:g} s")
                        continue
                    frame = self._frame(msg)
                if lost:
                    lost = False
                    self._emit("source_resumed", frame.t, "messages again")
                t_last = frame.t
                yield frame
        finally:
            self.close()

    def first_frame(self, index: int) -> Frame:
        """Wait for ``index + 1`` messages and return the last (they are replayed)."""
        while len(self._pending) <= index:
            try:
                msg = self._queue.get(timeout=DISCOVER_S)
            except queue.Empty:
                raise InputError(f"{self.name}: no message within {DISCOVER_S:g} s") from None
            self._pending.append(self._frame(msg))
        return self._pending[index]

    def _shutdown(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Stop receiving and release the transport's entities."""
        if not self._closed:
            self._closed = True
            self._shutdown()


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
