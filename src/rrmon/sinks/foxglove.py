"""The operator's live view in Foxglove: a WebSocket server and an MCAP recording.

``--foxglove [HOST:]PORT`` serves the Foxglove WebSocket protocol (``foxglove-sdk``;
Foxglove: "Open connection" → "Foxglove WebSocket" → ``ws://HOST:PORT``), bound to
127.0.0.1 unless a host is given. ``--mcap FILE`` records the same channels:

========================  ======================================================  =====
channel                   content                                                 when
========================  ======================================================  =====
``/rrmon/rr``             ``t_s``, ``rolling_rr_bpm`` (null while none), window   every
                          ``rr_bpm``, ``rolling_windows``, ``status`` (JSON)      window
``/rrmon/window``         the whole window record: SQI and its parts              every
                          (spectral flatness, peak prominence, autocorrelation),  window
                          ``accepted``, ``reason``, ``rr_bpm`` (JSON)
``/rrmon/events``         event and modality-switch records (JSON)                each
``/rrmon/roi``            the ROI overlay, ``foxglove.CompressedImage`` JPEG      ≤ 2/s
========================  ======================================================  =====

The overlay arrives already rendered and already blurred (``image(t_s, rgb)``, from
``rrmon.session.live.Monitor`` through ``rrmon.outputs.overlay``); this module only throttles
(``wants_image``) and encodes it. Log times are the wall clock.

The MCAP file is written in place with zstd chunks, and every window and event record
ends the current chunk (``MCAPWriter.flush``): a crash leaves a file that an MCAP reader
reads up to the last finished chunk, i.e. losing at most the last few seconds (the
summary at the end of the file, which seeking readers want, is written on close). An
existing file is never overwritten, so neither is an input. A write that fails (a full
disk) ends the recording, not the session: the file keeps what came before, the live
view goes on, and ``error`` says why (the monitor's warnings, exit 5 at the end).
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rrmon.errors import UsageError
from rrmon.sinks import Record

log = logging.getLogger(__name__)

PREFIX = "/rrmon"
IMAGE_HZ = 2.0
JPEG_QUALITY = 80
CHUNK_BYTES = 256 * 1024
DEFAULT_HOST = "127.0.0.1"

_NUM = {"type": ["number", "null"]}
RR_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "rrmon.RollingRate",
    "properties": {
        "t_s": _NUM,
        "rolling_rr_bpm": _NUM,
        "rr_bpm": _NUM,
        "rolling_windows": {"type": "integer"},
        "status": {"type": "string"},
    },
}
WINDOW_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "rrmon.Window",
    "properties": {
        "window_start_s": _NUM,
        "window_end_s": _NUM,
        "sqi": _NUM,
        "spectral_flatness": _NUM,
        "peak_prominence": _NUM,
        "autocorr": _NUM,
        "accepted": {"type": "boolean"},
        "reason": {"type": ["string", "null"]},
        "rr_bpm": _NUM,
        "status": {"type": "string"},
    },
}
EVENT_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "rrmon.Event",
    "properties": {"kind": {"type": "string"}, "event": {"type": "string"}, "t_s": _NUM},
}


def parse_endpoint(text: str, option: str = "--foxglove") -> tuple[str, int]:
    """``8765`` → (127.0.0.1, 8765); ``0.0.0.0:8765``, ``[::1]:8765`` → that host."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise UsageError(f"{option} {text}: give [HOST:]PORT, e.g. 8765 or 0.0.0.0:8765")
    return host, int(port)


def show_endpoint(host: str, port: int | str) -> str:
    """``host:port`` as a URL writes it, an IPv6 host in brackets (``parse_endpoint``'s
    inverse): ``[::]:8080``, not ``:::8080``.

    Examples
    --------
    >>> show_endpoint("::", 8080), show_endpoint("0.0.0.0", 8765)
    ('[::]:8080', '0.0.0.0:8765')
    """
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def check_mcap_path(path: Path) -> Path:
    """``path`` when it can be created; an existing file (an input, say) is refused."""
    if path.exists():
        raise UsageError(
            f"--mcap {path}: the file exists and rrmon never overwrites one; "
            "give a new name or remove it"
        )
    if path.suffix != ".mcap":
        raise UsageError(f"--mcap {path}: give a file name ending in .mcap")
    return path


class FoxgloveSink:
    """Monitor records (and ROI overlays) to a Foxglove server and/or an MCAP file."""

    def __init__(
        self,
        endpoint: tuple[str, int] | None = None,
        mcap: Path | None = None,
        image_hz: float = IMAGE_HZ,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        import foxglove
        from foxglove.channels import CompressedImageChannel

        assert endpoint is not None or mcap is not None
        self._clock = clock
        self._min_dt = 1.0 / image_hz
        self._last_image: tuple[float, float] | None = None  # (t_s, clock)
        self._ctx = foxglove.Context()
        self.mcap_path = check_mcap_path(Path(mcap)) if mcap is not None else None
        self._writer = None
        self._server = None
        self.url: str | None = None
        self.error: str | None = None
        ctx = self._ctx
        self._rr = foxglove.Channel(f"{PREFIX}/rr", schema=RR_SCHEMA, context=ctx)
        self._window = foxglove.Channel(f"{PREFIX}/window", schema=WINDOW_SCHEMA, context=ctx)
        self._events = foxglove.Channel(f"{PREFIX}/events", schema=EVENT_SCHEMA, context=ctx)
        self._image = CompressedImageChannel(f"{PREFIX}/roi", context=ctx)
        if self.mcap_path is not None:
            from foxglove.mcap import MCAPCompression, MCAPWriteOptions

            self.mcap_path.parent.mkdir(parents=True, exist_ok=True)
            options = MCAPWriteOptions(
                compression=MCAPCompression.Zstd, chunk_size=CHUNK_BYTES, profile=""
            )
            try:
                self._writer = foxglove.open_mcap(
                    self.mcap_path, allow_overwrite=False, context=ctx, writer_options=options
                )
            except Exception as exc:  # the SDK's own error types (exists, permission, …)
                raise UsageError(f"--mcap {self.mcap_path}: cannot create it ({exc})") from None
        if endpoint is not None:
            host, port = endpoint
            try:
                self._server = foxglove.start_server(
                    name="rrmon", host=host, port=port, context=ctx
                )
            except Exception as exc:  # the SDK raises its own error types for bind failures
                self.close()
                where = show_endpoint(host, port)
                raise UsageError(f"--foxglove {where}: cannot listen ({exc})") from None
            self.url = f"ws://{show_endpoint(host, self._server.port)}"

    @property
    def port(self) -> int | None:
        """The server's port (the one chosen when 0 was asked), or None without a server."""
        return None if self._server is None else int(self._server.port)

    def describe(self) -> dict[str, Any]:
        """What this sink exposes, for the report."""
        return {
            "server": self.url,
            "mcap": None if self.mcap_path is None else str(self.mcap_path),
            "channels": [f"{PREFIX}/{c}" for c in ("rr", "window", "events", "roi")],
        }

    @property
    def warnings(self) -> list[str]:
        """What went wrong, for the session's report."""
        return [self.error] if self.error else []

    def _failed(self, exc: BaseException) -> None:
        """A log that failed: the recording (whose write it must have been) ends there;
        the live view goes on. Said once."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(Exception):  # unregisters it, whatever it says
                writer.close()
            text = (
                f"--mcap {self.mcap_path}: recording stopped ({exc}); the file holds what "
                "came before, and the live view goes on"
            )
        else:
            text = f"Foxglove: a record could not be sent ({exc}); the session goes on"
        if self.error is None:
            self.error = text
            log.warning(text)

    def emit(self, record: Record) -> None:
        try:
            self._emit(record)
        except Exception as exc:  # an output: the session goes on without it
            self._failed(exc)

    def _emit(self, record: Record) -> None:
        if record["kind"] == "window":
            self._rr.log(
                {
                    "t_s": record["t_s"],
                    "rolling_rr_bpm": record["rolling_rr_bpm"],
                    "rr_bpm": record["rr_bpm"],
                    "rolling_windows": record["rolling_windows"],
                    "status": record["status"],
                }
            )
            self._window.log(json.dumps(record, allow_nan=False))
        else:
            self._events.log(json.dumps(record, allow_nan=False))
        if self._writer is not None:
            self._writer.flush()  # end the chunk: a crash keeps everything up to here

    def wants_image(self, t_s: float) -> bool:
        """Whether the last overlay went at least 1/hz ago, in session and wall time."""
        if self._last_image is None:
            return True
        t_prev, c_prev = self._last_image
        return t_s - t_prev >= self._min_dt and self._clock() - c_prev >= self._min_dt

    def image(self, t_s: float, rgb: np.ndarray) -> bool:
        """Send an H×W×3 uint8 RGB overlay (already blurred) unless one went < 1/hz ago.

        Throttled on both the session time ``t_s`` and the wall clock, so a recording
        replayed faster than real time does not flood the viewer. Returns whether sent.
        """
        import cv2
        from foxglove.messages import CompressedImage, Timestamp

        if not self.wants_image(t_s):
            return False
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"overlay must be H×W×3 uint8 RGB, got {rgb.shape} {rgb.dtype}")
        ok, jpeg = cv2.imencode(
            ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
        )
        assert ok
        self._last_image = (t_s, self._clock())
        try:
            self._image.log(
                CompressedImage(
                    timestamp=Timestamp.from_epoch_secs(time.time()),
                    frame_id="camera",
                    data=jpeg.tobytes(),
                    format="jpeg",
                )
            )
        except Exception as exc:  # an output: the session goes on without it
            self._failed(exc)
            return False
        return True

    def close(self) -> None:
        """Finish the MCAP file (summary and footer) and stop the server."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.close()
            except Exception as exc:  # its last write: said, the session ends as it would
                self.error = self.error or f"--mcap {self.mcap_path}: finishing it failed ({exc})"
                log.warning(self.error)
        if self._server is not None:
            self._server.stop()
            self._server = None
