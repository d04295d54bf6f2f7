"""One HTTP exchange bounded in time, and what of its answer arrived (beyond the paper).

httpx's time-outs bound each step of a request (connect, each write, each read, the
pool), not the whole: a server that answers one byte a second never lets a read time
out, and holds the sender as long as it likes (httpx has no overall time-out, encode/httpx
issue 1450). ``BoundedTransport`` is an httpx transport over httpcore's connection pool,
as httpx's own is, with a network backend of its own: every connect, write and read of
the exchange under way gets at most what is left of its ``Deadline``, and the first
bytes of the answer are kept, so the sender can tell a report the endpoint acknowledged
(its status line, ``HTTP/1.1 200``, arrived) from one it did not, even when the rest of
the headers never came.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Iterator
from typing import Any

import httpcore
import httpx

HEAD_BYTES = 32  # of the answer kept: its status line's start, "HTTP/1.1 200 "
_STATUS = re.compile(rb"HTTP/\d(?:\.\d)? (\d{3})[ \r]")

# httpcore's errors as httpx's, most specific first (httpx's own transport maps them so)
_ERRORS: tuple[tuple[type[Exception], type[httpx.TransportError]], ...] = (
    (httpcore.ConnectTimeout, httpx.ConnectTimeout),
    (httpcore.ReadTimeout, httpx.ReadTimeout),
    (httpcore.WriteTimeout, httpx.WriteTimeout),
    (httpcore.PoolTimeout, httpx.PoolTimeout),
    (httpcore.TimeoutException, httpx.TimeoutException),
    (httpcore.ConnectError, httpx.ConnectError),
    (httpcore.ReadError, httpx.ReadError),
    (httpcore.WriteError, httpx.WriteError),
    (httpcore.NetworkError, httpx.NetworkError),
    (httpcore.RemoteProtocolError, httpx.RemoteProtocolError),
    (httpcore.LocalProtocolError, httpx.LocalProtocolError),
    (httpcore.ProtocolError, httpx.ProtocolError),
    (httpcore.UnsupportedProtocol, httpx.UnsupportedProtocol),
    (httpcore.ProxyError, httpx.ProxyError),
)


class Deadline:
    """The exchange under way: when it must be over, and the first bytes of its answer.

    ``start(seconds)`` begins an exchange; ``cap`` gives a step the smaller of its own
    time-out and what is left, or raises ``error`` once nothing is; ``status`` is the
    status code of the answer's status line once it has arrived (None before). One
    exchange at a time: the sender thread's.

    Examples
    --------
    >>> d = Deadline()
    >>> d.start(5.0)
    >>> d.cap(60.0, httpcore.ReadTimeout) <= 5.0
    True
    >>> d.saw(b"HTTP/1.1 20"), d.status
    (None, None)
    >>> d.saw(b"0 OK\\r\\nX-Slow: 1"), d.status
    (None, 200)
    """

    def __init__(self) -> None:
        self.seconds = math.inf
        self._until = math.inf
        self._head = b""

    def start(self, seconds: float) -> None:
        """A new exchange, over ``seconds`` from now."""
        self.seconds, self._until, self._head = seconds, time.monotonic() + seconds, b""

    def cap(self, timeout: float | None, error: type[Exception]) -> float:
        """``timeout`` (None: none) capped to what is left; ``error`` when nothing is."""
        left = self._until - time.monotonic()
        if left <= 0:
            raise error(f"no answer within {self.seconds:g} s (the whole exchange's limit)")
        return left if timeout is None else min(timeout, left)

    def saw(self, data: bytes) -> None:
        """``data`` was read: keep the answer's first ``HEAD_BYTES``."""
        if len(self._head) < HEAD_BYTES:
            self._head += data[: HEAD_BYTES - len(self._head)]

    @property
    def status(self) -> int | None:
        """The status code of the answer's status line, once it has arrived."""
        found = _STATUS.match(self._head)
        return int(found[1]) if found else None


class _Stream(httpcore.NetworkStream):
    """A connection whose every step is capped by the exchange's deadline."""

    def __init__(self, inner: httpcore.NetworkStream, deadline: Deadline) -> None:
        self._inner, self._deadline = inner, deadline

    def read(self, max_bytes: int, timeout: float | None = None) -> bytes:
        try:
            data = self._inner.read(max_bytes, self._deadline.cap(timeout, httpcore.ReadTimeout))
        except httpcore.ReadTimeout:
            self._deadline.cap(None, httpcore.ReadTimeout)  # the deadline's, if it was
            raise
        self._deadline.saw(data)
        return data

    def write(self, buffer: bytes, timeout: float | None = None) -> None:
        try:
            self._inner.write(buffer, self._deadline.cap(timeout, httpcore.WriteTimeout))
        except httpcore.WriteTimeout:
            self._deadline.cap(None, httpcore.WriteTimeout)
            raise

    def close(self) -> None:
        self._inner.close()

    def start_tls(
        self, ssl_context: Any, server_hostname: str | None = None, timeout: float | None = None
    ) -> httpcore.NetworkStream:
        timeout = self._deadline.cap(timeout, httpcore.ConnectTimeout)
        return _Stream(self._inner.start_tls(ssl_context, server_hostname, timeout), self._deadline)

    def get_extra_info(self, info: str) -> Any:
        return self._inner.get_extra_info(info)


class _Backend(httpcore.NetworkBackend):
    """httpcore's own backend, its connections capped by ``deadline``."""

    def __init__(self, deadline: Deadline) -> None:
        self._inner, self._deadline = httpcore.SyncBackend(), deadline

    def connect_tcp(
        self,
        host: str,
        port: int,
        timeout: float | None = None,
        local_address: str | None = None,
        socket_options: Any = None,
    ) -> httpcore.NetworkStream:
        timeout = self._deadline.cap(timeout, httpcore.ConnectTimeout)
        stream = self._inner.connect_tcp(host, port, timeout, local_address, socket_options)
        return _Stream(stream, self._deadline)

    def connect_unix_socket(
        self, path: str, timeout: float | None = None, socket_options: Any = None
    ) -> httpcore.NetworkStream:
        timeout = self._deadline.cap(timeout, httpcore.ConnectTimeout)
        return _Stream(
            self._inner.connect_unix_socket(path, timeout, socket_options), self._deadline
        )

    def sleep(self, seconds: float) -> None:
        self._inner.sleep(seconds)


@contextlib.contextmanager
def _as_httpx() -> Iterator[None]:
    """httpcore's errors raised as httpx's, which the sender catches."""
    try:
        yield
    except Exception as exc:
        for core, mapped in _ERRORS:
            if isinstance(exc, core):
                raise mapped(str(exc)) from exc
        raise


class _Body(httpx.SyncByteStream):
    def __init__(self, response: httpcore.Response) -> None:
        self._response = response

    def __iter__(self) -> Iterator[bytes]:
        with _as_httpx():
            yield from self._response.iter_stream()

    def close(self) -> None:
        with _as_httpx():
            self._response.close()


class BoundedTransport(httpx.BaseTransport):
    """An httpx transport whose exchanges each end by their ``deadline`` (module doc);
    TLS as httpx's default (``httpx.create_ssl_context``)."""

    def __init__(self, deadline: Deadline) -> None:
        self.deadline = deadline
        self._pool = httpcore.ConnectionPool(
            ssl_context=httpx.create_ssl_context(), network_backend=_Backend(deadline)
        )

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        assert isinstance(request.stream, httpx.SyncByteStream)
        core = httpcore.Request(
            method=request.method,
            url=httpcore.URL(
                scheme=request.url.raw_scheme,
                host=request.url.raw_host,
                port=request.url.port,
                target=request.url.raw_path,
            ),
            headers=request.headers.raw,
            content=request.stream,
            extensions=request.extensions,
        )
        with _as_httpx():
            response = self._pool.handle_request(core)
        return httpx.Response(
            status_code=response.status,
            headers=response.headers,
            stream=_Body(response),
            extensions=response.extensions,
        )

    def close(self) -> None:
        with _as_httpx():
            self._pool.close()
