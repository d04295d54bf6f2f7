"""``rrmon analyze`` on HTTP: a file on a server, and a bursty MJPEG server that dies (issue 24).

* ``analyze http://host/clip.mp4`` went through OpenCV as a live stream: its clock ran at
  200+ fps and the file replayed for ever. A URL of a file is read as a file, with its
  own timestamps, to its end (the server supports ranges, as real ones do, so FFmpeg
  can read an index at the end of the file).
* An MJPEG server that sends 10 fps as bursts of 5 frames every half second made the
  window frame rate 400–600 fps and memory grow without bound; when it died, ``analyze``
  reconnected for ever. The frames now get their rate over seconds, and ``analyze``
  ends a while after the stream does.

``analyze`` runs as a subprocess with a deadline, so a run that never ends fails the test
instead of hanging it.
"""

from __future__ import annotations

import contextlib
import http.server
import json
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from test_live_data import ROI, breathing_frames, write_mp4
from test_sources_mjpeg import FPS, RR_BPM, MjpegServer, _jpegs

pytestmark = pytest.mark.slow

DEADLINE_S = 150.0  # far beyond the runs' own length: only a run that never ends meets it


def analyze_url(url: str, report_path: Path) -> dict:
    """``rrmon analyze URL --roi ROI --json REPORT`` in a subprocess; the report."""
    args = [sys.executable, "-m", "rrmon", "analyze", url, "--roi", ROI]
    try:
        done = subprocess.run(
            [*args, "--json", str(report_path), "-q"],
            capture_output=True,
            text=True,
            timeout=DEADLINE_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"analyze {url} did not end within {DEADLINE_S:g} s")
    assert done.returncode == 0, done.stderr
    return json.loads(report_path.read_text())


class RangeServer:
    """Serves one file over HTTP with byte ranges (``Range: bytes=a-b`` → 206)."""

    def __init__(self, path: Path) -> None:
        data = path.read_bytes()
        self.requests = 0
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                server.requests += 1
                if self.path != "/" + path.name:
                    self.send_error(404)
                    return
                start, end = 0, len(data) - 1
                m = re.fullmatch(r"bytes=(\d+)-(\d*)", self.headers.get("Range", ""))
                if m:
                    start = int(m.group(1))
                    end = min(end, int(m.group(2))) if m.group(2) else end
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{end}/{len(data)}")
                else:
                    self.send_response(200)
                self.send_header("Accept-Ranges", "bytes")
                self.send_header("Content-Type", "video/mp4")
                self.send_header("Content-Length", str(end - start + 1))
                self.end_headers()
                with contextlib.suppress(BrokenPipeError, ConnectionResetError):
                    self.wfile.write(data[start : end + 1])

            def log_message(self, *_args: object) -> None:
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/{path.name}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> RangeServer:
        self.thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def test_a_url_of_a_file_is_read_once_with_its_own_timestamps(tmp_path: Path) -> None:
    clip = write_mp4(tmp_path / "clip.mp4", breathing_frames(30.0))  # moov at the end
    with RangeServer(clip) as server:
        report = analyze_url(server.url, tmp_path / "r.json")
    assert report["duration_s"] == pytest.approx(30.0, abs=0.2)  # once, not replayed
    assert report["fps"] == pytest.approx(10.0)  # the file's timestamps
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)
    assert "clock" not in report  # not a live stream's arrival clock


def test_a_bursty_mjpeg_server_that_dies_gives_its_rate_and_analyze_ends(tmp_path: Path) -> None:
    bursts = MjpegServer(list(_jpegs()), send_at=lambda k: (k // 5) * 5 / FPS)
    with bursts as server:
        report = analyze_url(server.url, tmp_path / "r.json")
    assert server.done.is_set()
    windows = report["windows"]
    assert len(windows) >= 2, windows
    for w in windows:  # each window's rate is the stream's, not its bursts'
        assert w["fps"] == pytest.approx(FPS, rel=0.1), windows
    assert report["rr_bpm"] == pytest.approx(RR_BPM, abs=1.0)
    assert report["clock"] == "arrival"
    assert any("source_ended" in w for w in report["warnings"]), report["warnings"]
