"""Recorded ROS bags through ``rosbags`` (paper §III-A: "ROS 2 image topics").

No ROS install is needed: the ``rosbags`` library reads rosbag2 folders, single
``.mcap`` / ``.db3`` files and ROS 1 ``.bag`` files. One image topic is replayed as
frames timed by ``header.stamp`` (the bag's receive time only where a driver leaves the
stamp at zero). ``sensor_msgs/msg/Image`` in rgb8, bgr8, rgba8, bgra8, mono8, mono16 and
16UC1, and ``sensor_msgs/msg/CompressedImage`` (anything ``cv2.imdecode`` reads) are
understood.

Sixteen-bit images (radiometric thermal counts, NIR) rarely span the full 0–65535 range,
so dividing by 257 would leave them nearly black for pose detection and brightness. They
are mapped to 0–255 by one *fixed* linear scale per stream, taken from the robust range
(0.5th–99.5th percentile) of the stream's first frame; a per-frame scale would inject
its own changes into the breathing signal. Values outside that range are kept, not
clipped, in the float image the signal stage reads.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_typestore

from rrmon.errors import InputError
from rrmon.frames import ArrayFrame, Frame
from rrmon.sources.arrival import RecordedClock

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE, COMPRESSED)

# encoding → (channels, dtype, conversion to RGB or None)
_ENCODINGS: dict[str, tuple[int, str, int | None]] = {
    "rgb8": (3, "u1", None),
    "bgr8": (3, "u1", cv2.COLOR_BGR2RGB),
    "rgba8": (4, "u1", cv2.COLOR_RGBA2RGB),
    "bgra8": (4, "u1", cv2.COLOR_BGRA2RGB),
    "mono8": (1, "u1", None),
    "8UC1": (1, "u1", None),
    "mono16": (1, "u2", None),
    "16UC1": (1, "u2", None),
}


@dataclass(frozen=True, slots=True)
class Scale16:
    """The fixed linear map of one 16-bit stream to 0–255 (see the module docstring)."""

    low: float
    gain: float

    @classmethod
    def from_image(cls, image: np.ndarray) -> Scale16:
        """The robust range of ``image`` (0.5th–99.5th percentile) mapped onto 0–255."""
        lo, hi = np.percentile(image, (0.5, 99.5))
        span = float(hi - lo)
        return cls(float(lo), 255.0 / span if span > 0 else 1.0 / 257.0)

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``image`` as float32 on the 0–255 scale (unclipped)."""
        return (image.astype(np.float32) - np.float32(self.low)) * np.float32(self.gain)


def image_array(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/msg/Image`` as H×W×3 RGB uint8, H×W uint8 or H×W uint16.

    Works on rosbags and rclpy messages alike (both have ``height``, ``width``, ``step``,
    ``encoding``, ``is_bigendian`` and a byte buffer ``data``); row padding is removed.
    """
    enc = str(msg.encoding)
    if enc not in _ENCODINGS:
        raise InputError(
            f"image encoding '{enc}' is not supported; use one of {', '.join(_ENCODINGS)}"
        )
    channels, kind, conversion = _ENCODINGS[enc]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w = int(msg.height), int(msg.width)
    row = w * channels * dtype.itemsize
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if int(msg.step) < row or buf.size < h * int(msg.step):
        raise InputError(f"image message of {buf.size} bytes is too short for {w}×{h} {enc}")
    rows = buf[: h * int(msg.step)].reshape(h, int(msg.step))[:, :row]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w, channels)
    img = img.astype(dtype.newbyteorder("="), copy=False)
    if channels == 1:
        return img[..., 0]
    return cv2.cvtColor(img, conversion) if conversion is not None else img


def compressed_array(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/msg/CompressedImage`` (JPEG, PNG, …) as RGB or gray."""
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None:
        raise InputError(f"compressed image (format '{msg.format}') could not be decoded")
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


def stamp_s(msg: Any) -> float | None:
    """``header.stamp`` in seconds, or None when the publisher left it at zero."""
    stamp = msg.header.stamp
    sec, nsec = int(stamp.sec), int(stamp.nanosec)
    return sec + nsec * 1e-9 if sec or nsec else None


class ImageDecoder:
    """Image or CompressedImage messages of one stream → frames, with its 16-bit scale."""

    def __init__(self, msgtype: str) -> None:
        assert msgtype in IMAGE_TYPES, msgtype
        self._decode = image_array if msgtype == IMAGE else compressed_array
        self._scale: Scale16 | None = None

    def frame(self, msg: Any, t: float) -> Frame:
        """The message's image as an ``ArrayFrame`` at time ``t``."""
        img = self._decode(msg)
        if img.dtype == np.uint16:
            if self._scale is None:
                self._scale = Scale16.from_image(img)
            img = self._scale.apply(img)
        return ArrayFrame(t, img)


class BagSource:
    """One image topic of a ROS bag; iterate to get ``Frame`` objects in recorded order."""

    live = False

    def __init__(self, path: str | Path, topic: str | None = None) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        if not self.path.exists():
            raise InputError(f"{self.path}: no such bag file or folder")
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        with closing(self._reader()) as reader:
            images = {c.topic: c.msgtype for c in reader.connections if c.msgtype in IMAGE_TYPES}
            present = ", ".join(sorted(images)) or "none"
            if topic is None:
                if len(images) != 1:
                    raise InputError(
                        f"{self.path}: give --topic; image topics in the bag: {present}"
                    )
                (topic,) = images
            elif topic not in images:
                raise InputError(
                    f"{self.path}: no image topic '{topic}'; image topics in the bag: {present}"
                )
            conns = [c for c in reader.connections if c.topic == topic]
            self.expected_frames = sum(c.msgcount for c in conns) or None
        self.topic = topic
        self.msgtype = images[topic]
        self.name = f"{self.path}:{topic}"

    def _reader(self) -> AnyReader:
        reader = AnyReader([self.path], default_typestore=self._typestore)
        try:
            reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise InputError(f"{self.path}: not a readable ROS bag ({exc})") from None
        return reader

    def __iter__(self) -> Iterator[Frame]:
        decoder = ImageDecoder(self.msgtype)
        clock = RecordedClock(self.name, self._warn_once)  # receive times come in bursts
        with closing(self._reader()) as reader:
            conns = [c for c in reader.connections if c.topic == self.topic]
            for conn, recv_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                t = stamp_s(msg)
                if t is None:
                    t = recv_ns * 1e-9
                    self._warn_once(f"{self.name}: header.stamp is zero; using receive times")
                yield decoder.frame(msg, clock(t))

    def first_frame(self, index: int) -> Frame:
        """Decode up to message ``index`` (or the last one) in a separate pass."""
        last = None
        for i, frame in enumerate(self):
            last = frame
            if i >= index:
                break
        if last is None:
            raise InputError(f"{self.name}: the topic holds no messages")
        return last

    def _warn_once(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)
