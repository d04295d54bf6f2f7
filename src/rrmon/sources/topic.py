"""The ROS 2 topic source both transports share: queue, replay, stall events, QoS.

Paper §III-A names "ROS 2 image topics" as an acquisition interface. A ``TopicSource``
subscribes (through a transport: ``rrmon.sources.ros2.Ros2Source`` over rclpy,
``rrmon.sources.dds.DdsSource`` over plain DDS) to a ``sensor_msgs/msg/Image`` or
``CompressedImage`` topic, timing frames by ``header.stamp``; messages are decoded exactly
as in recorded bags (``rrmon.sources.rosbag``). No message for ``stall_s`` emits
``source_lost`` (DDS reconnects by itself, so the subscriber simply keeps waiting) and
the next message ``source_resumed``; ``close`` (from any thread) ends the iteration.

QoS is the sensor-data profile (best effort, keep last 5) unless ``qos="reliable"``
(reliable, keep last 10); a best-effort subscriber matches publishers of either kind, a
reliable one only reliable ones.
"""

from __future__ import annotations

import logging
import queue
import time
from collections.abc import Iterator
from typing import Any, Literal

from rrmon.errors import InputError, UsageError
from rrmon.frames import Frame
from rrmon.sources.base import EventHandler, SourceEvent
from rrmon.sources.rosbag import IMAGE_TYPES, ImageDecoder, stamp_s

log = logging.getLogger(__name__)

Transport = Literal["rclpy", "dds"]
TRANSPORT_CHOICES = ("auto", "rclpy", "dds")
SENSOR_DATA, RELIABLE = "sensor_data", "reliable"
QOS_CHOICES = (SENSOR_DATA, RELIABLE)
SENSOR_DEPTH, RELIABLE_DEPTH = 5, 10  # rmw's sensor-data and default profiles
DISCOVER_S = 10.0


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
    realtime = True  # frames come as they are captured: dropped when late (sources.multi)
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
