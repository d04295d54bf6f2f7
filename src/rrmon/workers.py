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
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals that end a run as Ctrl-C does."""

_received: list[int] = []  # the stop signals seen, in order (SIGINT is not recorded)


def _stop(signum: int, _frame: FrameType | None) -> None:
    _received.append(signum)
    raise KeyboardInterrupt


def install_stop_handlers() -> dict[int, Any]:
    """SIGTERM and SIGHUP raise ``KeyboardInterrupt`` as Ctrl-C does; returns the old ones.

    Only in the main thread (where Python runs signal handlers); elsewhere nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, _stop) for s in STOP_SIGNALS if s != signal.SIGINT}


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
