"""``--jsonl FILE``: every monitor record as one JSON object per line, flushed.

A write that fails (full disk, the file's folder removed) does not end the session: the
sink stops writing, remembers why in ``error``, and the monitor reports it at the end
(exit 5) after printing and writing the session's result.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TextIO

from rrmon.sinks import Record

log = logging.getLogger(__name__)


class JsonlSink:
    """One JSON object per line, flushed after each record (``--jsonl FILE``)."""

    option = "--jsonl"  # named in the error message

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: TextIO | None = self.path.open("w", encoding="utf-8")
        self.records = 0
        self.error: str | None = None

    def emit(self, record: Record) -> None:
        if self._fh is None:
            return
        try:
            self._fh.write(json.dumps(record, allow_nan=False) + "\n")
            self._fh.flush()
        except OSError as exc:
            self.error = (
                f"{self.option} {self.path}: writing stopped after {self.records} records "
                f"({exc.strerror or exc}); the later updates were not written"
            )
            log.warning(self.error)
            self.close()
            return
        self.records += 1

    def close(self) -> None:
        if self._fh is None:
            return
        fh, self._fh = self._fh, None
        try:
            fh.close()
        except OSError as exc:  # the last flush can fail too
            self.error = self.error or f"{self.option} {self.path}: {exc.strerror or exc}"
