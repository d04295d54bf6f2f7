"""Frame sources: each yields ``rrmon.frames.Frame`` objects and knows nothing of breathing.

Paper §III-A: "each robotic platform acquires video through its native interface,
including USB-connected sensors, ROS 2 image topics, and forwards the resulting frames to
a common processing pipeline". ``open_source`` turns a command-line SOURCE into a source
object with ``name``, ``expected_frames`` (or None), ``warnings``, ``first_frame(i)`` and
iteration over frames:

========================================  =========================================
SOURCE                                    source
========================================  =========================================
``video.mp4``                             ``FileSource`` (PyAV, container PTS)
``camera:0``, ``/dev/video0``             ``CameraSource`` (OpenCV/V4L2, wall clock)
``http(s)://…/video.mp4``                 ``FileSource`` (a file on a server, to its end)
``rtsp://…``, ``http(s)://…``             ``CameraSource`` (OpenCV/FFmpeg, stream clock)
``run.mcap``, ``run.db3``, bag folder     ``BagSource`` (rosbags, ``header.stamp``)
``run.mcap:/camera/image``                the same with the topic in the SOURCE
``ros2:/camera/image``                    ``Ros2Source`` (rclpy) or ``DdsSource``
                                          (cyclonedds), see ``rrmon.sources.ros2``
========================================  =========================================

Live sources (``live = True``) report disconnections and stalls as ``SourceEvent``
objects through their ``on_event`` callback instead of ending; iteration still yields
only frames, so the offline path drives them unchanged.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

from rrmon.errors import UsageError
from rrmon.frames import Frame

EventKind = Literal["source_lost", "source_resumed", "source_ended"]
URL_SCHEMES = ("rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp", "srt")
BAG_SUFFIXES = (".mcap", ".db3", ".bag")
_CAMERA = re.compile(r"^(camera:\d+|/dev/video\d+)$")


@dataclass(frozen=True, slots=True)
class SourceEvent:
    """A change in a live source's state.

    ``t`` is on the source's own clock (seconds): the last frame before a loss, the first
    frame after a resume. ``retry_in_s`` is the back-off before the next reconnect.
    """

    kind: EventKind
    source: str
    t: float | None
    detail: str
    retry_in_s: float | None = None


EventHandler = Callable[[SourceEvent], None]


class Source(Protocol):
    """What every source offers (``FileSource`` is the reference)."""

    name: str
    expected_frames: int | None
    warnings: list[str]

    def __iter__(self) -> Iterator[Frame]: ...

    def first_frame(self, index: int) -> Frame: ...


def is_live(source: object) -> bool:
    """Whether ``source`` delivers frames in real time (cameras, streams, topics)."""
    return bool(getattr(source, "live", False))


def is_ros2(spec: str | Path) -> bool:
    """Whether SOURCE names a live ROS 2 topic (``ros2:/topic``)."""
    return str(spec).startswith("ros2:")


def is_stream(spec: str | Path) -> bool:
    """Whether SOURCE is a camera or a network stream (not a file, even on a server)."""
    from rrmon.sources.file import is_file_url

    text = str(spec)
    scheme = text.split("://", 1)[0].lower() if "://" in text else ""
    return bool(_CAMERA.match(text)) or (scheme in URL_SCHEMES and not is_file_url(text))


def _is_bag(path: Path) -> bool:
    return path.suffix in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def split_bag_topic(spec: str) -> tuple[str, str | None]:
    """``run.mcap:/camera/image`` → (``run.mcap``, ``/camera/image``); else (spec, None)."""
    head, sep, tail = spec.rpartition(":/")
    if sep and head and _is_bag(Path(head)):
        return head, "/" + tail
    return spec, None


def _check(spec: str, kind: str, options: dict[str, Any], allowed: tuple[str, ...]) -> None:
    unused = [k for k in options if k not in allowed]
    if unused:
        raise UsageError(f"{spec}: option(s) {', '.join(unused)} do not apply to {kind}")


def open_source(spec: str | Path, **options: Any) -> Source:
    """Open SOURCE in any of the forms of the module docstring.

    ``options`` (None values are ignored): ``topic`` for bags; ``width``, ``height``,
    ``fps`` for cameras (the mode to request); ``fps`` for files (the rate the frames are
    timed at, ``--fps``); ``clock`` ("wall" or "stream"), ``retries`` and ``stall_s`` for
    cameras and streams; ``stall_s``, ``ros2_transport`` ("auto", "rclpy", "dds") and
    ``ros2_qos`` ("sensor_data", "reliable") for ``ros2:``. An option that does not fit
    the SOURCE is a ``UsageError``.
    """
    text = str(spec)
    opts = {k: v for k, v in options.items() if v is not None}
    scheme = text.split("://", 1)[0].lower() if "://" in text else ""
    if is_ros2(text):
        from rrmon.sources.ros2 import open_ros2_source

        _check(text, "a ROS 2 topic", opts, ("stall_s", "ros2_transport", "ros2_qos"))
        return open_ros2_source(
            text.removeprefix("ros2:"),
            transport=opts.get("ros2_transport", "auto"),
            stall_s=opts.get("stall_s", 5.0),
            qos=opts.get("ros2_qos", "sensor_data"),
        )
    from rrmon.sources.file import FileSource, is_file_url

    if is_file_url(text):
        _check(text, "a video file", opts, ("fps",))
        return FileSource(text, fps=opts.get("fps"))
    if _CAMERA.match(text) or scheme in URL_SCHEMES:
        from rrmon.sources.camera import CameraSource

        allowed = ("clock", "retries", "stall_s")
        if not scheme:
            allowed += ("width", "height", "fps")
        _check(text, "a camera" if not scheme else "a network stream", opts, allowed)
        return CameraSource(text, **opts)
    path, topic = split_bag_topic(text)
    if _is_bag(Path(path)):
        from rrmon.sources.rosbag import BagSource

        _check(text, "a ROS bag", opts, ("topic",))
        if topic and opts.get("topic") not in (None, topic):
            raise UsageError(f"{text}: the SOURCE names topic {topic}, --topic {opts['topic']}")
        return BagSource(path, topic=opts.get("topic", topic))
    _check(text, "a video file", opts, ("fps",))
    return FileSource(text, fps=opts.get("fps"))
