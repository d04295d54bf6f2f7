"""The board's web server: Starlette under uvicorn, in a thread of the monitor.

The board is an output, like a file: whatever its clients do, it never takes the
monitor down.

* **Connections are bounded** (``ConnectionLimit``): at most ``MAX_CONNECTIONS`` open at
  once (a quarter of the process's descriptor limit where that is lower), so clients
  can never use up the descriptors the monitor needs (its inputs, outbox, files). Past
  the bound the oldest connection that has not yet passed the guard (token and Host) is
  closed first; only when every open one has, the new one is. Connections are accepted
  ``BACKLOG`` at a time, so a flood cannot take many descriptors even for a moment. A
  connection that sends no request within ``FIRST_REQUEST_S`` is closed, and so is one
  idle for ``IDLE_S`` after an answer; a 401 or 403 closes its connection.
* **Only the board's own Host names are answered** without a token (``allowed_hosts``):
  the address it is bound to, ``localhost``, ``127.0.0.1`` and ``[::1]``. A web page
  the operator visits cannot then read the board through a name of its own that
  resolves to 127.0.0.1 (DNS rebinding): its requests carry that name and get 403. With
  a token, every request needs the token, whatever its Host.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import secrets
import socket
import threading
from importlib.resources import files
from typing import Any

from rrmon.errors import UsageError
from rrmon.sinks.foxglove import show_endpoint
from rrmon.triage.board.state import CasualtyBoard

log = logging.getLogger(__name__)

POLL_S = 0.25  # how often an open event stream looks for a change
KEEPALIVE_S = 15.0  # a comment line this often keeps proxies from closing a quiet stream
MAX_CONNECTIONS = 64  # open at once: a few operators' pages, far from any descriptor limit
FIRST_REQUEST_S = 10.0  # a new connection's first request must arrive within this
IDLE_S = 5.0  # an idle keep-alive connection is closed after this
BACKLOG = 16  # connections waiting to be accepted, and accepted at a time (uvicorn: 2048)
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")
STATIC = {
    "board.js": "text/javascript; charset=utf-8",
    "board.css": "text/css; charset=utf-8",
}
# the page may load nothing from anywhere but rrmon itself
CSP = "default-src 'self'; img-src 'self'; connect-src 'self'; base-uri 'none'; form-action 'none'"


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _asset(name: str) -> bytes:
    return files("rrmon.triage.board").joinpath("static", name).read_bytes()


def host_name(header: str) -> str:
    """The name of a ``Host`` header, without its port, lower-case (IPv6 in brackets).

    Examples
    --------
    >>> host_name("LocalHost:8080"), host_name("[::1]:8080"), host_name("evil.example")
    ('localhost', '[::1]', 'evil.example')
    """
    header = header.strip().lower()
    if header.startswith("["):
        return header[: header.find("]") + 1] if "]" in header else header
    return header.rpartition(":")[0] if ":" in header else header


def allowed_hosts(bound: str) -> frozenset[str]:
    """The Host names the board answers without a token when bound to ``bound``."""
    name = f"[{bound}]" if ":" in bound else bound
    return frozenset({*LOOPBACK_NAMES, name.lower()})


def max_connections() -> int:
    """``MAX_CONNECTIONS``, or a quarter of this process's descriptor limit if lower."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):
        return MAX_CONNECTIONS
    if soft == resource.RLIM_INFINITY or soft <= 0:
        return MAX_CONNECTIONS
    return max(4, min(MAX_CONNECTIONS, soft // 4))


class ConnectionLimit:
    """The board's open connections, oldest first, and which have passed the guard.

    Used from the server's event loop only. ``admit`` takes a new connection and, past
    ``most``, closes the oldest one not trusted yet (the new one if all are);
    ``trust`` marks the connection of a client address once a request of it passed the
    guard.
    """

    def __init__(self, most: int) -> None:
        self.most = most
        self.open: dict[Any, bool] = {}  # connection -> trusted, in the order they came
        self.dropped = 0

    def admit(self, conn: Any) -> None:
        self.open[conn] = False
        while len(self.open) > self.most:
            victim = next((c for c, ok in self.open.items() if not ok), conn)
            self.close(victim)
            if victim is conn:
                return

    def close(self, conn: Any) -> None:
        """Close ``conn`` now (its descriptor goes at once)."""
        self.open.pop(conn, None)
        self.dropped += 1
        transport = getattr(conn, "transport", None)
        if transport is not None:
            transport.abort()

    def forget(self, conn: Any) -> None:
        self.open.pop(conn, None)

    def trust(self, client: Any) -> None:
        for conn in self.open:
            if getattr(conn, "client", None) == client:
                self.open[conn] = True
                return


def bounded_protocol(limit: ConnectionLimit) -> type:
    """uvicorn's h11 protocol, its connections counted by ``limit`` and a silent new one
    closed after ``FIRST_REQUEST_S`` (uvicorn's own keep-alive time-out starts only after
    a first answer)."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class Bounded(H11Protocol):  # type: ignore[misc]
        def connection_made(self, transport: Any) -> None:  # type: ignore[override]
            super().connection_made(transport)
            self._first = self.loop.call_later(FIRST_REQUEST_S, self._silent)
            limit.admit(self)

        def _silent(self) -> None:
            if self.cycle is None and not self.transport.is_closing():
                limit.close(self)

        def connection_lost(self, exc: Exception | None) -> None:
            self._first.cancel()
            limit.forget(self)
            super().connection_lost(exc)

    return Bounded


def create_app(
    board: CasualtyBoard,
    token: str | None = None,
    hosts: frozenset[str] | None = None,
    limit: ConnectionLimit | None = None,
) -> Any:
    """The Starlette app of ``board``; with ``token``, every request must carry it
    (``Authorization: Bearer …`` or ``?token=…``, which the page passes on); without
    one, only a request for one of ``hosts`` (Host names, ``allowed_hosts``) is answered.
    ``limit`` learns which connections passed."""
    hosts = hosts if hosts is not None else frozenset(LOOPBACK_NAMES)
    from starlette.applications import Starlette
    from starlette.datastructures import MutableHeaders
    from starlette.middleware import Middleware
    from starlette.requests import Request
    from starlette.responses import JSONResponse, Response, StreamingResponse
    from starlette.routing import Route

    async def page(request: Request) -> Response:
        return Response(_asset("index.html"), media_type="text/html; charset=utf-8")

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC:
            return Response("not found", status_code=404)
        return Response(_asset(name), media_type=STATIC[name])

    async def snapshot(request: Request) -> Response:
        return JSONResponse(board.snapshot()[1])

    async def thumb(request: Request) -> Response:
        data = board.thumb(int(request.path_params["cid"]))
        if data is None:
            return Response("no thumbnail", status_code=404)
        return Response(data, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    async def events(request: Request) -> Response:
        async def stream() -> Any:
            seen, quiet = -1, 0.0
            while not board.closing and not await request.is_disconnected():
                version, data = board.snapshot()
                if version != seen:
                    seen, quiet = version, 0.0
                    yield f"data: {json.dumps(data, allow_nan=False)}\n\n"
                elif quiet >= KEEPALIVE_S:
                    quiet = 0.0
                    yield ": keep-alive\n\n"
                await asyncio.sleep(POLL_S)
                quiet += POLL_S

        headers = {"Cache-Control": "no-store", "X-Accel-Buffering": "no"}
        return StreamingResponse(stream(), media_type="text/event-stream", headers=headers)

    class Guard:
        """The token check and the security headers, as plain ASGI (streams untouched)."""

        def __init__(self, app: Any) -> None:
            self.app = app

        async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
            if scope["type"] != "http":
                return await self.app(scope, receive, send)

            async def send_with_headers(message: Any) -> None:
                if message["type"] == "http.response.start":
                    headers = MutableHeaders(scope=message)
                    headers["Content-Security-Policy"] = CSP
                    headers["X-Content-Type-Options"] = "nosniff"
                await send(message)

            request = Request(scope)
            if token is not None:
                given = request.query_params.get("token", "")
                auth = request.headers.get("authorization", "")
                if auth.lower().startswith("bearer "):
                    given = auth[7:].strip()
                if not secrets.compare_digest(given.encode(), token.encode()):
                    refused = Response(
                        "a token is required",
                        status_code=401,
                        headers={"WWW-Authenticate": 'Bearer realm="rrmon"', "Connection": "close"},
                    )
                    return await refused(scope, receive, send_with_headers)
            elif host_name(request.headers.get("host", "")) not in hosts:
                refused = Response(
                    "this board answers only at its own address",
                    status_code=403,
                    headers={"Connection": "close"},
                )
                return await refused(scope, receive, send_with_headers)
            if limit is not None:
                limit.trust(scope.get("client"))
            await self.app(scope, receive, send_with_headers)

    async def no_icon(request: Request) -> Response:
        return Response(status_code=204)

    routes = [
        Route("/", page),
        Route("/favicon.ico", no_icon),
        Route("/static/{name}", static),
        Route("/api/casualties", snapshot),
        Route("/api/thumb/{cid:int}.jpg", thumb),
        Route("/api/events", events),
    ]
    return Starlette(routes=routes, middleware=[Middleware(Guard)])


class BoardServer:
    """``board`` served on ``host:port`` (0: any free port) from a background thread."""

    def __init__(
        self, board: CasualtyBoard, host: str, port: int, token: str | None = None
    ) -> None:
        import uvicorn

        where = show_endpoint(host, port)
        if token is None and not is_loopback(host):
            raise UsageError(
                f"--board {where}: serving beyond this machine needs --board-token-file"
            )
        self.board, self.host = board, host
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise UsageError(f"--board {where}: {exc.strerror or exc}") from None
        self.port = self._sock.getsockname()[1]
        self.token = token
        self.limit = ConnectionLimit(max_connections())
        config = uvicorn.Config(
            create_app(board, token, allowed_hosts(host), self.limit),
            http=bounded_protocol(self.limit),
            log_level="warning",
            lifespan="off",
            timeout_keep_alive=IDLE_S,
            backlog=BACKLOG,
            timeout_graceful_shutdown=2,
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [self._sock]}, daemon=True
        )
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{show_endpoint(self.host, self.port)}/"

    def wait_started(self, timeout_s: float = 10.0) -> bool:
        """Whether the server accepts requests within ``timeout_s``."""
        import time

        deadline = time.monotonic() + timeout_s
        while not self._server.started and time.monotonic() < deadline:
            time.sleep(0.02)
        return self._server.started

    def close(self) -> None:
        try:
            self.board.close()
            self._server.should_exit = True
            self._thread.join(timeout=5.0)
            self._sock.close()
        except Exception as exc:  # an output: closing it never fails the session
            log.warning("casualty board: closing failed (%s)", exc)
