"""Where the camera is, from a ROS bag: ``sensor_msgs/NavSatFix`` and ``CameraInfo``.

For casualty reports (``rrmon.casualty``): the fixes of one NavSatFix topic (those with
a fix, ``status.status >= 0``) and the intrinsics ``K`` of one CameraInfo topic, read
with ``rosbags`` like the images (``rrmon.sources.rosbag``), timed by ``header.stamp``.
NavSatFix has no heading; the compass bearing of the camera's axis is given apart.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_typestore

from rrmon.casualty import Location, locate_casualty
from rrmon.errors import InputError

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
MAX_FIX_AGE_S = 10.0  # an older fix says where the robot was, not where it is


@dataclass(frozen=True, slots=True)
class Geo:
    """A bag's fixes (stamp in seconds, position), oldest first, and the intrinsics
    ``(fx, fy, cx, cy)`` in pixels."""

    fixes: tuple[tuple[float, Location], ...]
    intrinsics: tuple[float, float, float, float]

    def fix_at(self, t: float) -> Location | None:
        """The latest fix at or before ``t`` (source seconds), if under ``MAX_FIX_AGE_S``.

        Examples
        --------
        >>> g = Geo(((10.0, Location(1.0, 2.0)), (20.0, Location(1.5, 2.0))), (1, 1, 0, 0))
        >>> g.fix_at(25.0).lat, g.fix_at(15.0).lat, g.fix_at(5.0), g.fix_at(31.0)
        (1.5, 1.0, None, None)
        """
        i = bisect.bisect_right([s for s, _ in self.fixes], t + 1e-9) - 1
        if i < 0 or t - self.fixes[i][0] > MAX_FIX_AGE_S:
            return None
        return self.fixes[i][1]


def _stamp(msg: object) -> float:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return stamp.sec + stamp.nanosec * 1e-9


def open_bag(bag: str | Path, wanted: Iterable[tuple[str, str, str]]) -> AnyReader:
    """``bag`` open for reading, with each ``(topic, message type, option)`` of ``wanted``
    checked to be a topic of that type in it (an ``InputError`` naming the option)."""
    reader = AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise InputError(f"{bag}: not a readable ROS bag ({exc})") from None
    types = {c.topic: c.msgtype for c in reader.connections}
    for topic, want, option in wanted:
        if types.get(topic) != want:
            reader.close()
            have = ", ".join(sorted(t for t, m in types.items() if m == want)) or "none"
            raise InputError(f"{option} {topic}: not a {want} topic of {bag} (it has {have})")
    return reader


def camera_intrinsics(msg: Any) -> tuple[float, float, float, float] | None:
    """A CameraInfo's ``(fx, fy, cx, cy)``, or None where its ``K`` is not set."""
    k = msg.k
    return (float(k[0]), float(k[4]), float(k[2]), float(k[5])) if k[0] > 0 else None


def read_geo(bag: str | Path, fix_topic: str, info_topic: str) -> Geo:
    """The fixes of ``fix_topic`` and the first intrinsics of ``info_topic`` in ``bag``."""
    wanted = (
        (fix_topic, NAVSATFIX, "--fix-topic"),
        (info_topic, CAMERA_INFO, "--camera-info-topic"),
    )
    with closing(open_bag(bag, wanted)) as reader:
        fixes: list[tuple[float, Location]] = []
        intrinsics = None
        conns = [c for c in reader.connections if c.topic in (fix_topic, info_topic)]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == fix_topic and msg.status.status >= 0:
                fixes.append((_stamp(msg), Location(msg.latitude, msg.longitude, msg.altitude)))
            elif conn.topic == info_topic and intrinsics is None:
                intrinsics = camera_intrinsics(msg)
    if intrinsics is None:
        raise InputError(f"--camera-info-topic {info_topic}: no CameraInfo with a K in {bag}")
    return Geo(tuple(sorted(fixes, key=lambda f: f[0])), intrinsics)


def locate_people(
    geo: Geo, heading_deg: float, boxes: dict[int, tuple[float, ...]], at: dict[int, float]
) -> dict[int, Location]:
    """Each casualty's location (``rrmon.casualty.locate_casualty``) from its ``boxes``
    and the fix at its assessment time ``at`` (source seconds); a casualty with no box
    or no recent fix has none. A box wider than tall is taken for a person lying down."""
    out = {}
    for cid, box in boxes.items():
        fix = geo.fix_at(at[cid]) if cid in at else None
        if fix is None:
            continue
        x0, y0, x1, y1 = box
        out[cid] = locate_casualty(
            fix, heading_deg, geo.intrinsics, (x0, y0, x1, y1), upright=y1 - y0 >= x1 - x0
        )[0]
    return out
