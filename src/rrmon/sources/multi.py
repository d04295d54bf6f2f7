"""Several cameras at once: one merged stream of their frames, and replay pacing.

Which camera is analysed is ``rrmon.modality``'s decision. ``MultiSource`` merges the
cameras into one stream of ``(modality, item)`` pairs, where an item is a ``Frame`` or a
``SourceEvent``. Recordings are merged in timestamp order (deterministic, no threads);
live sources each get a reader thread so one camera that blocks or reconnects never
holds up the others. The consumer waits for the next item in slices of
``rrmon.workers.POLL_S``, so Ctrl-C is seen while every camera is reconnecting, and
``close`` closes the live sources (which ends a camera's reconnect back-off) before it
waits for their readers. ``Pacer`` releases a recording at its own pace (``--realtime``).

**Keeping up** (issue 34). A live camera does not wait for its reader: a frame the
analysis cannot take in time is lost either way, and waiting for it only makes every
later result late. So where the analysis falls behind a source that captures as things
happen (``realtime``: a camera, a ROS 2 topic) or a ``--realtime`` replay, rrmon drops
frames rather than falling behind: a frame that has waited more than ``MAX_LAG_S`` since
its source gave it is dropped unanalysed (a source's events are never dropped). A live
source that is not ``realtime`` (one that delivers as fast as it is read) is waited for,
as before. The windows resample their samples onto a uniform
grid (``rrmon.signal.filtering.resample_uniform``), so a dropped frame costs a sample,
not a rate; only a gap longer than ``window.max_gap_s`` rejects a window (``frame_gap``).
Each source's count is in ``dropped`` and said in ``warnings``.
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
# the most a live frame may wait for the analysis: a few detections' worth of work (the
# pose model's slowest inference on a small CPU, a window's analysis) without a drop, and
# no result ever more than this late
MAX_LAG_S = 1.0


def behind_warnings(name: str, dropped: Mapping[Modality, int]) -> list[str]:
    """What ``dropped`` frames per camera say in a report's warnings."""
    return [
        f"{name}: processing fell behind; {n} frame(s) of {m} dropped to keep up "
        f"(frames more than {MAX_LAG_S:g} s late)"
        for m, n in dropped.items()
        if n
    ]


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
        self.dropped: dict[Modality, int] = dict.fromkeys(self.sources, 0)
        self._clock: Callable[[], float] = time.monotonic

    @property
    def warnings(self) -> list[str]:
        """Frames dropped because the analysis was behind a live source (module doc)."""
        return behind_warnings(self.name, self.dropped)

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
        realtime = bool(getattr(source, "realtime", False))
        frames = iter(source)
        try:
            for frame in frames:
                # a realtime source's frame carries when it came, to be dropped if late
                self._put((modality, frame, self._clock()) if realtime else (modality, frame))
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
                elif _is_frame(item):
                    modality, frame, arrived = item
                    if self._clock() - arrived > MAX_LAG_S:
                        self.dropped[modality] += 1  # too late to be worth analysing
                        continue
                    yield modality, frame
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


def _is_frame(item: object) -> bool:
    return isinstance(item, tuple) and len(item) == 3


class Pacer:
    """Recorded frames released at their own pace (``--realtime``): frame t at wall t, as
    a live camera would give them; a frame more than ``MAX_LAG_S`` past its time is
    dropped, as a live source's would be (module doc), and counted in ``dropped``."""

    def __init__(
        self,
        stream: Iterable[Item],
        name: str = "replay",
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.stream, self.name, self.clock, self.sleep = stream, name, clock, sleep
        self.dropped: dict[Modality, int] = {}

    @property
    def warnings(self) -> list[str]:
        """Frames dropped because the analysis was behind the replay's pace."""
        return behind_warnings(self.name, self.dropped)

    def __iter__(self) -> Iterator[Item]:
        origin: tuple[float, float] | None = None
        for modality, item in self.stream:
            if isinstance(item, SourceEvent):
                yield modality, item
                continue
            if origin is None:
                origin = (self.clock(), item.t)
            delay = (item.t - origin[1]) - (self.clock() - origin[0])
            if delay < -MAX_LAG_S:
                self.dropped[modality] = self.dropped.get(modality, 0) + 1
                continue
            if delay > 0:
                self.sleep(delay)
            yield modality, item
