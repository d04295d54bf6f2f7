"""Delivering casualty reports: the outbox, HTTP through drops, delays, refusals, downtime
and a kill mid-send, and the ROS 2 topic. Every server is on 127.0.0.1; every loop and
wait is bounded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from rrmon.errors import UsageError
from rrmon.sinks.casualty import CasualtyReporter
from rrmon.sinks.http import HttpDelivery, read_token
from rrmon.sinks.outbox import Outbox
from rrmon.triage.casualty import ReportLayout, finish_report, systems_report

TOKEN = "s3cret-token"


def _report(cid: int, rr: int) -> dict:
    return {
        "casualty_id": cid,
        "observation_start": 1.0,
        "observation_end": 61.0,
        "assessment_time": 61.0,
        "vitals": {"respiration_rate": rr},
    }


def _wait_for(check: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.05)


class Endpoint:
    """A report endpoint on 127.0.0.1 that misbehaves on cue.

    ``script`` gives the behaviour of successive requests (then ``ok``): ``drop`` closes
    the connection unanswered, ``delay`` stores the report but answers after the client
    gave up, ``refuse`` answers 503 with Retry-After, ``hold`` stores it and answers
    only when ``release`` is set, ``drip200`` stores it and answers a byte every 50 ms
    (its status line, then a header without end), ``drip503`` the same with a 503 and
    not stored, ``crawl200`` stores it and drips a byte every 200 ms. ``stored`` keeps
    each idempotency key once, as a server that honours the key would; ``received`` every
    try, ``arrivals`` the time (``now``) of each, ``bodies`` the report each carried.
    """

    def __init__(
        self,
        script: list[str] | None = None,
        port: int = 0,
        now: Callable[[], float] = time.time,
        poison: frozenset[int] = frozenset(),
    ) -> None:
        self.script = list(script or [])
        self.poison = poison  # casualty ids answered 500, every time
        self.body_sent = 0  # bytes of the "huge" answer written before the client left
        self.received: list[str] = []
        self.arrivals: list[float] = []
        self.bodies: list[dict] = []
        self.stored: dict[str, dict] = {}
        self.release = threading.Event()
        self.holding = threading.Event()
        self.lock = threading.Lock()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def do_POST(self) -> None:  # noqa: N802 (http.server's name)
                body = self.rfile.read(int(self.headers["Content-Length"]))
                if self.headers.get("Authorization") != f"Bearer {TOKEN}":
                    self.send_response(401)
                    self.end_headers()
                    return
                key = self.headers["Idempotency-Key"]
                with outer.lock:
                    outer.received.append(key)
                    outer.arrivals.append(now())
                    outer.bodies.append(json.loads(body))
                    act = outer.script.pop(0) if outer.script else "ok"
                if json.loads(body).get("casualty_id") in outer.poison:
                    act = "poisoned"
                if act == "poisoned":
                    self.send_response(500)
                    self.end_headers()
                    return
                if act == "redirect":
                    self.send_response(302)
                    self.send_header("Location", "http://127.0.0.1:9/elsewhere")
                    self.end_headers()
                    return
                if act == "drop":
                    self.close_connection = True
                    self.connection.close()
                    return
                if act == "refuse":
                    self.send_response(503)
                    self.send_header("Retry-After", "0.2")
                    self.end_headers()
                    return
                if act == "drip503":
                    self._drip(503, 0.05)
                    return
                with outer.lock:
                    outer.stored.setdefault(key, json.loads(body))
                if act in ("drip200", "crawl200"):
                    self._drip(200, 0.05 if act == "drip200" else 0.2)
                    return
                if act == "delay":
                    time.sleep(1.0)  # the client's time-out is 0.3 s
                if act == "hold":
                    outer.holding.set()
                    outer.release.wait(30)
                if act == "huge":  # a 50 MB answer, its first megabyte at once, then slowly
                    self.send_response(200)
                    self.send_header("Content-Length", str(50_000_000))
                    self.end_headers()
                    try:
                        for i in range(50):
                            self.wfile.write(b"x" * 1_000_000)
                            self.wfile.flush()
                            outer.body_sent += 1_000_000
                            if i:
                                outer.release.wait(0.2)
                    except OSError:  # the client went away without reading it: as it should
                        pass
                    return
                self.send_response(200)
                self.end_headers()

            def _drip(self, status: int, every_s: float) -> None:
                """A byte every ``every_s``: each read returns in time, the answer never
                ends (a slow-drip server); until the client goes or ``release``."""
                answer = f"HTTP/1.1 {status} Slow\r\nX-Drip: ".encode() + b"x" * 100_000
                self.close_connection = True
                try:
                    for i in range(len(answer)):
                        self.wfile.write(answer[i : i + 1])
                        if outer.release.wait(every_s):
                            return
                except OSError:  # the client gave up on it
                    pass

        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/reports"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.release.set()
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def endpoints() -> Iterator[list[Endpoint]]:
    started: list[Endpoint] = []
    yield started
    for e in started:
        e.stop()


def _delivery(url: str, folder: Path, **kw: object) -> HttpDelivery:
    kw = {"timeout_s": 0.3, "backoff_s": (0.05, 0.4), "flush_s": 20.0} | kw
    return HttpDelivery(url, TOKEN, Outbox(folder), **kw)  # type: ignore[arg-type]


def test_outbox_keeps_order_and_forgets_only_what_was_acknowledged(tmp_path: Path) -> None:
    box = Outbox(tmp_path)
    keys = [box.put(_report(1, rr)) for rr in (10, 11, 12)]
    assert [p.stem for p in box.pending()] == keys == sorted(keys)
    box.done(box.pending()[0])
    # rrmon stopped after recording the second as sent but before removing its file
    with open(tmp_path / Outbox.LEDGER, "a") as fh:
        fh.write(keys[1] + "\n")
    again = Outbox(tmp_path)
    assert [p.stem for p in again.pending()] == [keys[2]]
    assert json.loads(again.pending()[0].read_text())["vitals"]["respiration_rate"] == 12
    later = again.put(_report(1, 13))
    assert later > keys[2]  # sequence numbers go on across restarts


def test_every_report_arrives_once_through_drops_delays_and_refusals(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    ep = Endpoint(["drop", "refuse", "delay", "ok", "drop", "refuse", "refuse"])
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox")
    for rr in range(10, 16):
        http.send(_report(2, rr))
    http.close()
    assert http.outbox.pending() == [] and http.sent == 6 and http.rejected == []
    rates = [r["vitals"]["respiration_rate"] for r in ep.stored.values()]
    assert rates == list(range(10, 16))  # each once, in order
    assert len(ep.received) > 6  # retried: the dropped, refused and timed-out tries
    assert len(set(ep.received)) == 6


def test_a_wrong_token_is_retried_not_dropped_and_bad_reports_are_set_aside(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    ep = Endpoint()
    endpoints.append(ep)
    wrong = HttpDelivery(ep.url, "nope", Outbox(tmp_path / "o"), timeout_s=0.3, flush_s=0.5)
    wrong.send(_report(1, 12))
    wrong.close()
    assert len(wrong.outbox.pending()) == 1 and wrong.last_error == "HTTP 401"
    assert ep.stored == {}
    fixed = _delivery(ep.url, tmp_path / "o")  # the next session, with the right token
    fixed.close()
    assert fixed.outbox.pending() == [] and len(ep.stored) == 1


CHILD = """
import sys, time
from pathlib import Path
from rrmon.sinks.http import HttpDelivery
from rrmon.sinks.outbox import Outbox
url, folder, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
http = HttpDelivery(url, "{token}", Outbox(folder), timeout_s=0.5, backoff_s=(0.05, 0.5),
                    flush_s=60.0)
for rr in range(10, 10 + n):
    http.send({{"casualty_id": 4, "observation_start": 1.0, "observation_end": 61.0,
               "assessment_time": 61.0, "vitals": {{"respiration_rate": rr}}}})
http.close()
print("sent", http.sent, "pending", len(http.outbox.pending()), flush=True)
"""


@pytest.mark.slow
def test_killed_mid_send_and_restarted_while_the_endpoint_was_down_loses_nothing(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    folder = tmp_path / "outbox"
    ep = Endpoint(["ok", "ok", "hold"])  # the third report is taken, its answer withheld
    endpoints.append(ep)
    code = CHILD.format(token=TOKEN)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    first = subprocess.Popen(
        [sys.executable, "-c", code, ep.url, str(folder), "5"], env=env, stdout=subprocess.PIPE
    )
    try:
        assert ep.holding.wait(60), "the third report never reached the endpoint"
        first.send_signal(signal.SIGKILL)  # rrmon dies mid-send
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
    assert len(ep.stored) == 3
    held = ep.received[-1]
    assert held in {p.stem for p in Outbox(folder).pending()}  # never acknowledged: kept
    port = ep.port
    ep.stop()  # the endpoint goes down; rrmon restarts while it is down
    second = subprocess.Popen(
        [sys.executable, "-c", code, f"http://127.0.0.1:{port}/reports", str(folder), "0"],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(2.0)  # refused connections, retried with back-off
        back = Endpoint(port=port)
        back.stored = dict(ep.stored)  # the same endpoint, its stored reports kept
        endpoints.append(back)
        out, _ = second.communicate(timeout=120)
    finally:
        if second.poll() is None:
            second.kill()
    assert "pending 0" in out
    rates = [r["vitals"]["respiration_rate"] for r in back.stored.values()]
    assert rates == [10, 11, 12, 13, 14]  # nothing lost, nothing stored twice
    # only the report whose answer was lost in the kill was sent again, with its key
    assert held in back.received
    assert not set(back.received) & (set(ep.received) - {held})
    assert len(back.received) == len(set(back.received))


class FakeClock:
    """Time that moves only when the test says (``run_until``), for the sender's waits.

    ``wait`` blocks until the fake time reaches its deadline or the event is set;
    ``run_until`` jumps from one sleeper's deadline to the next, each time waiting (real
    time, bounded) until the woken sender has done its work and sleeps again. ``waits``
    keeps every wait's event and length.
    """

    def __init__(self) -> None:
        self.now = 0.0
        self.waits: list[tuple[threading.Event, float]] = []
        self._cv = threading.Condition()
        self._deadlines: dict[int, float] = {}

    def monotonic(self) -> float:
        return self.now

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        with self._cv:
            me = threading.get_ident()
            self.waits.append((event, timeout_s))
            self._deadlines[me] = deadline = self.now + timeout_s
            self._cv.notify_all()
            try:
                while self.now < deadline and not event.is_set():
                    self._cv.wait(0.01)
            finally:
                del self._deadlines[me]
            return event.is_set()

    def run_until(self, t: float, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        with self._cv:
            while True:
                while not self._deadlines or min(self._deadlines.values()) <= self.now:
                    if time.monotonic() > end:
                        raise AssertionError(f"the sender never slept again at {self.now:g} s")
                    self._cv.wait(0.01)
                wake = min(self._deadlines.values())
                if wake > t:
                    self.now = t
                    return
                self.now = wake
                self._cv.notify_all()


def test_a_five_minute_outage_with_a_restart_on_a_fake_clock_loses_nothing(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    """The issue's target on fake time: the endpoint down for 300 s, rrmon restarted in
    the middle of it, the real back-off (0.5 s doubling to 30 s), a real local server."""
    from rrmon.sinks.http import BACKOFF_S

    clock = FakeClock()
    folder = tmp_path / "outbox"
    ep = Endpoint(now=lambda: clock.now)
    endpoints.append(ep)
    first = HttpDelivery(ep.url, TOKEN, Outbox(folder), flush_s=0.0, clock=clock)
    for rr in (10, 11):
        first.send(_report(5, rr))
    clock.run_until(5.0)
    assert first.sent == 2
    ep.stop()  # down from t = 5 s to t = 305 s
    for rr in (12, 13, 14):
        first.send(_report(5, rr))
    clock.run_until(155.0)
    first.close()  # rrmon stops half-way through the outage …
    assert len(Outbox(folder).pending()) == 3 and first.sent == 2
    second = HttpDelivery(ep.url, TOKEN, Outbox(folder), flush_s=0.0, clock=clock)  # … and restarts
    clock.run_until(200.0)
    for rr in (15, 16):
        second.send(_report(5, rr))
    clock.run_until(305.0)
    back = Endpoint(port=ep.port, now=lambda: clock.now)
    back.stored = dict(ep.stored)  # the same endpoint, its stored reports kept
    endpoints.append(back)
    clock.run_until(305.0 + BACKOFF_S[1] + 1.0)
    second.close()

    rates = [r["vitals"]["respiration_rate"] for r in back.stored.values()]
    assert rates == list(range(10, 17))  # nothing lost, nothing stored twice, in order
    assert second.outbox.pending() == [] and second.sent == 5
    assert len(back.received) == 5 == len(set(back.received))  # each sent once
    assert not set(back.received) & set(ep.received)
    # delivery resumed within one back-off cap of the endpoint's return, all at once
    assert 305.0 < min(back.arrivals) == max(back.arrivals) <= 305.0 + BACKOFF_S[1]
    # the back-off (the waits on a sender's stop event) reached its cap and stayed under it
    pauses = [t for e, t in clock.waits if e in (first._stop, second._stop)]
    assert 0.8 * BACKOFF_S[1] <= max(pauses) <= BACKOFF_S[1]
    assert len(pauses) < 2 * (300.0 / (0.8 * BACKOFF_S[1]) + 7)  # no hammering


def test_reporter_sends_first_assessment_and_changes_only() -> None:
    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(report)

        def close(self) -> None:
            pass

    rep = CasualtyReporter([Keep()], layout=ReportLayout("scorer", system="1"))

    def window(pid: int | None, t: float, rr: float | None, distress: bool | None) -> dict:
        rec = {"kind": "window", "t_s": t, "rr_60s_bpm": rr, "respiratory_distress": distress}
        rec["rr_60s"] = {"t_s": t, "observed_from_s": max(0.0, t - 60)}
        return rec | ({} if pid is None else {"person_id": pid})

    rep.emit(window(1, 20.0, None, None))  # not assessed yet: nothing
    rep.emit(window(1, 30.0, 15.2, False))  # first assessment
    rep.emit(window(1, 35.0, 14.8, False))  # still 15
    rep.emit(window(2, 35.0, 31.0, True))  # another casualty
    rep.emit(window(1, 40.0, 16.4, False))  # 16: a change
    rep.emit({"kind": "event", "event": "apnea", "t_s": 41.0})
    rep.emit(window(None, 45.0, 12.0, False))  # the single subject
    assert [(r["casualty_id"], r["vitals"]["respiration_rate"]) for r in got] == [
        (1, 15),
        (2, 31),
        (1, 16),
        (0, 12),
    ]
    assert got[0]["assessment_time"] == 30.0 and got[1]["injuries"] == {
        "respiratory_distress": True
    }
    assert all(r["drone_id"] == 1 for r in got) and rep.reports == 4


def test_reporter_hands_on_systems_drafts_timed_by_the_assessment() -> None:
    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(report)

        def close(self) -> None:
            pass

    t0 = [1.7e9]  # a wall-clock source: the assessment is t0 + the minute's end
    layout = ReportLayout(team="ARA", system="uav-2")
    rep = CasualtyReporter([Keep()], layout=layout, source_t0=lambda: t0[0])
    rec = {"kind": "window", "t_s": 30.0, "person_id": 2, "rr_60s_bpm": 15.2}
    rec |= {"respiratory_distress": False, "rr_60s": {"t_s": 30.0}}
    rep.emit(rec | {"time": "2026-12-18T18:00:00.000+00:00"})
    rep.emit(rec | {"t_s": 35.0, "rr_60s": {"t_s": 35.0}})  # the same values: no report
    t0[0] = 0.0  # a video file: the assessment is when the update was made (its "time")
    rep.emit(rec | {"time": "2026-12-18T18:00:00.000+00:00", "respiratory_distress": True})
    assert [r["rr"]["assessed_at"] for r in got] == [1.7e9 + 30.0, 1797616800.0]
    assert finish_report(got[0], now=1.7e9 + 42.0) == {
        "casualty_id": 2,
        "team": "ARA",
        "system": "uav-2",
        "rr": {"value": 15, "time_ago": 12.0},
        "respiratory_distress": 0,
    }
    assert got[1]["respiratory_distress"] == 1 and rep.reports == 2


def test_each_http_try_sends_the_age_as_of_that_try(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    ep = Endpoint(["refuse", "refuse"])  # Retry-After 0.2 s: three tries, ≥ 0.16 s apart
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox")
    assessed = time.time() - 100.0
    draft = systems_report(1, rr_bpm=14.0, distress=None, location=None, assessed_at=assessed)
    assert draft is not None
    http.send(draft)
    http.close()
    assert http.sent == 1 and http.outbox.pending() == []
    ages = [b["rr"]["time_ago"] for b in ep.bodies]
    assert len(ages) == 3 and 100.0 <= ages[0] < ages[1] < ages[2]
    assert all(b == {"casualty_id": 1, "rr": {"value": 14, "time_ago": a}}
               for b, a in zip(ep.bodies, ages, strict=True))  # fmt: skip
    assert len(set(ep.received)) == 1  # one report: one key on every try


def test_token_file(tmp_path: Path) -> None:
    (tmp_path / "t").write_text(f"  {TOKEN}\n")
    assert read_token(tmp_path / "t") == TOKEN
    (tmp_path / "e").write_text("\n")
    with pytest.raises(UsageError, match="--report-token-file"):
        read_token(tmp_path / "e")
    with pytest.raises(UsageError, match="--report-token-file"):
        read_token(tmp_path / "missing")
    with pytest.raises(UsageError, match="--report-url"):
        HttpDelivery("ftp://x", TOKEN, Outbox(tmp_path / "o"))


def test_reports_on_the_ros2_topic_over_dds(tmp_path: Path, monkeypatch) -> None:
    from dds_peer import loopback_env
    from test_dds import _reader

    from rrmon.sinks.casualty import TopicDelivery
    from rrmon.sinks.ros2 import open_publisher
    from rrmon.sources.ros2_types import String_

    for key, value in loopback_env(tmp_path).items():
        monkeypatch.setenv(key, value)
    reader = _reader("/rrmon/casualty_reports", String_)
    pub = open_publisher("/rrmon", "dds")
    topic = TopicDelivery(pub)
    topic.send(_report(3, 18))  # the first report makes the writer
    _wait_for(lambda: pub._reports.get_publication_matched_status().current_count == 1, 10, "match")
    topic.send(_report(3, 19))
    pub.close()
    got = [json.loads(s.data) for s in reader.take(N=10)]  # type: ignore[attr-defined]
    assert got[-1] == _report(3, 19)


@pytest.mark.slow
def test_monitor_writes_posts_and_keeps_the_same_reports(
    tmp_path: Path, endpoints: list[Endpoint], every_rate_ok: str
) -> None:
    from rrmon.triage.casualty import report_errors

    video = tmp_path / "three.mp4"
    sim = [sys.executable, "-m", "rrmon", "simulate", str(video), "--people", "3"]
    sim += ["--resolution", "640x360", "--fps", "10", "--duration", "45"]
    subprocess.run(sim, check=True, capture_output=True, timeout=600)
    ep = Endpoint(["refuse", "drop"])
    endpoints.append(ep)
    (tmp_path / "token").write_text(TOKEN + "\n")
    lines = tmp_path / "reports.jsonl"
    cmd = [sys.executable, "-m", "rrmon", "monitor", str(video), "--people", "all", "-q"]
    cmd += ["--casualty-reports", str(lines), "--location", "48.1,11.5", "--system", "1"]
    cmd += ["--report-url", ep.url, "--report-token-file", str(tmp_path / "token")]
    cmd += ["--report-outbox", str(tmp_path / "outbox"), "--json", str(tmp_path / "r.json")]
    cmd += ["--config", every_rate_ok]
    proc = subprocess.run([*cmd, "--new-mission"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    written = [json.loads(line) for line in lines.read_text().splitlines()]
    assert {r["casualty_id"] for r in written} == {1, 2, 3}  # a new mission counts from 1
    assert all(report_errors(r) == [] and r["system"] == "1" for r in written)
    posted = list(ep.stored.values())

    def ages(r: dict) -> tuple[float, float]:
        return r["rr"]["time_ago"], r["location"]["time_ago"]

    def aged(r: dict) -> dict:
        return r | {"rr": r["rr"] | {"time_ago": 0}, "location": r["location"] | {"time_ago": 0}}

    assert [aged(r) for r in posted] == [aged(r) for r in written]  # the same, in order, once
    for p, w in zip(posted, written, strict=True):  # sent after it was written: older
        assert all(a >= b >= 0 for a, b in zip(ages(p), ages(w), strict=True))
    report = json.loads((tmp_path / "r.json").read_text())
    summary = report["casualty_reports"]
    assert summary["reports"] == len(written) and summary["http"]["pending"] == 0
    assert sorted(report["casualty_ids"]["ids"].values()) == [1, 2, 3]


@pytest.mark.slow
def test_the_next_session_of_a_mission_numbers_its_casualties_on(tmp_path: Path) -> None:
    """Issue 33, item 15: two monitor sessions with ``--people all`` both numbered their
    casualties from 1, for different people; the mission's counter goes on, and
    ``--new-mission`` starts it again."""
    video = tmp_path / "two.mp4"
    sim = [sys.executable, "-m", "rrmon", "simulate", str(video), "--people", "2"]
    sim += ["--resolution", "640x360", "--fps", "10", "--duration", "45"]
    subprocess.run(sim, check=True, capture_output=True, timeout=600)
    env = os.environ | {"XDG_STATE_HOME": str(tmp_path / "state")}

    def session(name: str, *extra: str) -> set[int]:
        lines = tmp_path / f"{name}.jsonl"
        cmd = [sys.executable, "-m", "rrmon", "monitor", str(video), "--people", "all", "-q"]
        cmd += ["--casualty-reports", str(lines), "--location", "48.1,11.5", *extra]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
        assert proc.returncode == 0, proc.stderr
        return {json.loads(line)["casualty_id"] for line in lines.read_text().splitlines()}

    assert session("first") == {1, 2}
    assert session("second") == {3, 4}
    assert session("third", "--new-mission") == {1, 2}
    assert (tmp_path / "state" / "rrmon" / "casualty_ids").read_text().strip() == "2"


def test_reporter_reports_a_move_but_not_a_jitter() -> None:
    from rrmon.triage.casualty import Location

    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(report)

        def close(self) -> None:
            pass

    where = iter([48.1, 48.100002, 48.10004])  # 0.22 m, then 4.4 m north
    rep = CasualtyReporter([Keep()], locate=lambda cid, t: Location(next(where), 11.5))
    for t in (30.0, 35.0, 40.0):
        rec = {"kind": "window", "t_s": t, "person_id": 1, "rr_60s_bpm": 14.0}
        rep.emit(rec | {"respiratory_distress": False, "rr_60s": {"t_s": t}})
    assert [r["location"]["latitude"] for r in got] == [48.1, 48.10004]


def _full_disk(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every atomic write of the outbox fails as on a full file system (ENOSPC)."""
    import errno

    from rrmon.sinks import outbox

    def full(path: object, text: str) -> Path:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outbox, "atomic_write_text", full)


def test_a_full_disk_is_a_warning_and_the_reports_still_go(
    tmp_path: Path, endpoints: list[Endpoint], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 33, item 1: a full disk under the outbox ended the session (OSError, exit 4)."""
    ep = Endpoint(["refuse"])
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox")
    _full_disk(monkeypatch)
    rep = CasualtyReporter([http], layout=ReportLayout("scorer"))
    for t, rr in ((30.0, 12.0), (35.0, 14.0)):
        rec = {"kind": "window", "t_s": t, "person_id": 1, "rr_60s_bpm": rr}
        rep.emit(rec | {"respiratory_distress": False, "rr_60s": {"t_s": t}})  # never raises
    assert http.outbox.unsaved == 2 and http.outbox.pending() == []
    http.close()
    rates = [r["vitals"]["respiration_rate"] for r in ep.stored.values()]
    assert rates == [12, 14] and http.sent == 2 and http.lost == 0  # sent from memory
    assert any("No space left on device" in w for w in rep.warnings)
    assert http.describe()["warnings"] and http.outbox.error is not None


def test_what_a_full_disk_keeps_from_the_outbox_is_said_lost_at_the_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    http = HttpDelivery(
        "http://127.0.0.1:9/reports", TOKEN, Outbox(tmp_path / "o"), timeout_s=0.2, flush_s=0.3
    )  # port 9: nothing listens, every try is refused
    _full_disk(monkeypatch)
    http.send(_report(1, 12))
    http.close()
    assert http.lost == 1 and any("are lost" in w for w in http.warnings)


def test_a_ledger_the_disk_will_not_take_does_not_stop_the_sender(
    tmp_path: Path, endpoints: list[Endpoint], monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins
    import errno

    ep = Endpoint()
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox")
    real_open = builtins.open

    def no_ledger(file: object, *args: object, **kw: object) -> object:
        if str(file).endswith(Outbox.LEDGER):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_open(file, *args, **kw)  # type: ignore[call-overload]

    monkeypatch.setattr(builtins, "open", no_ledger)
    for rr in (10, 11, 12):
        http.send(_report(3, rr))
    http.close()
    assert http.sent == 3 and len(ep.received) == 3  # each once: not re-sent in the session
    assert http.outbox.waiting() == [] and http.outbox.error is not None


def test_a_read_only_outbox_is_a_usage_error(tmp_path: Path, monkeypatch) -> None:
    """Issue 33, item 8: an existing outbox on a read-only file system gave exit 4."""
    import errno
    import tempfile

    from rrmon.sinks import outbox

    folder = tmp_path / "outbox"
    box = Outbox(folder)
    for rr in (10, 11):
        box.done(box.pending()[0]) if box.pending() else box.put(_report(1, rr))
    box.put(_report(1, 12))

    def read_only(*args: object, **kw: object) -> object:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(outbox, "atomic_write_text", read_only)
    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    with pytest.raises(UsageError, match="Read-only file system"):
        Outbox(folder)


def test_one_poisoned_report_never_holds_back_another_casualty(
    tmp_path: Path, endpoints: list[Endpoint]
) -> None:
    """Issue 33, item 5: a 500 for casualty 1's report kept casualty 2's from ever going."""
    ep = Endpoint(poison=frozenset({1}))
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox", backoff_s=(0.2, 5.0), flush_s=0.0)
    try:
        http.send(_report(1, 12))  # refused for ever
        http.send(_report(1, 13))  # the same casualty's next: waits for its first
        http.send(_report(2, 20))
        http.send(_report(3, 30))
        _wait_for(lambda: len(ep.stored) == 2, 10.0, "the other casualties' reports")
        time.sleep(0.5)
    finally:
        http.close()
    assert sorted(r["casualty_id"] for r in ep.stored.values()) == [2, 3]
    poisoned = [b for b in ep.bodies if b["casualty_id"] == 1]
    assert {b["vitals"]["respiration_rate"] for b in poisoned} == {12}  # in order: 13 waits
    assert 2 <= len(poisoned) <= 6  # retried on its own back-off, not hammered
    assert len(http.outbox.waiting()) == 2 and http.last_error == "HTTP 500"


def test_a_redirect_is_permanent_and_said_when_it_happens(
    tmp_path: Path, endpoints: list[Endpoint], caplog: pytest.LogCaptureFixture
) -> None:
    """Issue 33, item 7: a 302 was retried for ever, its cause shown only at the end."""
    ep = Endpoint(["redirect"])
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox", flush_s=0.0)
    try:
        with caplog.at_level("WARNING", logger="rrmon.sinks.http"):
            http.send(_report(1, 12))
            _wait_for(lambda: http.rejected != [], 10.0, "the redirected report set aside")
            assert "redirect to http://127.0.0.1:9/elsewhere" in caplog.text  # said at once
        time.sleep(0.3)
    finally:
        http.close()
    assert len(ep.received) == 1  # tried once, never again
    assert Path(http.rejected[0]).parent.name == "rejected" and http.outbox.waiting() == []
    assert any("does not follow redirects" in w for w in http.warnings)


@pytest.mark.parametrize(
    "url", ["http://", "http://[::1", "https://exa mple.org/r", "http:/x", "ftp://x/r"]
)
def test_a_report_url_that_cannot_work_is_refused_at_start(tmp_path: Path, url: str) -> None:
    """Issue 33, item 9: these were accepted and the sender died mid-session."""
    from rrmon.sinks.http import check_report_url

    with pytest.raises(UsageError, match="--report-url"):
        check_report_url(url)
    with pytest.raises(UsageError, match="--report-url"):
        HttpDelivery(url, TOKEN, Outbox(tmp_path / "o"))


def test_a_token_that_cannot_go_in_a_header_is_refused_at_start(tmp_path: Path) -> None:
    (tmp_path / "t").write_text("s3crét\n", encoding="utf-8")
    with pytest.raises(UsageError, match="printable ASCII"):
        read_token(tmp_path / "t")
    with pytest.raises(UsageError, match="printable ASCII"):
        HttpDelivery("http://127.0.0.1:9/r", "tök", Outbox(tmp_path / "o"))


def test_a_huge_answer_is_not_read(tmp_path: Path, endpoints: list[Endpoint]) -> None:
    """Issue 33, item 14: a 200 with a 50 MB body was read whole (+105 MB per reply)."""
    ep = Endpoint(["huge"])
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox", timeout_s=2.0, flush_s=0.0)
    try:
        http.send(_report(1, 12))
        _wait_for(lambda: http.sent == 1, 5.0, "the report acknowledged by its status")
    finally:
        http.close()
        ep.release.set()
    assert ep.body_sent < 10_000_000 and len(ep.received) == 1


def test_casualty_ids_are_unique_across_the_sessions_of_a_mission(tmp_path: Path) -> None:
    """Issue 33, item 15: two sessions both numbered their casualties from 1."""
    from rrmon.sinks.outbox import MissionIds

    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(report)

        def close(self) -> None:
            pass

    counter = tmp_path / "state" / "casualty_ids"
    for _session in range(2):
        rep = CasualtyReporter([Keep()], layout=ReportLayout("scorer"), ids=MissionIds(counter))
        for pid, rr in ((1, 12.0), (2, 20.0), (1, 14.0)):
            rec = {"kind": "window", "t_s": 30.0, "person_id": pid, "rr_60s_bpm": rr}
            rep.emit(rec | {"respiratory_distress": False, "rr_60s": {"t_s": 30.0}})
    assert [r["casualty_id"] for r in got] == [1, 2, 1, 3, 4, 3]
    assert counter.read_text().strip() == "4"


def test_a_report_off_its_schema_is_a_warning_not_a_crash() -> None:
    from rrmon.triage.casualty import Location

    got: list[dict] = []

    class Keep:
        def send(self, report: dict) -> None:
            got.append(report)

        def close(self) -> None:
            pass

    class Broken:
        def send(self, report: dict) -> None:
            raise OSError(28, "No space left on device")

        def close(self) -> None:
            pass

    rep = CasualtyReporter([Broken(), Keep()], locate=lambda cid, t: Location(95.0, 11.5))
    rec = {"kind": "window", "t_s": 30.0, "person_id": 1, "rr_60s_bpm": 14.0}
    rep.emit(rec | {"respiratory_distress": False, "rr_60s": {"t_s": 30.0}})  # latitude 95
    assert got == [] and any("off its schema" in w for w in rep.warnings)
    rep.locate = lambda cid, t: Location(48.1, 11.5)
    rep.emit(rec | {"respiratory_distress": False, "rr_60s": {"t_s": 35.0}})
    assert len(got) == 1 and any("No space left" in w for w in rep.warnings)


def test_a_stray_file_in_the_outbox_is_left_alone(tmp_path: Path) -> None:
    (tmp_path / "1abc.json").write_text("{}")  # once a ValueError, exit 4
    box = Outbox(tmp_path)
    key = box.put(_report(1, 12))
    assert [p.stem for p in box.pending()] == [key] and (tmp_path / "1abc.json").exists()


def test_analyze_reports_take_the_missions_ids(tmp_path: Path) -> None:
    from rrmon.sinks.outbox import MissionIds
    from rrmon.triage.casualty import reports_from

    ids = MissionIds(tmp_path / "casualty_ids")
    ids(9)
    people = [{"id": 1, "rr_60s_bpm": 14.0, "respiratory_distress": False, "rr_60s": None}]
    (r,) = reports_from({"people": people}, ids=ids)
    assert r["casualty_id"] == 2


def test_a_new_mission_counts_from_one_again(tmp_path: Path) -> None:
    from rrmon.sinks.outbox import MissionIds

    counter = tmp_path / "casualty_ids"
    first = MissionIds(counter)
    assert [first(5), first(6), first(5)] == [1, 2, 1]
    second = MissionIds(counter)
    second.reset()
    assert second(6) == 1 and second.assigned == {6: 1} and second.error is None


def test_new_mission_without_a_report_or_board_is_a_usage_error(tmp_path: Path) -> None:
    video = tmp_path / "none.mp4"
    cmd = [sys.executable, "-m", "rrmon", "monitor", str(video), "--new-mission"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--new-mission applies to" in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    ("mode", "warned"), [(0o644, True), (0o640, True), (0o600, False)], ids=["644", "640", "600"]
)
def test_a_token_file_others_can_read_is_warned_of(tmp_path: Path, mode: int, warned: bool):
    """Issue 33, low items: a world-readable token file was taken silently. It is still
    taken (the token works; a field user is not stopped), with a warning as ssh gives."""
    from rrmon.sinks.http import token_file_notice

    token = tmp_path / "my token"
    token.write_text(TOKEN + "\n")
    token.chmod(mode)
    notice = token_file_notice(token, "--board-token-file")
    assert (notice is not None) == warned and read_token(token) == TOKEN
    if warned:
        assert notice == (
            f"--board-token-file {token}: other users can read this token "
            f"(mode {mode:04o}); chmod 600 '{token}'"
        )
    assert token_file_notice(tmp_path / "missing") is None  # read_token says what is wrong
    assert token_file_notice(Path("/dev/null")) is None  # not a file that keeps a secret


def test_monitor_warns_of_token_files_others_can_read(
    tmp_path: Path, endpoints: list[Endpoint], monkeypatch, capsys
) -> None:
    """Both token files, 0644: one line each on stderr and in the report's warnings."""
    from test_faults_input import run_main
    from test_live_data import ROI, breathing_frames, write_mp4

    video = write_mp4(tmp_path / "v.mp4", breathing_frames(20.0))
    ep = Endpoint()
    endpoints.append(ep)
    token = tmp_path / "token"
    token.write_text(TOKEN + "\n")
    token.chmod(0o644)
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    args = ["monitor", str(video), "--roi", ROI, "-q", "--json", str(tmp_path / "r.json")]
    args += ["--report-url", ep.url, "--report-token-file", str(token)]
    args += ["--report-outbox", str(tmp_path / "outbox"), "--location", "48.1,11.5"]
    args += ["--board", "0", "--board-token-file", str(token)]
    code, _out, err = run_main(monkeypatch, capsys, *args)
    assert code == 0, err
    for option in ("--report-token-file", "--board-token-file"):
        line = f"{option} {token}: other users can read this token (mode 0644)"
        assert [x for x in err.splitlines() if line in x] == [f"warning: {line}; chmod 600 {token}"]
        warnings = json.loads((tmp_path / "r.json").read_text())["warnings"]
        assert f"{line}; chmod 600 {token}" in warnings


def test_reports_left_for_another_url_are_found(tmp_path: Path) -> None:
    """Issue 33, low items: fixing a --report-url typo left the old URL's reports in its
    own outbox folder, unsent, without a word."""
    from rrmon.sinks.outbox import stranded_outboxes

    root = tmp_path / "outbox"
    typo = _delivery("http://127.0.0.1:9/typo", root / "a", flush_s=0.0)
    typo.close()
    for rr in (12, 13, 14):
        typo.outbox.put(_report(1, rr))
    typo.outbox.done(typo.outbox.waiting()[0])  # sent: no longer counted
    older = Outbox(root / "b")  # an outbox from before the URL was recorded
    older.put(_report(2, 15))
    Outbox(root / "c")  # empty: nothing to say
    (root / "c" / "1abc.json").write_text("{}")  # not a report of the outbox's
    here = Outbox(root / "d")
    here.put(_report(3, 16))
    assert stranded_outboxes(here.folder, root) == [
        (root / "a", 2, "http://127.0.0.1:9/typo"),
        (root / "b", 1, None),
    ]
    assert stranded_outboxes(root / "a", root)[0][0] == root / "b"
    assert stranded_outboxes(here.folder, tmp_path / "none") == []


def test_monitor_says_where_another_urls_reports_wait(
    tmp_path: Path, endpoints: list[Endpoint], monkeypatch, capsys
) -> None:
    from test_faults_input import run_main
    from test_live_data import ROI, breathing_frames, write_mp4

    from rrmon.sinks.outbox import default_outbox

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    typo = _delivery("http://127.0.0.1:9/typo", default_outbox("http://127.0.0.1:9/typo"))
    typo.close()
    for rr in (12, 13):
        typo.outbox.put(_report(1, rr))
    video = write_mp4(tmp_path / "v.mp4", breathing_frames(20.0))
    ep = Endpoint()
    endpoints.append(ep)
    (tmp_path / "token").write_text(TOKEN)
    (tmp_path / "token").chmod(0o600)
    args = ["monitor", str(video), "--roi", ROI, "-q", "--location", "48.1,11.5"]
    args += ["--report-url", ep.url, "--report-token-file", str(tmp_path / "token")]
    code, out, err = run_main(monkeypatch, capsys, *args)
    assert code == 0, err
    folder = typo.outbox.folder
    said = [line for line in out.splitlines() if "wait unsent" in line]
    assert said == [
        f"casualty reports: 2 for http://127.0.0.1:9/typo wait unsent in {folder}: add "
        f"--report-outbox {folder} to send them to this --report-url, or remove that folder"
    ]
    assert ep.received == []  # they are not sent to the new URL unasked


@pytest.mark.parametrize(
    ("script", "tries", "stored"),
    [
        (["drip200"], 1, 1),  # its status line said 200 in time: acknowledged, sent once
        (["drip503"], 2, 1),  # it said 503: tried again, as any 503
        (["crawl200"], 2, 1),  # too slow to say even that: tried again, the same key
    ],
    ids=["200-in-time", "503", "too-slow"],
)
def test_a_dripped_answer_does_not_hold_the_sender(
    tmp_path: Path, endpoints: list[Endpoint], script: list[str], tries: int, stored: int
) -> None:
    """Issue 33, low items: an endpoint that dripped its answer a byte a second held the
    sender for over 70 s (no read ever timed out), and the report was sent again by the
    next session though its answer had begun "HTTP/1.1 200". The whole exchange has a
    deadline (here 1 s); a 2xx status line that arrived within it acknowledges the report."""
    ep = Endpoint(script)
    endpoints.append(ep)
    http = _delivery(ep.url, tmp_path / "outbox", deadline_s=1.0, flush_s=0.0)
    start = time.monotonic()
    try:
        http.send(_report(1, 12))
        _wait_for(lambda: http.sent == 1, 5.0, "the report acknowledged")
    finally:
        http.close()
    assert time.monotonic() - start < 4.0  # a deadline and a back-off, not the drip's end
    assert len(ep.received) == tries and len(ep.stored) == stored
    again = _delivery(ep.url, tmp_path / "outbox", flush_s=0.0)  # the next session
    time.sleep(0.3)
    again.close()
    assert len(ep.received) == tries and again.sent == 0  # nothing left to send
