"""The board's cards, kept from the monitor's records (a sink; thread-safe).

A card says what the report says, by the same rules on the same values: the breathing
verdict of ``rrmon.breathing.aggregate.verdict_of`` (an apnea going on, else the last
judged of the last windows), START's hint (``rrmon.triage.start.triage_hint``) on that
verdict and the minute's rate, and the distress the monitor computed. An apnea or
hypopnea is one line, updated as it deepens or ends (events are kept by their id).
Beside the rate, the heart rate of the last 10 s (``hr_10s_bpm``, issue 32): the last
measured one with the moment it was measured (``hr_assessed_unix``: its last window's
end on the wall clock; the page shows its age), and, where the latest update has none,
why (``hr_reason``). A rate never measured is never shown.

The board is an output: a record or an image it cannot take is a warning
(``warnings``), never an error that ends the monitor.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from rrmon.breathing.aggregate import VERDICT_WINDOWS, verdict_of
from rrmon.breathing.presence import UNKNOWN
from rrmon.frames import Box
from rrmon.sinks import Record
from rrmon.triage.casualty import SINGLE_SUBJECT_ID
from rrmon.triage.start import triage_hint

log = logging.getLogger(__name__)

TREND_S = 30.0  # the trend compares the minute's rate with the one this long before
TREND_BPM = 2.0  # a change smaller than this is "steady"
THUMB_EVERY_S = 2.0  # session seconds between thumbnails
THUMB_WIDTH = 160  # pixels
EVENTS_KEPT = 5  # events shown per casualty


def trend(history: deque[tuple[float, float]], t_s: float, rr: float | None) -> str | None:
    """``rising``, ``falling`` or ``steady``: ``rr`` against the rate ``TREND_S`` before.

    Examples
    --------
    >>> h = deque([(30.0, 14.0), (35.0, 14.5), (60.0, 18.0)])
    >>> trend(h, 60.0, 18.0), trend(h, 60.0, 15.0), trend(h, 40.0, 15.0)
    ('rising', 'steady', None)
    """
    if rr is None:
        return None
    past = [r for t, r in history if t <= t_s - TREND_S]
    if not past:
        return None
    change = rr - past[-1]
    return "rising" if change >= TREND_BPM else "falling" if change <= -TREND_BPM else "steady"


class CasualtyBoard:
    """Every casualty's card (``cards``, by casualty id), and a version that grows with
    each change.

    ``ids`` maps a person's id in the session to the casualty id shown (the one the
    casualty reports carry: ``rrmon.sinks.outbox.MissionIds``); None: the session's.
    """

    def __init__(self, ids: Callable[[int], int] | None = None) -> None:
        self._lock = threading.Lock()
        self.version = 0
        self.ids = ids
        self.cards: dict[int, dict[str, Any]] = {}
        self.thumbs: dict[int, bytes] = {}
        self.warnings: list[str] = []
        self._history: dict[int, deque[tuple[float, float]]] = {}
        self._breathing: dict[int, deque[str]] = {}  # the last windows' own verdicts
        self._apneas: dict[int, dict[Any, bool]] = {}  # event id -> still going on
        self._events: dict[int, dict[Any, str]] = {}  # event id -> its line, by onset
        self._boxes: dict[int | None, Box] = {}
        self._last_thumb: float | None = None
        self.closing = False

    def _warn(self, what: str, exc: BaseException) -> None:
        text = f"casualty board: {what} failed ({type(exc).__name__}: {exc}); the board goes on"
        if text not in self.warnings:
            self.warnings.append(text)
            log.warning(text)

    def _id(self, pid: int) -> int:
        return self.ids(pid) if self.ids is not None else pid

    def _card(self, cid: int) -> dict[str, Any]:
        return self.cards.setdefault(
            cid,
            {
                "id": cid,
                "rr_60s_bpm": None,
                "rr_60s_ci_bpm": None,
                "measured_fraction": None,
                "trend": None,
                "breathing": "unknown",
                "respiratory_distress": None,
                "triage": triage_hint("unknown", None),
                "status": None,
                "events": [],
                "t_s": None,
                "assessed_unix": None,
                "hr_10s_bpm": None,
                "hr_reason": None,
                "hr_assessed_unix": None,
                "thumb": 0,
            },
        )

    def emit(self, record: Record) -> None:
        kind = record.get("kind")
        if kind != "window" and not (kind == "event" and "breathing_event" in record):
            return  # source events and switches are no casualty's
        try:
            cid = self._id(record.get("person_id", SINGLE_SUBJECT_ID))
            with self._lock:
                card = self._card(cid)
                if kind == "window":
                    self._window(cid, card, record)
                else:
                    self._event(cid, card, record)
                self.version += 1
        except Exception as exc:  # an output: the monitor goes on whatever a record holds
            self._warn("taking an update", exc)

    def _event(self, cid: int, card: dict[str, Any], record: Record) -> None:
        """An apnea or hypopnea confirmed, deepened or ended: its one line, updated."""
        ev = record["breathing_event"]
        key = ev.get("id", len(self._events.get(cid, {})))
        lines = self._events.setdefault(cid, {})
        lines[key] = record["detail"]
        while len(lines) > EVENTS_KEPT:
            del lines[next(iter(lines))]
        if ev.get("type") == "apnea" or key in self._apneas.get(cid, {}):
            self._apneas.setdefault(cid, {})[key] = ev.get("end_s") is None
        card["events"] = list(lines.values())
        self._verdict(cid, card)

    def _verdict(self, cid: int, card: dict[str, Any], record: Record | None = None) -> None:
        """The card's breathing and START hint: as the update gives them
        (``breathing_verdict``, ``triage``), else by the same rules as the report's."""
        if record is not None and "breathing_verdict" in record:  # computed once, upstream
            breathing = record["breathing_verdict"]
            hint = record.get("triage") or triage_hint(breathing, card["rr_60s_bpm"])
            card.update(breathing=breathing, triage=hint)
            return
        ongoing = any(self._apneas.get(cid, {}).values())
        breathing = verdict_of(list(self._breathing.get(cid, ())), ongoing)
        card.update(breathing=breathing, triage=triage_hint(breathing, card["rr_60s_bpm"]))

    def _window(self, cid: int, card: dict[str, Any], record: Record) -> None:
        rr = record.get("rr_60s_bpm")
        t = float(record["t_s"])
        history = self._history.setdefault(cid, deque())
        if rr is not None:
            history.append((t, rr))
        while history and history[0][0] < t - 2 * TREND_S:
            history.popleft()
        own = self._breathing.setdefault(cid, deque(maxlen=VERDICT_WINDOWS))
        own.append(record.get("breathing", UNKNOWN))
        minute = record.get("rr_60s") or {}
        card.update(
            rr_60s_bpm=rr,
            rr_60s_ci_bpm=record.get("rr_60s_ci_bpm"),
            measured_fraction=minute.get("measured_fraction"),
            trend=trend(history, t, rr),
            respiratory_distress=record.get("respiratory_distress"),
            status=record.get("status"),
            t_s=t,
        )
        self._verdict(cid, card, record)
        now = time.time()
        if rr is not None or record.get("respiratory_distress") is not None:
            card["assessed_unix"] = now
        self._heart(card, record, t, now)

    @staticmethod
    def _heart(card: dict[str, Any], record: Record, t: float, now: float) -> None:
        """The card's heart rate after ``record`` (module doc)."""
        if "hr_status" not in record:
            return  # heart rate off: the card says nothing of it
        hr = record.get("hr_10s_bpm")
        card["hr_reason"] = record.get("hr_reason") if hr is None else None
        if hr is None:
            if card["hr_reason"] is None:
                card["hr_reason"] = "not in the last 10 s"
            return
        end = record.get("hr_end_s")
        ago = max(0.0, t - float(end)) if end is not None else 0.0
        card.update(hr_10s_bpm=hr, hr_assessed_unix=now - ago)

    def wants_image(self, t_s: float) -> bool:
        return self._last_thumb is None or t_s - self._last_thumb >= THUMB_EVERY_S

    def regions(self, t_s: float, boxes: dict[int | None, Box]) -> None:
        self._boxes = dict(boxes)

    def image(self, t_s: float, rgb: np.ndarray) -> bool:
        """Cut each casualty's thumbnail from the (already blurred) overlay ``rgb``."""
        self._last_thumb = t_s
        try:
            return self._thumbs(rgb)
        except Exception as exc:  # an output: no thumbnail this time, the monitor goes on
            self._warn("cutting a thumbnail", exc)
            return False

    def _thumbs(self, rgb: np.ndarray) -> bool:
        import cv2

        h, w = rgb.shape[:2]
        new: dict[int, bytes] = {}
        for pid, (x0, y0, x1, y1) in self._boxes.items():
            mx, my = (x1 - x0) // 2, (y1 - y0) // 2
            crop = rgb[max(0, y0 - my) : min(h, y1 + my), max(0, x0 - mx) : min(w, x1 + mx)]
            if crop.size == 0:
                continue
            scale = THUMB_WIDTH / crop.shape[1]
            small = cv2.resize(crop, (THUMB_WIDTH, max(1, round(crop.shape[0] * scale))))
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
            if ok:
                new[self._id(SINGLE_SUBJECT_ID if pid is None else pid)] = jpg.tobytes()
        with self._lock:
            for cid, data in new.items():
                self.thumbs[cid] = data
                card = self._card(cid)
                card["thumb"] += 1
            if new:
                self.version += 1
        return bool(new)

    def snapshot(self) -> tuple[int, dict[str, Any]]:
        """(version, the page's data): every card, by id, and the server's clock."""
        with self._lock:
            cards = [dict(c) for _, c in sorted(self.cards.items())]
            return self.version, {"server_unix": time.time(), "casualties": cards}

    def thumb(self, cid: int) -> bytes | None:
        with self._lock:
            return self.thumbs.get(cid)

    def close(self) -> None:
        self.closing = True
