"""Signals that end a run, and background threads that leave them to the main thread.

Ending a run: Ctrl-C (SIGINT), SIGTERM (``kill``, systemd, a container's stop) and SIGHUP
(the terminal or SSH session closed) all end it the same way: ``install_stop_handlers``
turns SIGTERM and SIGHUP into the ``KeyboardInterrupt`` that Python raises for Ctrl-C,
so every command's Ctrl-C handling — the monitor's session summary and report, an
analysis's "nothing written", temporaries removed — applies to all three. The exit
code names the signal (``stop_exit_code``: 128 + its number; 130, 143, 129).
``held_signals`` defers them over a block that must not be cut (renames of a set of
files, a process pool being shut down), polling-friendly.

Threads: the kernel may deliver a signal to any thread that does not block it. Python
runs its handler in the main thread whichever thread received it, but a system call
interrupted in the receiving thread fails with EINTR there: ONNX Runtime loading the
pose model then reports "initialization failed", FFmpeg a read error. A worker started
here blocks the stop signals, so they reach the main thread only.

Waiting for a worker (its next item, its end) is done in slices of ``POLL_S``: a main
thread blocked in one long wait does not run Python code, so a Ctrl-C delivered without
a signal (``_thread.interrupt_main``, a simulated one) would never be seen, and a worker
that ended without a word would be waited for for ever. ``next_item`` and ``join`` wait
that way.
"""

from __future__ import annotations

import os
import queue
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

POLL_S = 0.2  # the longest a wait blocks without looking again
JOIN_S = 10.0  # how long closing waits for a worker to finish the step it is in


class WorkerGone(RuntimeError):
    """A worker thread ended without handing over the item its consumer waited for."""


STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals that end a run as Ctrl-C does."""

_received: list[int] = []  # the stop signals seen, in order (SIGINT is not recorded)


REDELIVER_S = 0.05  # a stop signal that arrived inside an import comes again this much later


def _importing(frame: FrameType | None) -> bool:
    """Whether the interrupted code runs inside an import (CPython's import machinery)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _stop(signum: int, frame: FrameType | None) -> None:
    """End the run as Ctrl-C does: ``KeyboardInterrupt``, the signal kept (not SIGINT's).

    A ``KeyboardInterrupt`` raised inside an import can be swallowed by CPython's
    module-lock bookkeeping ("Exception ignored in ... _get_module_lock") and leave
    another thread's import of the same module waiting for good: the run then hangs
    instead of stopping (seen in tests/test_cli_exit_codes.py under load). Such a signal
    is sent again ``REDELIVER_S`` later, until it lands outside an import.
    """
    if _importing(frame):
        threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum)).start()
        return
    if signum != signal.SIGINT:
        _received.append(signum)
    raise KeyboardInterrupt


def install_stop_handlers() -> dict[int, Any]:
    """Ctrl-C, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` (``_stop``); returns the old
    handlers.

    Only in the main thread (where Python runs signal handlers); elsewhere nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, _stop) for s in STOP_SIGNALS}


def restore_handlers(previous: dict[int, Any]) -> None:
    """Put back the handlers ``install_stop_handlers`` replaced."""
    for s, handler in previous.items():
        signal.signal(s, handler)


def stop_exit_code() -> int:
    """The exit code of a run a signal ended: 128 + the signal (130 for Ctrl-C)."""
    return 128 + (_received[-1] if _received else signal.SIGINT)


@contextmanager
def held_signals() -> Iterator[list[int]]:
    """Hold off the stop signals until the block is done, then deliver them.

    Yields the list of signals caught so far, which a loop inside the block may poll to
    end early and cleanly; at the end of the block a caught one is raised as
    ``KeyboardInterrupt`` (its number kept for ``stop_exit_code``). Outside the main
    thread signals cannot be handled, and the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    caught: list[int] = []

    def hold(signum: int, _frame: FrameType | None) -> None:
        caught.append(signum)

    previous = {s: signal.signal(s, hold) for s in STOP_SIGNALS}
    try:
        yield caught
    finally:
        restore_handlers(previous)
        if caught:
            _received.extend(s for s in caught[:1] if s != signal.SIGINT)
            raise KeyboardInterrupt


def start_worker(target: Callable[..., Any], *args: Any, name: str) -> threading.Thread:
    """Start ``target(*args)`` on a daemon thread that does not receive the stop signals."""

    def run() -> None:
        if hasattr(signal, "pthread_sigmask"):  # POSIX; elsewhere signals go to the main thread
            signal.pthread_sigmask(signal.SIG_BLOCK, set(STOP_SIGNALS))
        target(*args)

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    return thread


def next_item(items: queue.Queue, producer: threading.Thread) -> Any:
    """The next item ``producer`` puts on ``items``; ``WorkerGone`` if it ends without one."""
    while True:
        try:
            return items.get(timeout=POLL_S)
        except queue.Empty:
            if not producer.is_alive():
                try:
                    return items.get_nowait()  # put just before it ended
                except queue.Empty:
                    raise WorkerGone(f"{producer.name} ended without a result") from None


def put_item(items: queue.Queue, item: object, consumer: threading.Thread) -> None:
    """Put ``item`` on ``items`` for ``consumer``; ``WorkerGone`` if it ends before taking it."""
    while True:
        try:
            items.put(item, timeout=POLL_S)
            return
        except queue.Full:
            if not consumer.is_alive():
                raise WorkerGone(f"{consumer.name} ended before taking its input") from None


def join(thread: threading.Thread, timeout_s: float | None = None) -> bool:
    """Wait for ``thread`` to end, at most ``timeout_s`` (None: until it does); True if it did."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while thread.is_alive():
        left = POLL_S if deadline is None else min(POLL_S, deadline - time.monotonic())
        if left <= 0:
            return False
        thread.join(left)
    return True
