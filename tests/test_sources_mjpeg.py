"""An HTTP MJPEG stream is timed by frame arrival, not OpenCV's 25 fps counter (issue 17).

A loopback HTTP server in this process plays the breathing test scene (10 BPM, 10 fps)
as ``multipart/x-mixed-replace`` JPEG frames paced at 10 fps, as an IP camera or a
robot's ``/stream.mjpg`` does. MJPEG over HTTP carries no timestamps; OpenCV's position
counter assumes 25 fps, which made 10 BPM read as 25. ``rrmon monitor URL`` must give
about 10 BPM, report ``clock: "arrival"`` and the measured rate, and warn that the
claimed 25 fps is not what arrives.
"""

from __future__ import annotations

import _thread
import http.server
import json
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import pytest
from test_faults_input import run_main
from test_live_data import ROI, breathing_frames

pytestmark = pytest.mark.slow

FPS, RR_BPM = 10, 10.0
DURATION_S = 24.0  # the 30 discarded frames, then two 15 s windows 5 s apart


class MjpegServer:
    """Serves ``/stream.mjpg`` once, paced at ``FPS``; later requests get 404.

    ``send_at(k)`` is when frame ``k`` is sent, in seconds from the request (a bursty
    server sends several at once).
    """

    def __init__(self, jpegs: list[bytes], send_at: Callable[[int], float] | None = None) -> None:
        self.jpegs = jpegs
        self.send_at = send_at or (lambda k: k / FPS)
        self.done = threading.Event()
        self.requests = 0
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                server.requests += 1
                if self.path != "/stream.mjpg" or server.requests > 1:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                t0 = time.monotonic()
                try:
                    for k, jpg in enumerate(server.jpegs):
                        delay = t0 + server.send_at(k) - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                        head = f"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpg)}"
                        self.wfile.write(head.encode() + b"\r\n\r\n" + jpg + b"\r\n")
                        self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError):
                    pass
                finally:
                    server.done.set()

            def log_message(self, *_args: object) -> None:
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/stream.mjpg"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> MjpegServer:
        self.thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _jpegs() -> Iterator[bytes]:
    for _t, rgb in breathing_frames(DURATION_S, rr_bpm=RR_BPM, fps=FPS):
        ok, buf = cv2.imencode(
            ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95]
        )
        assert ok
        yield buf.tobytes()


def _ctrl_c_after(done: threading.Event, extra_s: float) -> None:
    """Ctrl-C for the monitor once the stream has ended (it would reconnect for ever)."""
    # with SIGINT ignored (inherited from a background job) interrupt_main does nothing
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler

    def wait() -> None:
        done.wait(DURATION_S + 60.0)
        time.sleep(extra_s)
        _thread.interrupt_main()

    threading.Thread(target=wait, daemon=True).start()


def test_http_mjpeg_stream_is_timed_by_arrival(tmp_path: Path, monkeypatch, capsys) -> None:
    report_path = tmp_path / "r.json"
    with MjpegServer(list(_jpegs())) as server:
        _ctrl_c_after(server.done, 1.5)
        code, _out, err = run_main(
            monkeypatch,
            capsys,
            "monitor",
            server.url,
            "--roi",
            ROI,
            "--json",
            str(report_path),
            "-q",
        )
    assert code == 0, err
    report = json.loads(report_path.read_text())
    assert report["live"]["ended_by"] == "interrupted"
    accepted = [w for w in report["windows"] if w["accepted"]]
    assert len(report["windows"]) >= 2 and accepted, report["windows"]
    assert report["rr_bpm"] == pytest.approx(RR_BPM, abs=1.0)  # not 25
    assert report["clock"] == "arrival"
    assert report["claimed_fps"] == pytest.approx(25.0)  # what OpenCV assumes for MJPEG
    assert report["measured_fps"] == pytest.approx(FPS, rel=0.1)
    assert report["fps"] == pytest.approx(FPS, rel=0.1)
    assert any("claims 25 fps" in w and "arrive at" in w for w in report["warnings"])


def test_arrival_is_the_default_only_for_streams_without_timestamps() -> None:
    from rrmon.sources.camera import default_clock

    assert default_clock("http://robot:8080/stream.mjpg", "MJPG") == "arrival"
    assert default_clock("https://cam/video", "H264") == "arrival"
    assert default_clock("tcp://robot:5000", "MJPG") == "arrival"
    assert default_clock("rtsp://robot:8554/front", "H264") == "stream"  # RTP timestamps
    assert default_clock("/dev/video0", "MJPG") == "wall"
