"""Several cameras at once: one merged stream of their frames, and replay pacing.

Which camera is analysed is ``rrmon.modality``'s decision. ``MultiSource`` merges the
cameras into one stream of ``(modality, item)`` pairs, where an item is a ``Frame`` or a
``SourceEvent``. Recordings are merged in timestamp order (deterministic, no threads);
live sources each get a reader thread so one camera that blocks or reconnects never
holds up the others. The consumer waits for the next item in slices of
``rrmon.workers.POLL_S``, so Ctrl-C is seen while every camera is reconnecting, and
``close`` closes the live sources (which ends a camera's reconnect back-off) before it
waits for their readers. ``paced`` releases a recording at its own pace (``--realtime``).
"""

from __future__ import annotations

import heapq
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.frames import Frame
from rrmon.sources.base import Source, SourceEvent, is_live
from rrmon.workers import JOIN_S, POLL_S, join, start_worker

log = logging.getLogger(__name__)

Item = tuple[Modality, Frame | SourceEvent]
_END = object()


def _tagged(modality: Modality, source: Source) -> Iterator[tuple[Modality, Frame]]:
    for frame in source:
        yield modality, frame


class MultiSource:
    """The frames (and live events) of several sources, merged; see the module docstring."""

    def __init__(self, sources: Mapping[Modality, Source], queue_frames: int = 64) -> None:
        if not sources:
            raise UsageError("no input source")
        kinds = {is_live(s) for s in sources.values()}
        if len(kinds) > 1:
            raise UsageError("mix of live and recorded inputs: give all cameras or all files")
        self.sources = dict(sources)
        self.live = kinds == {True}
        self.name = " + ".join(f"{m}={s.name}" for m, s in self.sources.items())
        self._queue: queue.Queue = queue.Queue(maxsize=queue_frames * len(sources))
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def __iter__(self) -> Iterator[Item]:
        if not self.live:
            streams = [_tagged(m, src) for m, src in self.sources.items()]
            yield from heapq.merge(*streams, key=lambda item: item[1].t)
            return
        yield from self._arrivals()

    def _put(self, item: object) -> None:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=POLL_S)
                return
            except queue.Full:
                continue

    def _read(self, modality: Modality, source: Source) -> None:
        source.on_event = lambda ev: self._put((modality, ev))  # type: ignore[attr-defined]
        frames = iter(source)
        try:
            for frame in frames:
                self._put((modality, frame))
                if self._stop.is_set():
                    break
        except BaseException as exc:  # re-raised in the consuming thread
            self._put(exc)
        finally:
            frames.close()  # type: ignore[attr-defined]
            self._put(_END)

    def _arrivals(self) -> Iterator[Item]:
        for m, src in self.sources.items():
            self._threads.append(start_worker(self._read, m, src, name=f"rrmon-read-{m}"))
        running = len(self._threads)
        try:
            while running and not self._stop.is_set():
                try:
                    item = self._queue.get(timeout=POLL_S)
                except queue.Empty:
                    continue
                if item is _END:
                    running -= 1
                elif isinstance(item, BaseException):
                    raise item
                else:
                    yield item
        finally:
            self.close()

    def close(self) -> None:
        """Stop the reader threads: close the live sources (safe from any thread), then wait.

        Recordings are merged in the caller's thread and left to their owner.
        """
        self._stop.set()
        if self.live:
            for source in self.sources.values():
                close = getattr(source, "close", None)
                if close is not None:
                    close()
        for thread in self._threads:
            join(thread, JOIN_S)
        self._threads.clear()


def paced(
    stream: Iterable[Item],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Iterator[Item]:
    """Release recorded frames at their own pace (``--realtime``): frame t at wall t."""
    origin: tuple[float, float] | None = None
    for modality, item in stream:
        if isinstance(item, SourceEvent):
            yield modality, item
            continue
        if origin is None:
            origin = (clock(), item.t)
        delay = (item.t - origin[1]) - (clock() - origin[0])
        if delay > 0:
            sleep(delay)
        yield modality, item
