"""The casualty board in a real browser: Debian's chromium driven by Playwright.

Skipped where /usr/bin/chromium or Playwright is missing (``make test`` installs the
browser when it can). Everything is served from and fetched on 127.0.0.1.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rrmon.errors import UsageError
from rrmon.triage.board.app import BoardServer, is_loopback
from rrmon.triage.board.state import CasualtyBoard

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
WAIT_MS = 20_000  # generous: a loaded 2-core machine


def _window(pid: int, t: float, rr: float | None, distress: bool | None, breathing: str) -> dict:
    return {
        "kind": "window",
        "t_s": t,
        "person_id": pid,
        "rr_60s_bpm": rr,
        "rr_60s": {"measured_fraction": 1.0 if rr is not None else 0.2},
        "breathing": breathing,
        "respiratory_distress": distress,
        "status": "ok" if rr is not None else "no_reliable_signal",
    }


@pytest.fixture
def served() -> Iterator[tuple[CasualtyBoard, BoardServer]]:
    board = CasualtyBoard()
    server = BoardServer(board, "127.0.0.1", 0)
    assert server.wait_started(), "the board did not start"
    yield board, server
    server.close()


@pytest.fixture
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.skip("no /usr/bin/chromium (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def _rr(page: object, cid: int) -> str:
    return page.inner_text(f"#casualty-{cid} [data-field=rr]")  # type: ignore[attr-defined]


@pytest.mark.slow
def test_the_board_shows_three_casualties_and_follows_their_changes(served, browser) -> None:
    board, server = served
    board.emit(_window(1, 40.0, 15.2, False, "present"))
    board.emit(_window(2, 40.0, 33.0, True, "present"))
    board.emit(_window(3, 40.0, None, None, "unknown"))
    board.regions(40.0, {1: (20, 20, 60, 80), 2: (100, 20, 140, 80)})
    rng = np.random.default_rng(0)
    board.image(40.0, rng.integers(0, 255, (120, 200, 3), dtype=np.uint8))
    page = browser.new_page(bypass_csp=True)  # the page's CSP forbids the test's own eval
    outside: list[str] = []
    page.on("request", lambda r: None if r.url.startswith(server.url) else outside.append(r.url))
    page.goto(server.url)
    page.wait_for_selector("#casualty-3", timeout=WAIT_MS)
    assert [_rr(page, i) for i in (1, 2, 3)] == ["15", "33", "–"]
    card2 = "#casualty-2 [data-field=distress]"
    assert page.inner_text(card2) == "PRESENT"
    assert page.inner_text("#casualty-2 [data-field=triage]") == "immediate"
    assert page.inner_text("#casualty-3 [data-field=distress]") == "unknown"
    assert page.inner_text("#casualty-3 [data-field=ago]") == "not yet"
    page.wait_for_function(
        "document.querySelector('#casualty-1 img').naturalWidth === 160", timeout=WAIT_MS
    )
    assert page.get_attribute("#casualty-3 img", "hidden") is not None  # no thumbnail yet
    page.wait_for_selector("#link[data-state=live]", timeout=WAIT_MS)

    # the values change: the page follows without a reload
    board.emit(_window(1, 75.0, 22.4, False, "present"))
    board.emit(_window(3, 75.0, 6.0, True, "present"))
    board.emit(
        {
            "kind": "event",
            "t_s": 76.0,
            "person_id": 2,
            "event": "apnea",
            "detail": "person 2: APNEA: no breathing since t=70 s (depth 100 %)",
            "breathing_event": {"type": "apnea"},
        }
    )
    page.wait_for_function(
        "document.querySelector('#casualty-3 [data-field=rr]').textContent === '6'",
        timeout=WAIT_MS,
    )
    assert _rr(page, 1) == "22"
    assert page.inner_text("#casualty-3 [data-field=distress]") == "PRESENT"
    assert page.inner_text("#casualty-3 [data-field=triage]") == "abnormal low"
    page.wait_for_selector("#casualty-2 .events li", timeout=WAIT_MS)
    assert "APNEA" in page.inner_text("#casualty-2 .events")
    page.wait_for_function(
        "/\\d+ s ago/.test(document.querySelector('#casualty-3 [data-field=ago]').textContent)",
        timeout=WAIT_MS,
    )
    # the heart rate beside the rate, with its age; the reason once it is not measured
    hr = {"hr_status": "ok", "hr_10s_bpm": 71.6, "hr_reason": None, "hr_end_s": 74.0}
    board.emit(_window(1, 80.0, 22.4, False, "present") | hr)
    page.wait_for_function(
        "document.querySelector('#casualty-1 [data-field=hr]').textContent === '72'",
        timeout=WAIT_MS,
    )
    assert page.inner_text("#casualty-3 [data-field=hr]") == "–"
    page.wait_for_function(
        "/^\\d+ s ago$/.test(document.querySelector('#casualty-1 [data-field=hr_ago]')"
        ".textContent)",
        timeout=WAIT_MS,
    )
    board.emit(_window(1, 85.0, 22.4, False, "present") | hr | {"hr_10s_bpm": None,
               "hr_status": "unknown", "hr_reason": "face_motion"})  # fmt: skip
    page.wait_for_function(
        "document.querySelector('#casualty-1 [data-field=hr_ago]').textContent"
        ".includes('face_motion')",
        timeout=WAIT_MS,
    )
    assert _rr(page, 1) == "22" and page.inner_text("#casualty-1 [data-field=hr]") == "72"
    assert outside == []  # nothing fetched from anywhere but rrmon


def test_a_token_guards_every_request() -> None:
    import httpx

    board = CasualtyBoard()
    board.emit(_window(4, 30.0, 12.0, False, "present"))
    server = BoardServer(board, "127.0.0.1", 0, token="t0ken")
    try:
        assert server.wait_started()
        with httpx.Client(base_url=server.url, timeout=10) as client:
            assert client.get("/").status_code == 401
            assert client.get("/api/casualties?token=wrong").status_code == 401
            got = client.get("/api/casualties", headers={"Authorization": "Bearer t0ken"})
            assert got.status_code == 200
            assert got.json()["casualties"][0]["rr_60s_bpm"] == 12.0
            page = client.get("/?token=t0ken")
            assert page.status_code == 200
            assert "default-src 'self'" in page.headers["content-security-policy"]
            assert client.get("/static/board.js?token=t0ken").status_code == 200
            assert client.get("/static/state.py?token=t0ken").status_code == 404
    finally:
        server.close()


def test_source_events_make_no_casualty() -> None:
    board = CasualtyBoard()
    board.emit({"kind": "event", "event": "source_lost", "t_s": 3.0, "detail": "stalled"})
    board.emit({"kind": "switch", "from": "rgb", "to": "nir", "t_s": 4.0})
    assert board.snapshot()[1]["casualties"] == [] and board.version == 0
    board.emit(_window(2, 30.0, 14.0, False, "present"))
    assert [c["id"] for c in board.snapshot()[1]["casualties"]] == [2]


def test_beyond_loopback_the_board_needs_a_token() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("10.0.0.2")
    with pytest.raises(UsageError, match="--board-token-file"):
        BoardServer(CasualtyBoard(), "0.0.0.0", 0)


def test_an_ipv6_address_is_shown_in_brackets() -> None:
    """Issue 33, low items: the board bound to ``[::]`` was named ``:::PORT``."""
    import socket

    with pytest.raises(UsageError, match=r"^--board \[::\]:8080: serving beyond this machine"):
        BoardServer(CasualtyBoard(), "::", 8080)
    with socket.socket(socket.AF_INET6) as busy:
        busy.bind(("::1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(UsageError, match=rf"^--board \[::1\]:{port}: Address already"):
            BoardServer(CasualtyBoard(), "::1", port)
    server = BoardServer(CasualtyBoard(), "::", 0, token="t0ken")
    try:
        assert server.url == f"http://[::]:{server.port}/"
    finally:
        server.close()


def test_the_page_loads_no_asset_from_elsewhere() -> None:
    static = Path(__file__).parents[1] / "src" / "rrmon" / "triage" / "board" / "static"
    for f in static.iterdir():
        text = f.read_text()
        assert "http://" not in text and "https://" not in text and "//cdn" not in text, f
