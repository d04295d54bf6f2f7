"""Recorded video files through PyAV (paper §III-A, acquisition).

Frames carry the container's presentation timestamps, so variable-frame-rate files and
dropped frames keep their true timing. 4:2:0 YUV frames are passed on as planes
(``YuvFrame``) and converted only where the signal stage looks.

Decoding goes packet by packet: a packet the decoder rejects (a corrupt stretch in the
middle of a file) is skipped and counted (``extra["packets_skipped"]``, in the report,
with a warning), and decoding goes on with the next one. The hole it leaves in the frame
times is a timestamp gap like any other, so the engine rejects the windows spanning it
(``frame_gap``). A file whose container cannot be read further (cut short) ends there.
Only regular files are opened, and still images (PNG, JPEG …) are not taken for a
one-frame video.
"""

from __future__ import annotations

import logging
import queue
import stat
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import av
import numpy as np

from rrmon.errors import InputError
from rrmon.frames import ArrayFrame, Frame, YuvFrame
from rrmon.inputs import file_kind
from rrmon.workers import JOIN_S, join, next_item, start_worker

log = logging.getLogger(__name__)

FPS_RANGE = (0.5, 1000.0)  # frame rates a camera file can plausibly claim


def _plane(plane: av.video.plane.VideoPlane, height: int, width: int) -> np.ndarray:
    buf = np.frombuffer(plane, dtype=np.uint8)
    return buf.reshape(-1, plane.line_size)[:height, :width]


def to_frame(frame: av.VideoFrame, t: float) -> Frame:
    """Wrap a decoded PyAV frame without converting more than needed."""
    name = frame.format.name
    if name in ("yuv420p", "yuvj420p"):
        h, w = frame.height, frame.width
        full = name == "yuvj420p" or frame.color_range == 2
        return YuvFrame(
            t=t,
            y=_plane(frame.planes[0], h, w),
            u=_plane(frame.planes[1], (h + 1) // 2, (w + 1) // 2),
            v=_plane(frame.planes[2], (h + 1) // 2, (w + 1) // 2),
            full_range=full,
        )
    if name in ("gray", "gray8"):
        return ArrayFrame(t, frame.to_ndarray())
    if name.startswith("gray16"):
        return ArrayFrame(t, frame.to_ndarray(format="gray16le"))
    return ArrayFrame(t, frame.to_ndarray(format="rgb24"))


class FileSource:
    """A video file opened for one pass of decoding; iterate to get ``Frame`` objects."""

    def __init__(self, path: str | Path, threads: bool = True) -> None:
        self.path = Path(path)
        self.name = str(path)
        self.warnings: list[str] = []
        self.extra: dict[str, Any] = {"packets_skipped": 0}
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a folder, not a video file")
        mode = self.path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise InputError(f"{self.path}: {file_kind(mode)}, not a regular file")
        if self.path.stat().st_size == 0:
            raise InputError(f"{self.path}: the file is empty")
        try:
            # absolute: FFmpeg reads "2024-05-01T10:30:00.mp4" as protocol "2024-05-01T10"
            self._container = av.open(str(self.path.absolute()))
        except (av.error.FFmpegError, OSError, ValueError) as exc:
            raise InputError(f"{self.path}: not a readable video ({_short(exc)})") from None
        if not self._container.streams.video:
            self._container.close()
            raise InputError(f"{self.path}: the file has no video stream")
        fmt = self._container.format.name
        if fmt == "image2" or fmt.endswith("_pipe"):  # FFmpeg's demuxers for single images
            codec = self._container.streams.video[0].codec_context.name
            self._container.close()
            raise InputError(
                f"{self.path}: a still image ({codec.upper()}), not a video; rrmon needs a "
                "recording of at least one 15 s window"
            )
        self._stream = self._container.streams.video[0]
        if threads:
            self._stream.thread_type = "AUTO"
        ctx = self._stream.codec_context
        if ctx is None or not ctx.name:
            self._container.close()
            raise InputError(f"{self.path}: unsupported video codec")
        rate = self._stream.average_rate or self._stream.guessed_rate
        fps = float(rate) if rate else 0.0
        if fps and not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
            # time base or rate fields are damaged: every timestamp would be wrong too
            self._container.close()
            raise InputError(
                f"{self.path}: implausible frame rate in the file ({fps:.4g} fps, expected "
                f"{FPS_RANGE[0]:g}–{FPS_RANGE[1]:g}); its timestamps cannot be trusted"
            )
        self.nominal_fps = fps or None
        self.width, self.height = ctx.width, ctx.height
        dur = None
        if self._stream.duration and self._stream.time_base:
            dur = float(self._stream.duration * self._stream.time_base)
        elif self._container.duration:
            dur = self._container.duration / 1_000_000
        self.duration_s = dur if dur and dur > 0 else None
        frames = self._stream.frames
        if not frames and self.duration_s and self.nominal_fps:
            frames = int(round(self.duration_s * self.nominal_fps))
        self.expected_frames = frames or None

    def _decoded(self) -> Iterator[av.VideoFrame]:
        """Frames of the video stream, packet by packet, skipping undecodable packets.

        An error of the demuxer (the container cannot be read on) propagates; an error
        of the decoder on one packet is counted in ``extra["packets_skipped"]``.
        """
        skipped: list[float | None] = []  # the time of each packet skipped
        packets = self._container.demux(self._stream)
        while True:
            try:
                packet = next(packets)
            except StopIteration:
                break
            try:
                frames = packet.decode()
            except EOFError:  # the decoder is drained
                break
            except av.error.FFmpegError:  # corrupt data in this packet: go on with the next
                skipped.append(None if packet.pts is None else float(packet.pts * packet.time_base))
                self.extra["packets_skipped"] = len(skipped)
                continue
            yield from frames
        if skipped:
            times = [t for t in skipped if t is not None]
            where = f" between t={min(times):.1f} and {max(times):.1f} s" if times else ""
            self._warn_once(
                f"{self.path}: {len(skipped)} undecodable packets skipped{where}; windows "
                "spanning the gap are rejected (frame_gap)"
            )

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        fallback_dt = 1.0 / (self.nominal_fps or 30.0)
        t_last, stopped = None, False
        try:
            for frame in self._decoded():
                t = frame.time
                if t is None:
                    t = index * fallback_dt
                    self._warn_once(
                        f"{self.path}: frames without timestamps; assuming {1 / fallback_dt:g} fps"
                    )
                yield to_frame(frame, float(t))
                index, t_last = index + 1, t
        except (av.error.FFmpegError, EOFError, OSError) as exc:
            msg = f"{self.path}: decoding stopped after {index} frames ({_short(exc)})"
            if index == 0:
                raise InputError(msg) from None
            stopped = True
            self.warnings.append(msg + "; results use the frames that were readable")
            log.warning(self.warnings[-1])
        finally:
            self._container.close()
        if index == 0:
            skipped = self.extra["packets_skipped"]
            why = f" ({skipped} packets could not be decoded)" if skipped else ""
            raise InputError(f"{self.path}: no decodable video frames{why}")
        expected = self.expected_frames
        read = index + self.extra["packets_skipped"]  # a skipped packet is not a cut
        if expected and read < expected - max(2, 0.02 * expected) and not stopped:
            # FFmpeg stops quietly at a cut; the header still counts the missing frames
            self._warn_once(
                f"{self.path}: the file ends after {index} of {expected} frames "
                f"({t_last:.1f} s), it looks truncated; results use the frames that were readable"
            )

    def _warn_once(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)
            log.warning(message)

    def first_frame(self, index: int) -> Frame:
        """Decode up to frame ``index`` (or the last one) in a separate pass."""
        last = None
        for i, frame in enumerate(FileSource(self.path, threads=False)):
            last = frame
            if i >= index:
                break
        assert last is not None
        return last


def _short(exc: BaseException) -> str:
    # FFmpeg errors read "[Errno N] reason: 'path'"; the path is already in the message
    reason = getattr(exc, "strerror", None) if isinstance(exc, av.error.FFmpegError) else None
    text = str(reason or exc).strip() or type(exc).__name__
    return text.splitlines()[0][:200]


PREFETCH_FRAMES = 16  # decoded frames held ahead of the consumer, at most
# ... and at most this many bytes of them: the queue is full whenever the consumer waits
# (for the pose model's warm-up, at least), so its size is part of the peak memory
PREFETCH_BYTES = 16 * 2**20
_END = object()


def prefetch_depth(width: int | None, height: int | None) -> int:
    """Frames ``prefetch`` holds for 4:2:0 frames of this size: 16 up to 960×540, 5 at 1080p."""
    if not width or not height:
        return PREFETCH_FRAMES
    frame_bytes = width * height * 3 // 2
    return max(2, min(PREFETCH_FRAMES, PREFETCH_BYTES // frame_bytes))


def prefetch(frames: Iterable[Frame], depth: int | None = None) -> Iterator[Frame]:
    """Iterate ``frames`` on a worker thread, up to ``depth`` frames ahead of the caller.

    The decoder keeps working (it releases the GIL) while the caller runs pose
    detection or a window's analysis, instead of stalling once its own threads have
    finished their frames. Order and content are those of ``frames``; an exception of
    the iteration is raised here; closing this iterator stops the worker. ``depth``
    defaults to ``prefetch_depth`` of the source's ``width`` and ``height`` when it has
    them.
    """
    if depth is None:
        depth = prefetch_depth(getattr(frames, "width", None), getattr(frames, "height", None))
    q: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def put(item: object) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        it = iter(frames)
        try:
            for frame in it:
                if not put(frame):
                    break
            else:
                put(_END)
        except BaseException as exc:  # handed to the consumer
            put(exc)
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    worker = start_worker(work, name="rrmon-decode")
    try:
        while (item := next_item(q, worker)) is not _END:
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        join(worker, JOIN_S)  # a worker still decoding closes its container when done
