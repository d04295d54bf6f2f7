"""The robot's own motion from its ``sensor_msgs/Imu`` and ``nav_msgs/Odometry`` topics.

``--imu-topic`` and ``--odom-topic`` (``rrmon analyze``, ``rrmon monitor``) fill a
``rrmon.motion.platform.PlatformFeed``: the angular velocity from the Imu topic (or,
without one, the Odometry's ``twist.twist.angular``) and the linear velocity from the
Odometry's ``twist.twist.linear``, timed by ``header.stamp`` (the receive time where a
driver leaves it at zero), on the clock the camera's frames are stamped on.

* a bag SOURCE: read up front with ``rosbags``, like its NavSatFix and CameraInfo
  (``rrmon.sources.navsat``); ``--camera-info-topic`` gives the focal length;
* a ``ros2:`` SOURCE: subscribed over DDS (``rrmon.sources.dds``, the ``cyclonedds``
  package, whatever ``--ros2-transport`` carries the images: a DDS participant reads
  the topics of any ROS 2 middleware), sensor-data QoS, as the samples arrive.

A sample stamped far off its topic's clock (one IMU message an hour ahead among
thousands) would stop every later one, since the feed keeps only samples newer than its
last: ``StampFilter`` drops it instead, and the drops are warned of. A sample no robot
can measure (a rate beyond a gyro's full scale, a speed beyond any robot's, a value that
is not a finite number) would make every window it falls in "moving" with no rate to
show: ``ValueFilter`` drops it, counted and warned of the same way. A CameraInfo whose K
cannot be its image's (``rrmon.sources.navsat.info_problem``: an image width of 0, a
field of view no camera has) is refused, with the reason, as one without a K is.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Sequence
from contextlib import closing
from pathlib import Path
from typing import Any

from rrmon.errors import InputError, UsageError
from rrmon.motion.platform import PlatformFeed
from rrmon.sources.inputs import is_bag, is_ros2, split_bag_topic

log = logging.getLogger(__name__)

IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
HISTORY = 256  # samples a live reader holds: an IMU's bursts (sensor-data QoS keeps 5)
OUTLIER_S = 1.0  # a stamp this far off its topic's clock (stamp - arrival) is an outlier
AGREE = 3  # samples in a row on one clock that make it the topic's (at the start, a jump)
# The most a sample can say. MAX_RATE_RADPS: ±2000 °/s (34.9 rad/s) is the full scale of
# the MEMS gyros robots carry (Bosch BMI088, TDK ICM-20948/-42688, ADIS16470), so a rate
# beyond it on any axis was never measured; a robot's body turns at a few rad/s.
# MAX_SPEED_MPS: 100 m/s (360 km/h) is beyond every ground robot (a few m/s) and every
# drone of a triage mission, and far below a corrupt float.
MAX_RATE_RADPS = 35.0
MAX_SPEED_MPS = 100.0


class StampFilter:
    """Which samples of one topic carry a stamp on that topic's clock.

    A sample's offset is its stamp minus the time it arrived (its receive time in a bag,
    the wall clock live). The topic's clock is the offset of its last sample taken; a
    sample more than ``OUTLIER_S`` off it is held back, and dropped as an outlier as soon
    as the next one is on the clock again. ``AGREE`` samples in a row that agree with
    each other and not with the clock are a jump of the clock: they are taken, and their
    offset is the clock from then on. The first ``AGREE`` samples set the clock, so an
    outlier first of all is dropped too. ``dropped`` counts the outliers, ``worst_s`` is
    the farthest one's distance from the clock.

    Examples
    --------
    >>> f = StampFilter()
    >>> taken = [x for k in range(20) for x in f.offer(k + (3600.0 if k == 12 else 0.0), k, k)]
    >>> len(taken), 12 in taken, f.dropped, f.worst_s
    (19, False, 1, 3600.0)
    """

    def __init__(self) -> None:
        self.clock: float | None = None
        self.dropped = 0
        self.worst_s = 0.0
        self._held: list[tuple[float, Any]] = []  # (offset, sample) not on the clock

    def _drop(self, held: list[tuple[float, Any]]) -> None:
        for off, _ in held:
            self.dropped += 1
            if self.clock is not None and abs(off - self.clock) > abs(self.worst_s):
                self.worst_s = off - self.clock

    def offer(self, stamp: float, arrived: float, sample: Any) -> list[Any]:
        """The samples that go on now, oldest first, once ``sample`` (stamped ``stamp``,
        arrived at ``arrived``, seconds) is offered."""
        off = stamp - arrived
        if self.clock is not None and abs(off - self.clock) <= OUTLIER_S:
            self._drop(self._held)
            self._held = []
            self.clock = off  # follows a slow drift
            return [sample]
        self._held.append((off, sample))
        agree = [h for h in self._held if abs(h[0] - off) <= OUTLIER_S]
        self._drop([h for h in self._held if abs(h[0] - off) > OUTLIER_S])
        self._held = agree
        if len(agree) < AGREE:
            return []
        self.clock, self._held = off, []
        return [x for _, x in agree]

    def finish(self) -> list[Any]:
        """At the end of a bag: what is held, if no clock was ever set (a short topic),
        else nothing (those were off the clock)."""
        held, self._held = self._held, []
        if self.clock is None:
            return [x for _, x in held]
        self._drop(held)
        return []

    def warning(self, option: str, topic: str) -> str | None:
        """What was dropped, for the report's warnings; None when nothing was."""
        if not self.dropped:
            return None
        return (
            f"{option} {topic}: {self.dropped} samples stamped far off the topic's clock "
            f"(up to {self.worst_s:+.3g} s) were dropped; the others are used"
        )


class ValueFilter:
    """Which samples of one topic carry values a robot can measure.

    A sample is dropped where any axis of its angular velocity exceeds ``MAX_RATE_RADPS``
    or of its linear velocity ``MAX_SPEED_MPS`` (Odometry), or a value is not finite;
    only the quantities the session uses are checked (``rates``: an Odometry's angular
    velocity, used without an Imu topic). ``dropped`` counts them, ``worst`` is the
    largest finite value dropped with its unit (None where all were nan or inf).

    Examples
    --------
    >>> f = ValueFilter(IMU)
    >>> [f.take((0.0, w, 0.0)) for w in (0.2, 1e200, float("nan"), -30.0)]
    [True, False, False, True]
    >>> f.dropped, f.worst
    (2, (1e+200, 'rad/s'))
    """

    def __init__(self, kind: str, rates: bool = True) -> None:
        self.kind, self.rates = kind, rates
        self.dropped = 0
        self.worst: tuple[float, str] | None = None
        # the bound of each quantity ``take`` is given, in its order (once, not per sample)
        self.bounds = [(MAX_RATE_RADPS, "rad/s")] if kind == IMU else [(MAX_SPEED_MPS, "m/s")]
        if kind != IMU and rates:
            self.bounds.append((MAX_RATE_RADPS, "rad/s"))

    def take(self, *values: tuple[float, float, float]) -> bool:
        """Whether a sample of ``values`` goes on: an Imu's angular velocity, or an
        Odometry's linear and angular velocity (the angular one checked where ``rates``)."""
        bad = False
        for xyz, (bound, unit) in zip(values, self.bounds, strict=False):
            for v in xyz:
                if math.isfinite(v) and abs(v) <= bound:
                    continue
                bad = True
                if math.isfinite(v) and (self.worst is None or abs(v) > self.worst[0]):
                    self.worst = (abs(v), unit)
        self.dropped += bad
        return not bad

    def warning(self, option: str, topic: str) -> str | None:
        """What was dropped, for the report's warnings; None when nothing was."""
        if not self.dropped:
            return None
        limits = " or ".join(f"{bound:g} {unit}" for bound, unit in self.bounds)
        worst = f"; up to {self.worst[0]:.3g} {self.worst[1]}" if self.worst else ""
        return (
            f"{option} {topic}: {self.dropped} samples no robot can measure (beyond {limits}, "
            f"or not a number{worst}) were dropped; the others are used"
        )


def _dropped(values: ValueFilter, stamps: StampFilter, option: str, topic: str) -> list[str]:
    """What the two filters of one topic dropped, for the report's warnings."""
    notes = (values.warning(option, topic), stamps.warning(option, topic))
    return [n for n in notes if n]


def _values(kind: str, msg: Any) -> tuple[tuple[float, float, float], ...]:
    """The velocities of an Imu (angular) or Odometry (linear, angular) message."""
    if kind == IMU:
        return (_xyz(msg.angular_velocity),)
    twist = msg.twist.twist
    return _xyz(twist.linear), _xyz(twist.angular)


def _xyz(v: Any) -> tuple[float, float, float]:
    return float(v.x), float(v.y), float(v.z)


def _add(feed: PlatformFeed, kind: str, msg: Any, t: float, rates: bool) -> None:
    """One Imu or Odometry message into ``feed``; an Odometry's angular velocity only
    where it is the source of ``rates``."""
    if kind == IMU:
        feed.add_rate(t, _xyz(msg.angular_velocity))
        return
    twist = msg.twist.twist
    feed.add_velocity(t, _xyz(twist.linear))
    if rates:
        feed.add_rate(t, _xyz(twist.angular))


def _topics(imu: str | None, odom: str | None) -> list[tuple[str, str, str]]:
    """(topic, type, option) of the topics asked for."""
    out = [(imu, IMU, "--imu-topic"), (odom, ODOMETRY, "--odom-topic")]
    return [(t, m, o) for t, m, o in out if t is not None]


def read_platform(
    bag: str | Path, imu_topic: str | None, odom_topic: str | None, info_topic: str | None
) -> PlatformFeed:
    """Every sample of ``imu_topic`` and ``odom_topic`` in ``bag``, and the intrinsics of
    the first CameraInfo of ``info_topic`` with a ``K``."""
    from rrmon.sources.navsat import CAMERA_INFO, info_problem, no_intrinsics, open_bag
    from rrmon.sources.rosbag import stamp_s

    wanted = _topics(imu_topic, odom_topic)
    if info_topic is not None:
        wanted.append((info_topic, CAMERA_INFO, "--camera-info-topic"))
    feed = PlatformFeed(keep_s=math.inf)
    rates = imu_topic is None
    bad_k: Counter[str] = Counter()
    filters = {topic: StampFilter() for topic, kind, _ in wanted if kind != CAMERA_INFO}
    plausible = {t: ValueFilter(kind, rates) for t, kind, _ in wanted if kind != CAMERA_INFO}
    with closing(open_bag(bag, wanted)) as reader:
        kinds = {topic: kind for topic, kind, _ in wanted}
        conns = [c for c in reader.connections if c.topic in kinds]
        for conn, recv_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            kind = kinds[conn.topic]
            if kind == CAMERA_INFO:
                if feed.camera is None:
                    if (problem := info_problem(msg)) is not None:
                        bad_k[problem] += 1
                    else:
                        feed.camera = (float(msg.k[0]), int(msg.width))
                continue
            if not plausible[conn.topic].take(*_values(kind, msg)):
                continue
            t = stamp_s(msg)
            t = recv_ns * 1e-9 if t is None else t
            for t_ok, m in filters[conn.topic].offer(t, recv_ns * 1e-9, (t, msg)):
                _add(feed, kind, m, t_ok, rates)
        for topic, f in filters.items():
            for t_ok, m in f.finish():
                _add(feed, kinds[topic], m, t_ok, rates)
    if info_topic is not None and feed.camera is None:
        raise InputError(no_intrinsics("--camera-info-topic", info_topic, f"in {bag}", bad_k))
    for topic, _kind, option in wanted:
        if topic in filters:
            for note in _dropped(plausible[topic], filters[topic], option, topic):
                log.warning(note)
    return feed


class DdsPlatform:
    """``imu_topic`` and ``odom_topic`` subscribed over DDS into ``feed`` until closed."""

    def __init__(self, imu_topic: str | None, odom_topic: str | None) -> None:
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from rrmon.sources.dds import discover_type, domain_id, participant, reader_qos
        from rrmon.sources.ros2_types import MESSAGE_TYPES, dds_topic
        from rrmon.sources.topic import DISCOVER_S

        self.feed = PlatformFeed()
        self._notes: list[str] = []
        # per message type: its filters, its option and topic (for the warnings)
        self._filters: dict[str, tuple[ValueFilter, StampFilter, str, str]] = {}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        domain = domain_id()
        dp = participant(domain)
        readers = []
        for topic, kind, option in _topics(imu_topic, odom_topic):
            if not topic.startswith("/"):
                raise UsageError(f"{option} {topic}: give the topic's full name, e.g. /imu")
            found, seen = discover_type(dp, topic, DISCOVER_S)
            if found != kind:
                have = ", ".join(sorted(t for t, m in seen.items() if m == kind)) or "none"
                why = f"it carries {found}" if found else f"no publisher within {DISCOVER_S:g} s"
                raise InputError(
                    f"{option} {topic}: not a {kind} topic on ROS_DOMAIN_ID {domain} ({why}); "
                    f"{kind} topics present: {have}"
                )
            dds = Topic(dp, dds_topic(topic), MESSAGE_TYPES[kind])
            readers.append((DataReader(dp, dds, qos=reader_qos(depth=HISTORY)), kind))
            values = ValueFilter(kind, rates=imu_topic is None)
            self._filters[kind] = (values, StampFilter(), option, topic)
        for reader, kind in readers:
            thread = threading.Thread(
                target=self._receive, args=(reader, kind, imu_topic is None), daemon=True
            )
            thread.name = f"rrmon-dds-{kind.rsplit('/', 1)[-1].lower()}"
            thread.start()
            self._threads.append(thread)

    def _receive(self, reader: Any, kind: str, rates: bool) -> None:
        from rrmon.sources.dds import take_samples
        from rrmon.sources.rosbag import stamp_s

        values, stamps, _, _ = self._filters[kind]

        def offer(msg: Any) -> None:
            if not values.take(*_values(kind, msg)):
                return
            now = time.time()
            t = stamp_s(msg)
            t = now if t is None else t
            for t_ok, m in stamps.offer(t, now, (t, msg)):
                _add(self.feed, kind, m, t_ok, rates)

        try:
            take_samples([(reader, offer)], self._stop)
        except Exception as exc:  # a sample that does not decode: the images go on
            note = f"{kind}: receiving failed ({exc}); no platform motion from then on"
            log.warning(note)
            self._notes.append(note)

    @property
    def warnings(self) -> list[str]:
        """Receiving errors, and the samples dropped as implausible or as stamped off their
        topic's clock."""
        return self._notes + [n for f in self._filters.values() for n in _dropped(*f)]

    def close(self) -> None:
        """Stop receiving."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)


def open_platform(
    inputs: Sequence[str],
    imu_topic: str | None,
    odom_topic: str | None,
    info_topic: str | None = None,
) -> tuple[PlatformFeed, DdsPlatform | None]:
    """The robot's own motion for a session on ``inputs`` (SOURCE strings): read from the
    first bag, or subscribed over DDS beside the first ``ros2:`` topic; returns the feed
    and the subscription to close (None for a bag)."""
    assert imu_topic is not None or odom_topic is not None
    for spec in inputs:
        if is_ros2(spec):
            if info_topic is not None:
                raise UsageError("--camera-info-topic reads a bag; live, ego.hfov_deg applies")
            live = DdsPlatform(imu_topic, odom_topic)
            return live.feed, live
        bag = split_bag_topic(spec)[0]
        if is_bag(Path(bag)):
            return read_platform(bag, imu_topic, odom_topic, info_topic), None
    raise UsageError("--imu-topic and --odom-topic read a bag SOURCE or a ros2: SOURCE's graph")
