"""ROS 2 image topics over DDS without a ROS install (``--ros2-transport dds``).

Paper §III-A: robots deliver their cameras as "ROS 2 image topics". A ROS 2 node is a
DDS participant; its topic ``/camera/image_raw`` is the DDS topic ``rt/camera/image_raw``
of type ``sensor_msgs::msg::dds_::Image_`` in CDR (``rrmon.sources.ros2_types``). The
``cyclonedds`` package (which bundles the Cyclone DDS library) joins that graph over RTPS,
which Fast DDS and Cyclone DDS both speak, so a ``pip install`` is enough on the robot.

* ``ROS_DOMAIN_ID`` chooses the DDS domain (0 when unset), as it does for ROS 2.
* ``CYCLONEDDS_URI`` configures Cyclone DDS (network interface, peers, multicast), as it
  does for ``rmw_cyclonedds_cpp``.
* The topic's type is discovered from the publications on the graph (waiting up to
  ``DISCOVER_S``), like rclpy's ``get_topic_names_and_types``.
* Subscriptions use the sensor-data QoS (best effort, keep last 5) unless reliable is
  asked for; writers are reliable, keep last 10 (ROS 2's default) and write XCDR1, the
  representation every ROS 2 middleware reads.

One participant per domain serves every source and publisher of the process. ``DdsGeo``
subscribes the same way to a ``sensor_msgs/NavSatFix`` and a ``CameraInfo`` topic, for
placing casualties (``rrmon.sources.navsat``).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any

from rrmon.errors import InputError, UsageError
from rrmon.sources.navsat import CAMERA_INFO, NAVSATFIX, LiveGeo
from rrmon.sources.rosbag import IMAGE_TYPES
from rrmon.sources.topic import (
    DISCOVER_S,
    RELIABLE_DEPTH,
    SENSOR_DATA,
    SENSOR_DEPTH,
    TopicSource,
    Transport,
    check_qos,
)

MAX_DOMAIN_ID = 232  # the highest ROS_DOMAIN_ID whose ports fit (ROS 2 "domain ID" guide)
NO_CYCLONEDDS = (
    "the DDS transport needs the cyclonedds package: pip install cyclonedds "
    "(it is a dependency of rrmon; reinstall rrmon)"
)


def require_cyclonedds() -> None:
    """Raise an ``InputError`` when ``cyclonedds`` cannot be imported."""
    try:
        import cyclonedds.domain  # noqa: F401
    except ImportError as exc:
        raise InputError(f"{NO_CYCLONEDDS} ({exc})") from None


def domain_id(environ: Any = os.environ) -> int:
    """The DDS domain: ``ROS_DOMAIN_ID`` (0 when unset or empty), as ROS 2 reads it."""
    text = str(environ.get("ROS_DOMAIN_ID", "") or "0").strip()
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise UsageError(f"ROS_DOMAIN_ID={text}: give a whole number from 0 to {MAX_DOMAIN_ID}")
    return value


@cache
def participant(domain: int) -> Any:
    """The process's DDS participant on ``domain`` (created once)."""
    require_cyclonedds()
    from cyclonedds.domain import DomainParticipant

    return DomainParticipant(domain)


def reader_qos(qos: str = SENSOR_DATA, depth: int | None = None) -> Any:
    """Sensor-data (best effort, keep last 5) or reliable (keep last 10) subscription QoS,
    or either keeping the last ``depth``."""
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration

    if qos == SENSOR_DATA:
        return Qos(
            Policy.Reliability.BestEffort,
            Policy.History.KeepLast(depth or SENSOR_DEPTH),
            Policy.Durability.Volatile,
        )
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.History.KeepLast(depth or RELIABLE_DEPTH),
        Policy.Durability.Volatile,
    )


def writer_qos(reliable: bool = True, depth: int = RELIABLE_DEPTH) -> Any:
    """ROS 2's default publisher QoS (reliable, keep last 10, volatile), in XCDR1."""
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration

    reliability = (
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if reliable
        else Policy.Reliability.BestEffort
    )
    return Qos(
        reliability,
        Policy.History.KeepLast(depth),
        Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


def discover_type(dp: Any, ros_topic: str, timeout_s: float) -> tuple[str | None, dict[str, str]]:
    """The ROS 2 type published on ``ros_topic``, waiting up to ``timeout_s``.

    Returns (type or None, every ROS 2 topic seen → its type) from the graph's
    publications (the DDS built-in topic ``DCPSPublication``).
    """
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication

    from rrmon.sources.ros2_types import ROS_TOPIC_PREFIX, dds_topic, ros_type_name

    reader = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
    wanted = dds_topic(ros_topic)
    seen: dict[str, str] = {}
    deadline = time.monotonic() + timeout_s
    while True:
        for ep in reader.take(N=256):
            ros_type = ros_type_name(ep.type_name)
            if ros_type and ep.topic_name.startswith(ROS_TOPIC_PREFIX + "/"):
                seen[ep.topic_name.removeprefix(ROS_TOPIC_PREFIX)] = ros_type
        if wanted.removeprefix(ROS_TOPIC_PREFIX) in seen or time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    return seen.get(ros_topic), seen


def take_samples(readers: Sequence[tuple[Any, Callable[[Any], None]]], stop: Any) -> None:
    """Hand each valid sample of each ``(reader, offer)`` to its ``offer`` as it arrives,
    until ``stop`` (a ``threading.Event``) is set. A sample that does not decode raises."""
    from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration

    waitset = WaitSet(readers[0][0].participant)
    any_state = SampleState.Any | ViewState.Any | InstanceState.Any
    conditions = [ReadCondition(reader, any_state) for reader, _offer in readers]
    for condition in conditions:
        waitset.attach(condition)
    tick = duration(milliseconds=100)
    try:
        while not stop.is_set():
            waitset.wait(tick)
            for reader, offer in readers:
                for sample in reader.take(N=64):
                    info = getattr(sample, "sample_info", None)
                    if info is not None and info.valid_data:
                        offer(sample)
    finally:
        for condition in conditions:
            waitset.detach(condition)


class DdsSource(TopicSource):
    """A live ROS 2 image topic over DDS; iterate to get ``Frame`` objects."""

    transport: Transport = "dds"

    def __init__(self, topic: str, stall_s: float = 5.0, qos: str = SENSOR_DATA) -> None:
        super().__init__(topic, stall_s, qos)
        require_cyclonedds()
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from rrmon.sources.ros2_types import MESSAGE_TYPES, dds_topic

        self.domain_id = domain_id()
        dp = participant(self.domain_id)
        msgtype, seen = discover_type(dp, topic, DISCOVER_S)
        if msgtype not in IMAGE_TYPES:
            images = sorted(t for t, ty in seen.items() if ty in IMAGE_TYPES)
            found = (
                f"it carries {msgtype}, not an image"
                if msgtype
                else f"no publisher within {DISCOVER_S:g} s"
            )
            raise InputError(
                f"{self.name}: no image topic '{topic}' on ROS_DOMAIN_ID {self.domain_id} "
                f"({found}); image topics present: {', '.join(images) or 'none'}"
            )
        self.msgtype = msgtype
        self._start(msgtype)
        dds_topic_ = Topic(dp, dds_topic(topic), MESSAGE_TYPES[msgtype])
        reader = DataReader(dp, dds_topic_, qos=reader_qos(self.qos))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, args=(reader,), daemon=True)
        self._thread.name = f"rrmon-dds{topic}"
        self._thread.start()

    def _receive(self, reader: Any) -> None:
        """Take samples as they arrive until closed (the reader dies with this frame)."""
        try:
            take_samples([(reader, self._offer)], self._stop)
        except Exception as exc:  # a sample that does not decode: the consumer raises it
            self._fail(exc)

    def _shutdown(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class DdsGeo:
    """Live ``--fix-topic`` and ``--camera-info-topic`` over DDS, into ``self.live``.

    Each topic's type is checked on the graph (waiting up to ``DISCOVER_S``) like an
    image topic's, and read with the images' QoS; every message goes to the ``LiveGeo``
    (``offer_fix``, ``offer_info``) from a receiving thread, until ``close``.
    """

    def __init__(self, fix_topic: str, info_topic: str, qos: str = SENSOR_DATA) -> None:
        require_cyclonedds()
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from rrmon.sources.ros2_types import MESSAGE_TYPES, dds_topic

        self.fix_topic, self.info_topic = fix_topic, info_topic
        self.live = LiveGeo()
        self.error: str | None = None
        domain = domain_id()
        dp = participant(domain)
        readers = []
        for topic, want, option, offer in (
            (fix_topic, NAVSATFIX, "--fix-topic", self.live.offer_fix),
            (info_topic, CAMERA_INFO, "--camera-info-topic", self.live.offer_info),
        ):
            if not topic.startswith("/"):
                raise InputError(f"{option} {topic}: give the topic's full name, e.g. /gps/fix")
            msgtype, seen = discover_type(dp, topic, DISCOVER_S)
            if msgtype != want:
                have = ", ".join(sorted(t for t, ty in seen.items() if ty == want)) or "none"
                found = (
                    f"it carries {msgtype}" if msgtype else f"no publisher within {DISCOVER_S:g} s"
                )
                raise InputError(
                    f"{option} {topic}: no {want} topic on ROS_DOMAIN_ID {domain} ({found}); "
                    f"{want} topics present: {have}"
                )
            topic_ = Topic(dp, dds_topic(topic), MESSAGE_TYPES[want])
            readers.append((DataReader(dp, topic_, qos=reader_qos(check_qos(qos))), offer))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, args=(readers,), daemon=True)
        self._thread.name = f"rrmon-dds{fix_topic}"
        self._thread.start()

    def _receive(self, readers: list[tuple[Any, Callable[[Any], None]]]) -> None:
        try:
            take_samples(readers, self._stop)
        except Exception as exc:  # a message that does not decode: no more locations
            self.error = f"--fix-topic {self.fix_topic}: receiving failed ({exc})"

    def warnings(self) -> list[str]:
        """Why casualties could not be placed (``LiveGeo.warnings``, a receiving error)."""
        out = self.live.warnings(self.fix_topic, self.info_topic)
        return out + ([self.error] if self.error else [])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
