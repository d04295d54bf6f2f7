"""Background threads that leave Ctrl-C to the main thread.

The kernel may deliver a signal to any thread that does not block it. Python runs its
handler (``KeyboardInterrupt``) in the main thread whichever thread received it, but a
system call interrupted in the receiving thread fails with EINTR there: ONNX Runtime
loading the pose model then reports "initialization failed", FFmpeg a read error. A worker
started here blocks SIGINT and SIGTERM, so they reach the main thread only.

Waiting for a worker (its next item, its end) is done in slices of ``POLL_S``: a main
thread blocked in one long wait does not run Python code, so a Ctrl-C delivered without
a signal (``_thread.interrupt_main``, a simulated one) would never be seen, and a worker
that ended without a word would be waited for for ever. ``next_item`` and ``join`` wait
that way.
"""

from __future__ import annotations

import queue
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

POLL_S = 0.2  # the longest a wait blocks without looking again
JOIN_S = 10.0  # how long closing waits for a worker to finish the step it is in


class WorkerGone(RuntimeError):
    """A worker thread ended without handing over the item its consumer waited for."""


def start_worker(target: Callable[..., Any], *args: Any, name: str) -> threading.Thread:
    """Start ``target(*args)`` on a daemon thread that does not receive SIGINT or SIGTERM."""

    def run() -> None:
        if hasattr(signal, "pthread_sigmask"):  # POSIX; elsewhere signals go to the main thread
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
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
