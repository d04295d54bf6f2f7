"""HTTP delivery of casualty reports (``--report-url``), without loss (beyond the paper).

``HttpDelivery`` is a delivery of ``rrmon.sinks.casualty.CasualtyReporter``: a POST per
report with the bearer token of ``--report-token-file`` (``read_token``), to a URL checked
at start-up (``check_report_url``).

HTTP delivery goes through an on-disk ``Outbox``: a report's draft is written there
(atomically) before it is sent, each try sends it finished at that try, and it leaves
only once the endpoint acknowledged it (2xx), so a report survives an endpoint that is
down, slow or refusing, and a restart of rrmon: the next session replays what is left,
oldest first. A disk that will not take a report (full, or gone read-only) is a warning:
the report is kept in memory and sent all the same, lost only if rrmon stops before the
endpoint takes it. A sender thread retries with exponential back-off (``Retry-After``
honoured, capped: once the endpoint is back, the next try comes within one cap, however
long it was down); its waits go through a ``Clock``, so a test can let minutes of outage
pass on a fake one. An endpoint that is unreachable (or answers 401, 403, 404, 405, 407,
408, 429, 502, 503, 504: about the endpoint, not the report) holds every report back;
any other failure (a 500, say) is that report's own, retried on its own schedule, and the
other casualties' reports go on. A casualty's reports go in order, so an endpoint never
gets an older one after a newer. A redirect (3xx) is permanent: rrmon does not follow it
(the token would go along), says so when it happens and sets the report aside. Each
report carries an ``Idempotency-Key`` header, the same on every try: an acknowledged
report is recorded in the outbox's ledger before its file goes and is never sent again;
the one case where the same report can arrive twice is a report the endpoint took but
whose answer never came back (rrmon killed, or the answer lost, mid-send), and that
second copy has the same key (and, in the systems layout, a later ``time_ago``). Only the
status line and headers of an answer are read, never its body, and the whole exchange has
``deadline_s`` (``rrmon.sinks.exchange``): an endpoint that drips its answer a byte a
second does not hold the sender, and one whose status line said 2xx before the deadline
took the report, which is not sent again.
"""

from __future__ import annotations

import json
import logging
import math
import os
import random
import re
import shlex
import stat
import threading
import time
from pathlib import Path
from typing import Any, Protocol

from rrmon.errors import UsageError
from rrmon.sinks.outbox import Outbox
from rrmon.triage.casualty import report_errors, stamp_report

log = logging.getLogger(__name__)

TIMEOUT_S = 5.0  # one request's connect/read/write limit
# the whole exchange's, connect to the answer's headers: an answer dripped a byte a second
# never trips TIMEOUT_S (rrmon.sinks.exchange)
DEADLINE_S = 2 * TIMEOUT_S
BACKOFF_S = (0.5, 30.0)  # first retry delay, and the most it doubles to
FLUSH_S = 10.0  # at the end of a session, how long to wait for the outbox to empty
REJECTED = frozenset({400, 413, 415, 422})  # the endpoint will never take this report
DUPLICATE = 409  # it has this key already: acknowledged
# answers about the endpoint (its address, its token, its load), not about one report:
# every report waits; any other failure is retried for its report alone
ENDPOINT_WIDE = frozenset({401, 403, 404, 405, 407, 408, 429, 502, 503, 504})


class Clock(Protocol):
    """What the sender waits with: ``wait`` returns when ``event`` is set (True) or
    ``timeout_s`` has passed (False), like ``threading.Event.wait``; ``monotonic`` is
    its time in seconds (each report's next try is scheduled on it)."""

    def wait(self, event: threading.Event, timeout_s: float) -> bool: ...

    def monotonic(self) -> float: ...


class WallClock:
    """Real time: ``event.wait(timeout_s)`` and ``time.monotonic()``."""

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        return event.wait(timeout_s)

    def monotonic(self) -> float:
        return time.monotonic()


def check_token(token: str, option: str = "--report-token-file") -> str:
    """``token`` when it can go in an HTTP header: printable ASCII, no spaces
    (RFC 6750's token characters are a subset); else a ``UsageError`` (exit 2).

    Examples
    --------
    >>> check_token("s3cret-token.v2")
    's3cret-token.v2'
    """
    if not token or not all(0x21 <= ord(c) <= 0x7E for c in token):
        raise UsageError(f"{option}: expected one token of printable ASCII characters, no spaces")
    return token


def read_token(path: Path, option: str = "--report-token-file") -> str:
    """The token in the file of ``option`` (whitespace around it dropped; ``check_token``)."""
    try:
        token = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{option} {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if not token or any(c.isspace() for c in token):
        raise UsageError(f"{option} {path}: expected one token, no spaces")
    return check_token(token, f"{option} {path}")


def token_file_notice(path: Path, option: str = "--report-token-file") -> str | None:
    """A one-line warning when the token file of ``option`` is a regular file that other
    users can read (group or others have read permission), else None.

    ssh refuses a private key that is "too open"; a token file is only warned of: the
    token still works, and a field user who copied it onto the robot with the default
    umask (0644) would otherwise be stopped at the start of a mission. A pipe
    (``<(pass show token)``) or a missing file is no concern here.
    """
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None  # read_token says what is wrong with it
    if not stat.S_ISREG(mode) or not mode & 0o044:
        return None
    return (
        f"{option} {path}: other users can read this token (mode {stat.S_IMODE(mode):04o}); "
        f"chmod 600 {shlex.quote(str(path))}"
    )


def check_report_url(url: str, option: str = "--report-url") -> str:
    """``url`` when it is an ``http://`` or ``https://`` URL with a host (and a valid
    port); else a ``UsageError`` (exit 2), at start-up rather than in the sender.

    Examples
    --------
    >>> check_report_url("https://example.org/api/reports")
    'https://example.org/api/reports'
    >>> check_report_url("http://[::1")
    Traceback (most recent call last):
    ...
    rrmon.errors.UsageError: --report-url 'http://[::1': not a valid URL (Invalid port: ':1')
    """
    import httpx

    try:
        parsed = httpx.URL(url)
    except (httpx.InvalidURL, ValueError, TypeError) as exc:
        raise UsageError(f"{option} {url!r}: not a valid URL ({exc})") from None
    if parsed.scheme not in ("http", "https"):
        raise UsageError(f"{option} {url!r}: expected an http:// or https:// URL")
    host = parsed.host
    if not host or not re.fullmatch(r"[\w.\-:]+", host):
        raise UsageError(f"{option} {url!r}: expected a host name after {parsed.scheme}://")
    if parsed.port is not None and not 0 < parsed.port < 65536:
        raise UsageError(f"{option} {url!r}: the port must be 1–65535")
    return url


class HttpDelivery:
    """POST each report to ``url`` through ``outbox`` from a sender thread (module doc)."""

    option = "--report-url"

    def __init__(
        self,
        url: str,
        token: str,
        outbox: Outbox,
        *,
        timeout_s: float = TIMEOUT_S,
        backoff_s: tuple[float, float] = BACKOFF_S,
        flush_s: float = FLUSH_S,
        clock: Clock | None = None,
        deadline_s: float = DEADLINE_S,
    ) -> None:
        from rrmon.sinks.exchange import Deadline

        self.url = check_report_url(url)
        self.outbox = outbox
        check_token(token)
        outbox.claim(self.url)  # which URL its reports are for, should the next one differ
        self._headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        self.timeout_s, self.backoff_s, self.flush_s = timeout_s, backoff_s, flush_s
        self.deadline_s = deadline_s
        self._deadline = Deadline()  # the exchange under way (the sender's, one at a time)
        self.clock = clock if clock is not None else WallClock()
        self.sent = 0
        self.rejected: list[str] = []
        self.last_error: str | None = None
        self.lost = 0  # reports neither acknowledged nor kept on disk at the end
        self._notes: list[str] = []
        self._redirects = 0
        self._paused_until = -math.inf  # every report waits until then (ENDPOINT_WIDE)
        self._delay = backoff_s[0]  # the endpoint's next back-off
        self._due: dict[str, float] = {}  # a report's next try, after its own failure
        self._delays: dict[str, float] = {}  # … and its next back-off
        self._casualty: dict[str, Any] = {}  # a report's casualty: its reports go in order
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rrmon-report-sender", daemon=True)
        self._thread.start()

    @property
    def warnings(self) -> list[str]:
        """What went wrong with the delivery, for the session's report."""
        out = [*([self.outbox.error] if self.outbox.error else []), *self._notes]
        return list(dict.fromkeys(out))

    def _note(self, text: str) -> None:
        if text not in self._notes:
            self._notes.append(text)
            log.warning(text)

    def send(self, report: dict[str, Any]) -> None:
        self.outbox.put(report)
        self._wake.set()

    def _run(self) -> None:
        import httpx

        from rrmon.sinks.exchange import BoundedTransport

        transport = BoundedTransport(self._deadline)
        with httpx.Client(
            timeout=self.timeout_s, headers=self._headers, transport=transport
        ) as client:
            while not self._stop.is_set():
                self._wake.clear()
                try:
                    wait_s, event = self._step(client)
                except Exception as exc:  # never the end of delivery: said, then retried
                    self.last_error = f"{type(exc).__name__}: {exc}"
                    self._note(f"{self.url}: sending failed ({self.last_error}); retrying")
                    wait_s, event = self.backoff_s[1], self._stop
                if wait_s > 0:
                    self.clock.wait(event, wait_s)

    def _casualty_of(self, key: str) -> Any:
        """The casualty of report ``key`` (read once); the key itself when unreadable."""
        if key not in self._casualty:
            cid: Any = ("key", key)
            try:
                raw = self.outbox.read(key)
                report = json.loads(raw) if raw is not None else None
                if isinstance(report, dict) and isinstance(report.get("casualty_id"), int):
                    cid = report["casualty_id"]
            except ValueError:
                pass
            self._casualty[key] = cid
        return self._casualty[key]

    def _forget(self, key: str) -> None:
        for d in (self._due, self._delays, self._casualty):
            d.pop(key, None)

    def _step(self, client: Any) -> tuple[float, threading.Event]:
        """One try of the report due first; returns how long to wait, and for what."""
        keys = self.outbox.waiting()
        if not keys:
            return 1.0, self._wake
        now = self.clock.monotonic()
        if now < self._paused_until:
            return self._paused_until - now, self._stop
        heads: dict[Any, str] = {}
        for k in keys:  # each casualty's oldest report
            heads.setdefault(self._casualty_of(k), k)
        ready = [k for k in heads.values() if self._due.get(k, -math.inf) <= now]
        if not ready:
            return min(self._due[k] for k in heads.values()) - now, self._wake
        key = min(ready)
        outcome, retry_after = self._post(client, key)
        if outcome == "sent":
            self.outbox.done(key)
            self.sent += 1
            self._delay = self.backoff_s[0]
            self._forget(key)
        elif outcome == "gone":
            self._forget(key)
        elif outcome == "rejected":
            self.rejected.append(str(self.outbox.reject(key)))
            self._forget(key)
        elif outcome == "down":
            pause = self._pause(retry_after, self._delay)
            self._delay = min(2 * self._delay, self.backoff_s[1])
            self._paused_until = now + pause
            return pause, self._stop
        else:  # this report's own failure: it waits, the others go on
            delay = self._delays.get(key, self.backoff_s[0])
            self._due[key] = now + self._pause(retry_after, delay)
            self._delays[key] = min(2 * delay, self.backoff_s[1])
        return 0.0, self._wake

    def _pause(self, retry_after: float | None, delay: float) -> float:
        wait = retry_after if retry_after is not None else delay
        return min(wait, self.backoff_s[1]) * random.uniform(0.8, 1.0)

    def _post(self, client: Any, key: str) -> tuple[str, float | None]:
        """One try: ``sent``, ``gone``, ``rejected``, ``down`` (the endpoint) or ``retry``
        (this report), with the endpoint's Retry-After."""
        import httpx

        raw = self.outbox.read(key)
        if raw is None:  # another sender on the same outbox took it
            return "gone", None
        try:
            report = stamp_report(json.loads(raw))  # time_ago as of this try
        except (ValueError, AttributeError):  # not JSON, or not an object: never sent
            report = None
        errors = report_errors(report)
        if errors:
            log.warning("outbox %s: not a valid report (%s), set aside", key, errors[0])
            return "rejected", None
        body = json.dumps(report, allow_nan=False).encode()
        self._deadline.start(self.deadline_s)
        try:
            # the answer's body is never read: a 50 MB reply costs nothing
            with client.stream(
                "POST", self.url, content=body, headers={"Idempotency-Key": key}
            ) as r:
                status, headers = r.status_code, r.headers
        except httpx.HTTPError as exc:
            if _acknowledged(self._deadline.status):  # the rest of the answer never came
                return "sent", None
            self.last_error = f"{type(exc).__name__}: {exc}"
            return "down", None
        if _acknowledged(status):
            return "sent", None
        self.last_error = f"HTTP {status}"
        if 300 <= status < 400:
            self._redirected(key, status, headers.get("location"))
            return "rejected", None
        if status in REJECTED:
            log.warning("%s rejected report %s (HTTP %d)", self.url, key, status)
            return "rejected", None
        return ("down" if status in ENDPOINT_WIDE else "retry"), _retry_after(headers)

    def _redirected(self, key: str, status: int, location: str | None) -> None:
        """A redirect is permanent: said now, once; each report it sends away is set aside."""
        self._redirects += 1
        to = f" to {location}" if location else ""
        self.last_error = f"HTTP {status} (a redirect{to})"
        self._note(
            f"--report-url {self.url} answered HTTP {status} (a redirect{to}): rrmon does not "
            "follow redirects, so the token never goes elsewhere; the reports it sends away "
            f"are set aside in {self.outbox.folder / 'rejected'}. Give the final URL"
        )

    def close(self) -> None:
        """Give the outbox up to ``flush_s`` (wall time) to empty, then stop; the rest
        waits on disk (what the disk would not take is lost, with a warning)."""
        deadline = time.monotonic() + self.flush_s
        self._wake.set()
        while self.outbox.waiting() and time.monotonic() < deadline and self._thread.is_alive():
            time.sleep(0.05)
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=self.deadline_s + 1.0)  # the exchange under way ends by then
        self.lost = self.outbox.persist()
        if self.lost:
            self._note(
                f"casualty reports: {self.lost} not acknowledged by {self.url} could not be "
                f"kept in {self.outbox.folder} (the disk would not take them) and are lost"
            )

    def describe(self) -> dict[str, Any]:
        """The report's ``casualty_reports.http`` field."""
        return {
            "url": self.url,
            "outbox": str(self.outbox.folder),
            "sent": self.sent,
            "pending": len(self.outbox.waiting()),
            "rejected": self.rejected,
            "last_error": self.last_error,
            "lost": self.lost,
            "warnings": self.warnings,
        }


def _acknowledged(status: int | None) -> bool:
    """Whether an answer of ``status`` takes the report: 2xx, or 409 (it has it already).

    Examples
    --------
    >>> [_acknowledged(s) for s in (200, 204, 409, 302, 503, None)]
    [True, True, True, False, False, False]
    """
    return status is not None and (200 <= status < 300 or status == DUPLICATE)


def _retry_after(headers: Any) -> float | None:
    """The seconds of a ``Retry-After`` header (an HTTP date or nonsense: None)."""
    try:
        value = float(headers.get("Retry-After", ""))
    except ValueError:
        return None
    return value if math.isfinite(value) and value >= 0 else None
