"""H.264 writing with PyAV: planar 4:2:0 frames in, exact timestamps out.

Frames are handed over as I420 buffers (Y, then U, then V, limited-range BT.601 as
OpenCV's ``RGB2YUV_I420`` writes them) and encoded on a worker thread, so that
rendering the next frame overlaps with x264. Presentation timestamps are frame
indices in a time base of 1/fps, so frame *i* is at exactly *i/fps* seconds.
"""

from __future__ import annotations

import queue
import threading
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from rrmon.workers import WorkerGone, join, put_item

CRF = 18  # high enough quality that sub-pixel chest motion survives
PRESET = "ultrafast"  # x264 "fast" needs minutes for 70 s of noisy 1080p on 2 cores


class H264Writer:
    """Write I420 frames of one size to an MP4 file; use as a context manager."""

    def __init__(
        self,
        path: Path,
        width: int,
        height: int,
        fps: float,
        preset: str = PRESET,
        crf: int = CRF,
    ):
        self.rate = Fraction(fps).limit_denominator(1001)
        self.container = av.open(str(path), mode="w")
        stream = self.container.add_stream("libx264", rate=self.rate)
        stream.width, stream.height = width, height
        stream.pix_fmt = "yuv420p"
        stream.codec_context.time_base = 1 / self.rate
        stream.options = {"crf": str(crf), "preset": preset}
        self.stream = stream
        self.count = 0
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=4)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while (buf := self._queue.get()) is not None:
                frame = av.VideoFrame.from_ndarray(buf, format="yuv420p")
                frame.pts = self.count
                frame.time_base = 1 / self.rate
                self.count += 1
                for packet in self.stream.encode(frame):
                    self.container.mux(packet)
            for packet in self.stream.encode():
                self.container.mux(packet)
        except BaseException as exc:  # re-raised in the caller's thread
            self._error = exc

    def write(self, i420: np.ndarray) -> None:
        """Queue one (H·3/2)×W uint8 I420 buffer (copied: the caller may reuse it)."""
        if self._error is not None:
            raise self._error
        try:
            put_item(self._queue, i420.copy(), self._thread)
        except WorkerGone:  # it failed while this waited
            raise self._error or RuntimeError("the H.264 writer's thread ended") from None

    def close(self) -> None:
        """Flush the encoder and finish the file."""
        if self._thread.is_alive():
            put_item(self._queue, None, self._thread)
        join(self._thread)
        self.container.close()
        if self._error is not None:
            raise self._error

    def __enter__(self) -> H264Writer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
