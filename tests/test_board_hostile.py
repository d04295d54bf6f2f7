"""The casualty board against hostile clients (issue 33, items 2, 6 and 17): idle
connections by the thousand, a foreign Host name (DNS rebinding), and a card that must
say what the report says. Every server is on 127.0.0.1; every wait is bounded."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from rrmon.breathing.aggregate import verdict_of
from rrmon.triage.board.app import BoardServer, ConnectionLimit, host_name
from rrmon.triage.board.state import CasualtyBoard
from rrmon.triage.start import triage_hint


def _window(pid: int, t: float, rr: float | None, breathing: str, distress=None) -> dict:
    return {
        "kind": "window",
        "t_s": t,
        "person_id": pid,
        "rr_60s_bpm": rr,
        "rr_60s": {"measured_fraction": 1.0},
        "breathing": breathing,
        "respiratory_distress": distress,
        "status": "ok",
    }


def _event(pid: int, t: float, ev: dict, detail: str) -> dict:
    return {"kind": "event", "t_s": t, "person_id": pid, "detail": detail, "breathing_event": ev}


@pytest.fixture
def served() -> object:
    board = CasualtyBoard()
    board.emit(_window(1, 30.0, 14.0, "present", False))
    board.thumbs[1] = b"\xff\xd8jpeg"
    server = BoardServer(board, "127.0.0.1", 0)
    assert server.wait_started(), "the board did not start"
    yield server
    server.close()


@pytest.mark.parametrize("path", ["/", "/api/casualties", "/api/events", "/api/thumb/1.jpg"])
def test_a_foreign_host_name_is_refused(served: BoardServer, path: str) -> None:
    """Issue 33, item 6: ``Host: evil.example`` on the loopback board returned the cards."""
    with httpx.Client(base_url=served.url, timeout=10) as client:
        got = client.get(path, headers={"Host": "evil.example"})
        assert got.status_code == 403 and "14" not in got.text
        assert got.headers["x-content-type-options"] == "nosniff"
        for host in (f"127.0.0.1:{served.port}", f"localhost:{served.port}", "LOCALHOST"):
            if path == "/api/events":
                continue  # a stream: answered, not ended
            assert client.get(path, headers={"Host": host}).status_code == 200, host


def test_with_a_token_every_host_needs_the_token() -> None:
    board = CasualtyBoard()
    server = BoardServer(board, "127.0.0.1", 0, token="t0ken")
    try:
        assert server.wait_started()
        with httpx.Client(base_url=server.url, timeout=10) as client:
            evil = {"Host": "evil.example"}
            refused = client.get("/api/casualties", headers=evil)
            assert refused.status_code == 401
            assert refused.headers["www-authenticate"].startswith("Bearer")
            assert "default-src 'self'" in refused.headers["content-security-policy"]
            auth = evil | {"Authorization": "Bearer t0ken"}
            assert client.get("/api/casualties", headers=auth).status_code == 200
    finally:
        server.close()


def test_host_names() -> None:
    assert host_name("127.0.0.1:8080") == "127.0.0.1" and host_name("[::1]") == "[::1]"
    assert host_name("") == ""


def test_past_the_bound_the_oldest_untrusted_connection_goes_first() -> None:
    class Conn:
        def __init__(self, n: int) -> None:
            self.client, self.closed = ("127.0.0.1", n), False
            self.transport = self

        def abort(self) -> None:
            self.closed = True

    limit = ConnectionLimit(3)
    a, b, c, d, e = (Conn(n) for n in range(5))
    for conn in (a, b, c):
        limit.admit(conn)
    limit.trust(a.client)  # a passed the guard: an operator's page
    limit.admit(d)
    assert b.closed and not a.closed and list(limit.open) == [a, c, d]
    limit.trust(c.client)
    limit.trust(d.client)
    limit.admit(e)  # every open one is trusted: the new one is refused
    assert e.closed and list(limit.open) == [a, c, d]


CHILD = """
import json, os, resource, sys, time
resource.setrlimit(resource.RLIMIT_NOFILE, (256, 256))
from pathlib import Path
from rrmon.triage.board import app
from rrmon.triage.board.state import CasualtyBoard
app.FIRST_REQUEST_S = float(sys.argv[2])
board = CasualtyBoard()
board.emit({"kind": "window", "t_s": 30.0, "person_id": 1, "rr_60s_bpm": 14.0,
            "breathing": "present", "respiratory_distress": False})
server = app.BoardServer(board, "0.0.0.0", 0, token="t0ken")
assert server.wait_started()
print(server.port, flush=True)
sys.stdin.readline()  # the parent's connections are open
fds = len(os.listdir("/proc/self/fd"))
files = [open(Path(sys.argv[1]) / f"f{i}", "w") for i in range(100)]  # the monitor's own
most = getattr(getattr(server, "limit", None), "most", None)
print(json.dumps({"fds": fds, "files": len(files), "limit": most}), flush=True)
sys.stdin.readline()
server.close()
"""


def _line(child: subprocess.Popen, timeout_s: float = 30.0) -> str:
    """The child's next line of output, waited for at most ``timeout_s``."""
    import select

    assert child.stdout is not None
    ready, _, _ = select.select([child.stdout], [], [], timeout_s)
    assert ready, f"the child said nothing within {timeout_s:g} s"
    return child.stdout.readline()


def test_idle_connections_never_use_up_the_monitors_descriptors(tmp_path: Path) -> None:
    """Issue 33, item 2: 1,100 idle connections to a board with a token exhausted the
    descriptors (``ulimit -n 1024``) and the monitor crashed with EMFILE. Here: 256, and
    300 idle connections."""
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path), "60"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    sockets: list[socket.socket] = []
    try:
        assert child.stdout is not None and child.stdin is not None
        port = int(_line(child))
        for _ in range(300):
            s = socket.create_connection(("127.0.0.1", port), timeout=5)
            sockets.append(s)
        time.sleep(1.0)  # the server accepts (and closes) what is past its bound
        child.stdin.write("\n")
        child.stdin.flush()
        state = json.loads(_line(child) or "{}")
        assert state.get("files") == 100  # the monitor can still open what it needs
        assert state["fds"] < 256 - 100 and state["limit"] == 64
        got = httpx.get(
            f"http://127.0.0.1:{port}/api/casualties",
            headers={"Authorization": "Bearer t0ken"},
            timeout=10,
        )
        assert got.status_code == 200 and got.json()["casualties"][0]["rr_60s_bpm"] == 14.0
        child.stdin.write("\n")
        child.stdin.flush()
        assert child.wait(timeout=30) == 0, child.stderr.read() if child.stderr else ""
    finally:
        for s in sockets:
            s.close()
        if child.poll() is None:
            child.kill()


def test_a_connection_that_says_nothing_is_closed() -> None:
    from rrmon.triage.board import app

    board = CasualtyBoard()
    server = BoardServer(board, "127.0.0.1", 0)
    try:
        assert server.wait_started()
        old, app.FIRST_REQUEST_S = app.FIRST_REQUEST_S, 0.3
        try:
            s = socket.create_connection(("127.0.0.1", server.port), timeout=5)
            s.settimeout(5.0)
            assert s.recv(10) == b""  # closed by the server, well before the 5 s
        finally:
            app.FIRST_REQUEST_S = old
            s.close()
    finally:
        server.close()


def test_the_card_says_what_the_report_says() -> None:
    """Issue 33, item 17: the card said breathing ``unknown`` and START "abnormal low"
    where the report said ``present``; it listed HYPOPNEA and APNEA for one hold."""
    board = CasualtyBoard()
    board.emit(_window(2, 30.0, 16.0, "present", False))
    board.emit(_window(2, 35.0, 9.0, "unknown", False))  # the latest judged window: present
    (card,) = board.snapshot()[1]["casualties"]
    assert card["breathing"] == verdict_of(["present", "unknown"], False) == "present"
    assert card["triage"] == triage_hint("present", 9.0)
    hold = {"id": 1, "type": "hypopnea", "start_s": 36.0, "end_s": None, "depth": 0.6}
    board.emit(_event(2, 40.0, hold, "person 2: HYPOPNEA: shallow breathing since t=36 s"))
    board.emit(_event(2, 42.0, hold | {"type": "apnea", "depth": 1.0},
                      "person 2: APNEA: no breathing since t=36 s (depth 100 %)"))  # fmt: skip
    (card,) = board.snapshot()[1]["casualties"]
    assert card["events"] == ["person 2: APNEA: no breathing since t=36 s (depth 100 %)"]
    assert card["breathing"] == "absent" and card["triage"] == triage_hint("absent", 9.0)
    board.emit(_event(2, 50.0, hold | {"type": "apnea", "end_s": 48.0},
                      "person 2: breathing resumed at t=48 s"))  # fmt: skip
    board.emit(_window(2, 55.0, 12.0, "present", True))
    (card,) = board.snapshot()[1]["casualties"]
    assert card["breathing"] == "present" and len(card["events"]) == 1


def test_a_verdict_the_update_carries_is_shown_as_it_is() -> None:
    board = CasualtyBoard()
    rec = _window(4, 30.0, 9.0, "unknown", True)
    board.emit(rec | {"breathing_verdict": "present", "triage": "abnormal low"})
    (card,) = board.snapshot()[1]["casualties"]
    assert (card["breathing"], card["triage"]) == ("present", "abnormal low")


def test_a_record_the_board_cannot_take_is_a_warning() -> None:
    board = CasualtyBoard()
    board.emit({"kind": "window", "person_id": 3})  # no t_s: a broken record
    board.image(1.0, object())  # type: ignore[arg-type]  # not an image
    assert len(board.warnings) == 2 and board.snapshot()[0] >= 0  # and it still answers


def test_the_board_shows_the_missions_casualty_ids(tmp_path: Path) -> None:
    from rrmon.sinks.outbox import MissionIds

    ids = MissionIds(tmp_path / "casualty_ids")
    ids(7)  # an earlier person of the mission
    board = CasualtyBoard(ids=ids)
    board.emit(_window(1, 30.0, 14.0, "present", False))
    assert [c["id"] for c in board.snapshot()[1]["casualties"]] == [2]


def test_the_card_shows_the_last_measured_heart_rate_with_its_time() -> None:
    board = CasualtyBoard()
    hr = {"hr_status": "unknown", "hr_10s_bpm": None, "hr_reason": "sqi", "hr_end_s": None}
    board.emit(_window(1, 30.0, 15.0, "present") | hr)
    (card,) = board.snapshot()[1]["casualties"]
    assert card["hr_10s_bpm"] is None and card["hr_reason"] == "sqi"
    assert card["hr_assessed_unix"] is None  # never measured: never shown
    before = time.time()
    measured = {"hr_status": "ok", "hr_10s_bpm": 71.6, "hr_reason": None, "hr_end_s": 32.0}
    board.emit(_window(1, 35.0, 15.0, "present") | measured)
    (card,) = board.snapshot()[1]["casualties"]
    assert card["hr_10s_bpm"] == 71.6 and card["hr_reason"] is None
    assert card["hr_assessed_unix"] == pytest.approx(before - 3.0, abs=1.0)  # 3 s old
    board.emit(_window(1, 40.0, 15.0, "present") | hr | {"hr_reason": "face_motion"})
    (card,) = board.snapshot()[1]["casualties"]
    assert card["hr_10s_bpm"] == 71.6 and card["hr_reason"] == "face_motion"
    board.emit(_window(2, 40.0, 15.0, "present"))  # heart rate off: nothing of it
    card2 = board.snapshot()[1]["casualties"][1]
    assert card2["hr_10s_bpm"] is None and card2["hr_reason"] is None
