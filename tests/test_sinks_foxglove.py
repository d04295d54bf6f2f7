"""The Foxglove live view: a real WebSocket client on loopback, and the MCAP read back."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from test_live_data import ROI, breathing_frames, write_bag
from test_monitor import _records, _run
from websockets.sync.client import connect

from rrmon.errors import UsageError
from rrmon.sinks.foxglove import FoxgloveSink, parse_endpoint

# the SDK's server speaks foxglove.sdk.v1 (a superset of foxglove.websocket.v1) and
# refuses a client that offers only the older name; the Foxglove app offers both
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WINDOW = {
    "kind": "window",
    "t_s": 18.0,
    "window_start_s": 3.0,
    "window_end_s": 18.0,
    "sqi": 0.81,
    "accepted": True,
    "reason": None,
    "rr_bpm": 15.1,
    "rolling_rr_bpm": 15.1,
    "rolling_windows": 1,
    "status": "ok",
}


def _messages(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with path.open("rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append(message.data)
    return out


def test_a_websocket_client_subscribes_and_receives_the_rate() -> None:
    sink = FoxgloveSink(("127.0.0.1", 0))
    try:
        assert sink.url == f"ws://127.0.0.1:{sink.port}"
        with connect(sink.url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:  # type: ignore[arg-type]
            info = json.loads(ws.recv(timeout=10))
            assert info["op"] == "serverInfo" and info["name"] == "rrmon"
            advertised = json.loads(ws.recv(timeout=10))
            assert advertised["op"] == "advertise"
            channels = {c["topic"]: c for c in advertised["channels"]}
            assert set(channels) == {"/rrmon/rr", "/rrmon/window", "/rrmon/events", "/rrmon/roi"}
            assert channels["/rrmon/roi"]["schemaName"] == "foxglove.CompressedImage"
            sub = {"id": 7, "channelId": channels["/rrmon/rr"]["id"]}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
            data = None
            for k in range(300):  # until the server has processed the subscription (30 s at most)
                sink.emit({**WINDOW, "rolling_rr_bpm": 15.0 + k / 100})
                try:
                    data = ws.recv(timeout=0.1)
                except TimeoutError:
                    continue
                break
        assert isinstance(data, bytes)
        opcode, sub_id, _log_time_ns = struct.unpack_from("<BIQ", data)
        assert (opcode, sub_id) == (1, 7)  # message data, on our subscription
        payload = json.loads(data[13:])
        assert payload["status"] == "ok" and 15.0 <= payload["rolling_rr_bpm"] < 16.0
    finally:
        sink.close()


def test_overlays_are_throttled_encoded_and_recorded(tmp_path: Path) -> None:
    clock = [0.0]
    sink = FoxgloveSink(mcap=tmp_path / "v.mcap", clock=lambda: clock[0])
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[..., 0] = 200  # red
    sent = []
    for t in (0.0, 0.2, 0.5, 0.6, 1.0):
        clock[0] = t
        sent.append(sink.image(t, rgb))
    clock[0] = 10.0
    sent.append(sink.image(1.05, rgb))  # wall time has passed, session time has not
    sink.emit(WINDOW)
    sink.close()
    assert sent == [True, False, True, False, True, False]
    from foxglove.messages import CompressedImage

    images = _messages(tmp_path / "v.mcap")["/rrmon/roi"]
    assert len(images) == 3
    with pytest.raises(ValueError, match="H×W×3 uint8"):
        FoxgloveSink(mcap=tmp_path / "w.mcap").image(0.0, np.zeros((4, 4), np.uint8))
    fields = _protobuf_fields(images[0])
    # foxglove.CompressedImage: 1 timestamp, 2 data, 3 format, 4 frame_id
    assert fields[3] == b"jpeg" and fields[4] == b"camera"
    decoded = cv2.imdecode(np.frombuffer(fields[2], np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (48, 64, 3) and abs(int(decoded[..., 2].mean()) - 200) < 8
    assert CompressedImage.get_schema().name == "foxglove.CompressedImage"


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = buf[i]
        value |= (b & 0x7F) << shift
        i, shift = i + 1, shift + 7
        if not b & 0x80:
            return value, i


def _protobuf_fields(buf: bytes) -> dict[int, bytes]:
    """The length-delimited fields of a protobuf message (all CompressedImage has)."""
    fields, i = {}, 0
    while i < len(buf):
        key, i = _varint(buf, i)
        assert key & 7 == 2, key
        n, i = _varint(buf, i)
        fields[key >> 3], i = buf[i : i + n], i + n
    return fields


def test_monitor_serves_and_records_the_same_rates(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam": ("mono8", breathing_frames(24.0))})
    rec = tmp_path / "live.mcap"
    out = _run(
        str(bag), "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"), "-q",
        "--foxglove", "127.0.0.1:0", "--mcap", str(rec), "--json", str(tmp_path / "r.json"),
    )  # fmt: skip
    assert "Foxglove live view: ws://127.0.0.1:" in out
    updates = [u for u in _records(tmp_path / "u.jsonl") if u["kind"] == "window"]
    assert len(updates) == 2
    messages = _messages(rec)
    rates = [json.loads(m)["rolling_rr_bpm"] for m in messages["/rrmon/rr"]]
    assert rates == [u["rolling_rr_bpm"] for u in updates]
    windows = [json.loads(m) for m in messages["/rrmon/window"]]
    assert [(w["sqi"], w["accepted"]) for w in windows] == [
        (u["sqi"], u["accepted"]) for u in updates
    ]
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["foxglove"]["server"].startswith("ws://127.0.0.1:")
    assert report["foxglove"]["mcap"] == str(rec) and "ros2" not in report


def test_the_mcap_file_survives_a_crash(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    script = textwrap.dedent(
        f"""
        import os, signal
        from pathlib import Path
        from rrmon.sinks.foxglove import FoxgloveSink
        sink = FoxgloveSink(mcap=Path({str(path)!r}))
        for k in range(3):
            sink.emit({{**{WINDOW!r}, "t_s": 18.0 + 5 * k}})
        sink.emit({{"kind": "event", "event": "source_lost", "t_s": 30.0}})
        sink._rr.log({{"t_s": 99.0}})  # after the last finished chunk: lost
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert proc.returncode == -9, proc.stderr.decode()
    # no summary, no footer: a seeking reader gives up, a streaming one reads every
    # finished chunk and stops at the unfinished one (as `mcap recover` would)
    with path.open("rb") as fh, pytest.raises(McapError):
        list(make_reader(fh).iter_messages())
    got: list[tuple[str, dict]] = []
    with path.open("rb") as fh, pytest.raises(McapError):
        for _s, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
            got.append((channel.topic, json.loads(message.data)))
    assert [m["t_s"] for topic, m in got if topic == "/rrmon/rr"] == [18.0, 23.0, 28.0]
    assert [m["event"] for topic, m in got if topic == "/rrmon/events"] == ["source_lost"]


def test_a_full_disk_ends_the_recording_not_the_session(tmp_path: Path) -> None:
    """Issue 33, item 1: a write error on an output is a warning; the session goes on."""

    class FullDisk:  # what the SDK's writer raises once the file system is full
        def flush(self) -> None:
            raise RuntimeError("FoxgloveError: MCAP error: I/O error from writing")

        def close(self) -> None:
            raise RuntimeError("FoxgloveError: MCAP error: attempted another write")

    sink = FoxgloveSink(mcap=tmp_path / "full.mcap")
    real, sink._writer = sink._writer, FullDisk()
    for k in range(3):
        sink.emit({**WINDOW, "t_s": 18.0 + 5 * k})  # never raises
    rgb = np.zeros((60, 80, 3), np.uint8)
    assert sink.image(30.0, rgb) in (True, False)
    sink.close()
    real.close()
    assert sink.error is not None and "recording stopped" in sink.error
    assert sink.warnings == [sink.error]


def test_mcap_never_overwrites_a_file(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam": ("mono8", breathing_frames(1.0))})
    (recording,) = bag.glob("*.mcap")
    before = recording.read_bytes()
    with pytest.raises(UsageError, match="never replaces an input"):
        _run(str(recording), "--roi", ROI, "--mcap", str(recording), "-q")
    assert recording.read_bytes() == before
    with pytest.raises(UsageError, match=r"\.mcap"):
        _run(str(recording), "--roi", ROI, "--mcap", str(tmp_path / "out.bag"), "-q")


def test_endpoints() -> None:
    assert parse_endpoint("8765") == ("127.0.0.1", 8765)
    assert parse_endpoint("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_endpoint("[::1]:9000") == ("::1", 9000)
    for bad in ("", "host:", ":80", "99999", "x:y"):
        with pytest.raises(UsageError, match=r"\[HOST:\]PORT"):
            parse_endpoint(bad)


def test_an_ipv6_address_is_shown_in_brackets() -> None:
    """Issue 33, low items: ``--foxglove [::1]:PORT`` on a port in use said ``::1:PORT``."""
    import socket

    with socket.socket(socket.AF_INET6) as busy:
        busy.bind(("::1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(UsageError, match=rf"^--foxglove \[::1\]:{port}: cannot listen"):
            FoxgloveSink(("::1", port))
    sink = FoxgloveSink(("::1", 0))
    try:
        assert sink.url == f"ws://[::1]:{sink.port}"
    finally:
        sink.close()


def test_nothing_listens_or_publishes_by_default(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rrmon.sinks.foxglove
    import rrmon.sinks.ros2

    def refuse(*_a: object, **_k: object) -> None:
        raise AssertionError("a listener or publisher was opened")

    monkeypatch.setattr(rrmon.sinks.foxglove, "FoxgloveSink", refuse)
    monkeypatch.setattr(rrmon.sinks.ros2, "open_publisher", refuse)
    bag = write_bag(tmp_path / "bag", {"/cam": ("mono8", breathing_frames(19.0))})
    _run(str(bag), "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"), "-q")
    assert len(_records(tmp_path / "u.jsonl")) == 1


def test_the_command_line_starts_without_dds_or_foxglove() -> None:
    code = (
        "import sys, rrmon.cli; rrmon.cli._register(); "
        "print(sorted(m for m in ('cyclonedds', 'foxglove', 'mcap', 'rclpy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
