"""The on-disk state of casualty reports: the HTTP outbox and the mission's ids.

``Outbox`` keeps the reports ``rrmon.sinks.http.HttpDelivery`` has not had acknowledged
yet, one file each, with a ledger of those that were (``sent.log``), so a report survives
a restart of rrmon; by default one per URL under ``$XDG_STATE_HOME/rrmon/outbox``
(``default_outbox``), each with the URL it is for (``url``). A session told of a new URL
(a typo fixed) would leave the old URL's reports unsent without a word:
``stranded_outboxes`` finds them, for the session to say so.

``MissionIds`` numbers casualties across the sessions of a mission (``casualty_ids`` under
``$XDG_STATE_HOME/rrmon``): each person a session reports gets the next free id, so two
sessions never report different people under one id.
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import os
import re
import tempfile
import threading
from pathlib import Path
from typing import Any

from rrmon.errors import UsageError
from rrmon.outputs.atomic import atomic_write_text

log = logging.getLogger(__name__)

NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT})  # a full disk: a warning, not a refusal
_KEY = re.compile(r"(\d+)-[0-9a-f]{16}")  # an outbox report's name (its idempotency key)


def _why(exc: BaseException) -> str:
    """An exception in a few words: its ``strerror`` or its text."""
    return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__


def _key_of(item: str | Path) -> str:
    return item.stem if isinstance(item, Path) else item


class Outbox:
    """Reports not yet acknowledged: one file each in ``folder``, oldest first.

    ``put`` writes ``<sequence>-<digest>.json`` atomically; the name is the report's
    idempotency key. ``done`` appends the key to ``sent.log`` (flushed to disk) before
    it removes the file, so a restart never re-sends an acknowledged report. Files of
    other names are not the outbox's and are left alone.

    A folder that cannot be created, read or written is a ``UsageError`` (exit 2) when
    the outbox opens. Once open, a write that fails (a full disk) is a warning
    (``error``): a report the disk will not take is kept in memory (``waiting`` lists
    it, ``read`` gives it) and ``persist`` tries the disk again at the end.
    """

    LEDGER = "sent.log"
    URL = "url"  # the URL its reports are for (``claim``): the folder's name is a digest

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.error: str | None = None
        self._lock = threading.Lock()
        self._unsaved: dict[str, str] = {}  # key -> text the disk would not take
        self._gone: set[str] = set()  # keys done or set aside whose file could not go
        ledger = self.folder / self.LEDGER
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            sent = ledger.read_text(encoding="utf-8").split() if ledger.is_file() else []
            self._probe()
            acked = set(sent)
            for p in self.pending():
                if p.stem in acked:  # acknowledged, then rrmon stopped before removing it
                    p.unlink()
        except OSError as exc:
            raise UsageError(f"report outbox {self.folder}: {_why(exc)}") from None
        except UnicodeDecodeError:
            raise UsageError(f"report outbox {self.folder}: {ledger.name} is not text") from None
        keys = [p.stem for p in self.pending()] + [k for k in sent[-1:] if _KEY.fullmatch(k)]
        self._seq = max((int(k.split("-")[0]) for k in keys), default=0)
        if len(sent) > 1:
            try:  # keep only the last key, for _seq
                atomic_write_text(ledger, "".join(f"{k}\n" for k in sent[-1:]))
            except OSError as exc:
                self._failed("compacting its ledger", exc)

    def claim(self, url: str) -> None:
        """Record that this outbox's reports go to ``url`` (the last URL it served). A
        disk that will not take it is no concern: only ``stranded_outboxes`` reads it."""
        path = self.folder / self.URL
        with self._lock:
            try:
                if recorded_url(self.folder) != url:
                    atomic_write_text(path, url + "\n")
            except OSError as exc:
                log.debug("report outbox %s: recording its URL failed (%s)", self.folder, exc)

    def _probe(self) -> None:
        """Raise the ``OSError`` of a folder rrmon cannot write in (read-only, no
        permission); a full disk passes (``put`` keeps reports in memory then)."""
        try:
            fd, tmp = tempfile.mkstemp(prefix=".rrmon-probe-", dir=self.folder)
        except OSError as exc:
            if exc.errno in NO_ROOM:
                self._failed("writing", exc)
                return
            raise
        os.close(fd)
        os.unlink(tmp)

    def _failed(self, what: str, exc: OSError) -> None:
        """A write that failed: a warning (the first one is kept in ``error``)."""
        text = (
            f"report outbox {self.folder}: {what} failed ({_why(exc)}); reports the disk "
            "does not take are kept in memory and sent, and are lost only if rrmon stops "
            "before the endpoint takes them"
        )
        if self.error is None:
            self.error = text
            log.warning(text)

    def put(self, report: dict[str, Any]) -> str:
        """Keep ``report`` (a draft: ``HttpDelivery`` finishes it at each try) until
        ``done``; returns its key. On a disk that will not take it, in memory."""
        text = json.dumps(report, sort_keys=True, separators=(",", ":"), allow_nan=False)
        with self._lock:
            self._seq += 1
            key = f"{self._seq:010d}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"
            try:
                atomic_write_text(self.folder / f"{key}.json", text)
            except OSError as exc:
                self._unsaved[key] = text
                self._failed("writing a report", exc)
        return key

    def pending(self) -> list[Path]:
        """The reports waiting on disk, oldest first (temporary files of ``put`` and
        files of other names excluded)."""
        try:
            found = [p for p in self.folder.glob("[0-9]*.json") if _KEY.fullmatch(p.stem)]
        except OSError:
            return []
        return sorted(p for p in found if p.stem not in self._gone)

    def waiting(self) -> list[str]:
        """The keys of every report waiting, on disk or in memory, oldest first."""
        with self._lock:
            unsaved = set(self._unsaved)
        return sorted({p.stem for p in self.pending()} | unsaved)

    @property
    def unsaved(self) -> int:
        """Reports held only in memory."""
        return len(self._unsaved)

    def read(self, key: str) -> bytes | None:
        """The stored draft of ``key``; None when it is gone (another sender took it)."""
        with self._lock:
            text = self._unsaved.get(key)
        if text is not None:
            return text.encode()
        try:
            return (self.folder / f"{key}.json").read_bytes()
        except FileNotFoundError:
            return None

    def done(self, item: str | Path) -> None:
        """The report ``item`` (a key, or its file) was acknowledged: record it, then
        remove it. A disk that fails here is a warning; the report is never sent again in
        this session."""
        key = _key_of(item)
        with self._lock:
            self._gone.add(key)
            try:
                with open(self.folder / self.LEDGER, "a", encoding="utf-8") as fh:
                    fh.write(key + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                self._failed("recording a sent report in its ledger", exc)
            if self._unsaved.pop(key, None) is not None:
                return
            try:
                (self.folder / f"{key}.json").unlink(missing_ok=True)
            except OSError as exc:
                self._failed("removing a sent report", exc)
                return
            self._gone.discard(key)

    def reject(self, item: str | Path) -> Path:
        """The endpoint will never take ``item``: kept under ``rejected/``, not resent."""
        key = _key_of(item)
        target = self.folder / "rejected" / f"{key}.json"
        with self._lock:
            self._gone.add(key)
            text = self._unsaved.pop(key, None)
            try:
                target.parent.mkdir(exist_ok=True)
                if text is not None:
                    atomic_write_text(target, text)
                else:
                    os.replace(self.folder / f"{key}.json", target)
            except OSError as exc:
                self._failed("setting a refused report aside", exc)
                return target
            self._gone.discard(key)
        return target

    def persist(self) -> int:
        """Try the disk again for the reports held in memory; returns how many it still
        would not take (lost when this process ends)."""
        with self._lock:
            for key, text in list(self._unsaved.items()):
                try:
                    atomic_write_text(self.folder / f"{key}.json", text)
                except OSError:
                    continue
                del self._unsaved[key]
            return len(self._unsaved)


def state_folder() -> Path:
    """rrmon's state: ``$XDG_STATE_HOME/rrmon`` (``~/.local/state/rrmon``)."""
    state = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state")
    return state / "rrmon"


def default_outbox(url: str) -> Path:
    """Where the outbox of ``url`` lives unless ``--report-outbox`` says: one per URL
    under ``$XDG_STATE_HOME/rrmon/outbox`` (``~/.local/state``), so a restart finds it."""
    return state_folder() / "outbox" / hashlib.sha256(url.encode()).hexdigest()[:12]


def recorded_url(folder: Path) -> str | None:
    """The URL the outbox in ``folder`` was last used for (``Outbox.claim``); None where
    none was recorded (an outbox written before rrmon recorded it, or unreadable)."""
    try:
        return (folder / Outbox.URL).read_text(encoding="utf-8").strip() or None
    except (OSError, UnicodeDecodeError):
        return None


def unsent(folder: Path) -> int:
    """How many reports the outbox in ``folder`` holds unsent, read without opening it
    (``Outbox`` would tidy it): its report files, less those its ledger says were sent."""
    try:
        names = {p.stem for p in folder.glob("[0-9]*.json") if _KEY.fullmatch(p.stem)}
        ledger = folder / Outbox.LEDGER
        sent = set(ledger.read_text(encoding="utf-8").split()) if ledger.is_file() else set()
    except (OSError, UnicodeDecodeError):
        return 0
    return len(names - sent)


def stranded_outboxes(
    current: Path, root: Path | None = None
) -> list[tuple[Path, int, str | None]]:
    """The default outboxes (under ``root``, ``$XDG_STATE_HOME/rrmon/outbox``) other than
    ``current`` that hold unsent reports: (folder, how many, the URL they are for or None),
    by name. Their reports go nowhere until a session sends them (with
    ``--report-outbox FOLDER``) or someone removes the folder."""
    root = root if root is not None else state_folder() / "outbox"
    try:
        folders = [f for f in root.iterdir() if f.is_dir()]
        here = current.resolve()
    except OSError:
        return []
    found = []
    for folder in folders:
        n = unsent(folder)
        if n and folder.resolve() != here:
            found.append((folder, n, recorded_url(folder)))
    return sorted(found)


class MissionIds:
    """Casualty ids unique across the sessions of a mission (module doc).

    A session's people are numbered from 1 (and the single subject is 0) by the tracker;
    two sessions would report different people under one id, and an outbox replayed in
    the second would mix them up. Called with a session's person id, this returns that
    person's casualty id for the mission: the next number of a counter kept in ``path``
    (``casualty_ids`` in ``state_folder()`` by default; locked while it is counted, so
    sessions running side by side never take the same), the same for the rest of the
    session. A new mission starts from 1 when the file is removed. Where the counter
    cannot be written, the ids go on from this session's last one, with a warning
    (``error``): they may then repeat an earlier session's.
    """

    FILE = "casualty_ids"

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else state_folder() / self.FILE
        self.error: str | None = None
        self._ids: dict[int, int] = {}
        self._lock = threading.Lock()

    def reset(self) -> None:
        """Start a new mission: the next casualty is 1 (``--new-mission``). Where the
        counter cannot be removed, ``error`` says so and the ids go on."""
        with self._lock:
            self._ids.clear()
            try:
                self.path.unlink(missing_ok=True)
            except OSError as exc:
                self.error = (
                    f"casualty ids: the mission's counter {self.path} cannot be reset "
                    f"({_why(exc)}); ids go on from the last session's"
                )
                log.warning(self.error)

    @property
    def assigned(self) -> dict[int, int]:
        """This session's person ids and the casualty ids they were given."""
        with self._lock:
            return dict(self._ids)

    def __call__(self, person_id: int) -> int:
        with self._lock:
            if person_id not in self._ids:
                self._ids[person_id] = self._next()
            return self._ids[person_id]

    def _next(self) -> int:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a+", encoding="ascii") as fh:
                try:
                    import fcntl

                    fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
                except (ImportError, OSError):  # no locks here: one session at a time
                    pass
                fh.seek(0)
                text = fh.read().strip()
                last = int(text) if text.isdigit() else 0
                last = max(last, *self._ids.values(), 0)
                fh.seek(0)
                fh.truncate()
                fh.write(f"{last + 1}\n")
                fh.flush()
                os.fsync(fh.fileno())
            return last + 1
        except (OSError, UnicodeDecodeError) as exc:
            if self.error is None:
                self.error = (
                    f"casualty ids: the mission's counter {self.path} cannot be kept "
                    f"({_why(exc)}); ids may repeat those of an earlier session"
                )
                log.warning(self.error)
            return max(self._ids.values(), default=0) + 1
