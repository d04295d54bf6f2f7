"""Several cameras at once: one merged stream, and live modality switching.

Paper §III-A chooses the modality once, from the brightness B of the RGB camera's
initial detection frame. A robot on patrol sees the light change, so beyond the paper
``ModalitySwitcher`` keeps reading B from the probe camera (RGB when present) every few
seconds and switches with hysteresis (``rrmon.modality.switch_modality``): a light
switched off mid-session moves SPOT from RGB to NIR without a restart. Each switch is
logged and kept in ``switches``.

``MultiSource`` merges the cameras into one stream of ``(modality, item)`` pairs, where
an item is a ``Frame`` or a ``SourceEvent``. Recordings are merged in timestamp order
(deterministic, no threads); live sources each get a reader thread so one camera that
blocks or reconnects never holds up the others.
"""

from __future__ import annotations

import heapq
import logging
import queue
import threading
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass

from rrmon.config import Modality, Profile
from rrmon.errors import UsageError
from rrmon.frames import Frame
from rrmon.modality import ModalityChoice, switch_modality
from rrmon.sources import Source, SourceEvent, is_live

log = logging.getLogger(__name__)

PROBE_ORDER = (Modality.RGB, Modality.LOWLIGHT, Modality.NIR, Modality.THERMAL)
Item = tuple[Modality, Frame | SourceEvent]
_END = object()


def probe_modality(available: Collection[Modality]) -> Modality:
    """The camera whose brightness decides (paper §III-A: the RGB camera when present)."""
    return next(m for m in PROBE_ORDER if m in available)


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
                self._queue.put(item, timeout=0.2)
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
            thread = threading.Thread(target=self._read, args=(m, src), daemon=True)
            thread.name = f"rrmon-read-{m}"
            thread.start()
            self._threads.append(thread)
        running = len(self._threads)
        try:
            while running:
                try:
                    item = self._queue.get(timeout=0.5)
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
        """Stop the reader threads (each closes its source)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads.clear()


@dataclass(frozen=True, slots=True)
class Switch:
    """One live modality switch, for the log and the report."""

    t: float
    source: Modality
    target: Modality
    brightness: float
    reason: str

    def to_dict(self) -> dict[str, object]:
        """JSON-ready fields."""
        return {
            "t_s": round(self.t, 3),
            "from": str(self.source),
            "to": str(self.target),
            "brightness": round(self.brightness, 2),
            "reason": self.reason,
        }


class ModalitySwitcher:
    """Live re-selection from the probe camera's brightness (beyond paper §III-A).

    Every ``every_s`` seconds of the probe camera's clock its frame brightness is checked
    with ``switch_modality`` (hysteresis of ``selection.hysteresis`` levels); a switch
    happens once ``confirm`` checks in a row agree on the same new camera, so a person
    walking past the lens does not flip cameras.
    """

    def __init__(
        self,
        profile: Profile,
        available: Collection[Modality],
        current: Modality,
        every_s: float = 2.0,
        confirm: int = 2,
    ) -> None:
        self.profile = profile
        self.available = tuple(available)
        self.probe = probe_modality(self.available)
        self.current = current
        self.every_s, self.confirm = every_s, confirm
        self.switches: list[Switch] = []
        self._next_t: float | None = None
        self._candidate: Modality | None = None
        self._streak = 0

    def observe(self, modality: Modality, frame: Frame, t: float) -> Switch | None:
        """Check a frame (``t`` in session seconds); returns the switch when one happens."""
        if modality != self.probe or (self._next_t is not None and t < self._next_t):
            return None
        self._next_t = t + self.every_s
        b = frame.brightness()
        choice: ModalityChoice | None = switch_modality(
            self.current, b, self.profile, self.available
        )
        if choice is None:
            self._candidate, self._streak = None, 0
            return None
        if choice.modality != self._candidate:
            self._candidate, self._streak = choice.modality, 0
        self._streak += 1
        if self._streak < self.confirm:
            return None
        switch = Switch(t, self.current, choice.modality, b, choice.reason)
        log.info("t=%.1f s: modality %s → %s (B=%.1f)", t, switch.source, switch.target, b)
        self.switches.append(switch)
        self.current, self._candidate, self._streak = choice.modality, None, 0
        return switch
