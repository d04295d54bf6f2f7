"""Which pipeline stage is running, and how long each has taken.

The engine enters stages (``decode``, ``pose``, ``signal``, ``windows``) through one
``StageTimer``; the report's ``timing`` comes from its totals and the telemetry sampler
reads ``current`` from its own thread to label each sample.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager


class StageTimer:
    """Accumulates wall time per stage; ``current`` names the innermost running stage."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self.current: str = "idle"
        self._started = time.perf_counter()

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the enclosed block as ``name``; nested stages restore the outer label."""
        outer = self.current
        self.current = name
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.totals[name] += time.perf_counter() - t0
            self.counts[name] += 1
            self.current = outer

    def add(self, name: str, seconds: float) -> None:
        """Record time measured elsewhere (e.g. decoding inside a source's iterator)."""
        self.totals[name] += seconds
        self.counts[name] += 1

    def summary(self) -> dict[str, float]:
        """Seconds per stage plus ``wall_s`` since the timer was made."""
        out = {f"{k}_s": round(v, 4) for k, v in sorted(self.totals.items())}
        out["wall_s"] = round(time.perf_counter() - self._started, 4)
        return out
