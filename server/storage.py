"""Storage faults: the database's disk full, failing or read-only, its file deleted or
replaced, or the database server unreachable.

A storage fault is not a job's fault, so it does not count against the job's attempts
(`MOFQL_MAX_ATTEMPTS`): a worker that meets one hands its job back to the queue uncounted
and claims nothing until its `Gate` opens again; the API answers a request that meets one
with a 503 problem document; /readyz says what is wrong. The one check before any fault
(SQLite only: a database server's disk cannot be seen from here) is the database file's
filesystem: mounted read-only, or with less than `MOFQL_MIN_FREE_DISK_BYTES` free, the
queue pauses before a write fails, and goes on by itself once there is room again.
"""

from __future__ import annotations

import errno
import logging
import os
import sqlite3
import time
from collections.abc import Callable

import sqlalchemy.exc

from server.db import DatabaseGone, sqlite_file
from server.settings import Settings

log = logging.getLogger("server.storage")

# SQLite's primary result codes (the low byte of an extended one) that are the storage's
_SQLITE = {
    8: "the database is read-only",  # SQLITE_READONLY
    10: "the database's disk failed to read or write",  # SQLITE_IOERR
    13: "the database's disk is full",  # SQLITE_FULL
    14: "the database file cannot be opened",  # SQLITE_CANTOPEN
}
# PostgreSQL's SQLSTATEs (classes by their first two characters) that are the storage's
# or the server's, not the statement's
_POSTGRES = {
    "53": "the database server is out of a resource (disk, memory or connections)",
    "58": "the database server's system failed (I/O)",
    "57": "the database server is shutting down or not accepting connections",
    "08": "the connection to the database server failed",
    "25006": "the database is read-only",
}
_OS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is used up",
    errno.EIO: "the disk failed to read or write",
    errno.EROFS: "the filesystem is read-only",
}


def fault(error: BaseException) -> str | None:
    """What is wrong with the storage, when `error` is a storage fault (else None)."""
    if isinstance(error, DatabaseGone):
        return str(error)
    if isinstance(error, OSError) and error.errno in _OS:
        return f"{_OS[error.errno]} ({error.strerror})"
    if not isinstance(error, sqlalchemy.exc.DBAPIError) or error.orig is None:
        return None
    orig = error.orig
    message = str(orig).strip().splitlines()[0] if str(orig).strip() else type(orig).__name__
    if isinstance(orig, sqlite3.Error):
        code = getattr(orig, "sqlite_errorcode", None)
        what = None if code is None else _SQLITE.get(code & 0xFF)
        return None if what is None else f"{what} ({message})"
    state = getattr(orig, "sqlstate", None)
    if state is None:  # a driver's error without a statement's state: no connection
        if isinstance(error, sqlalchemy.exc.OperationalError):
            return f"the database server cannot be reached ({message})"
        return None
    what = _POSTGRES.get(state) or _POSTGRES.get(state[:2])
    return None if what is None else f"{what} ({message})"


_seen: dict[str, float] = {}  # each reason a request met: when last
_logged: dict[str, float] = {}  # and when last logged


def say(reason: str, every: float = 60.0) -> None:
    """Note a storage fault a request met (for `recent`), logged once a minute for each
    reason however many requests meet it."""
    now = time.monotonic()
    _seen[reason] = now
    if now - _logged.get(reason, -every) >= every:
        _logged[reason] = now
        log.error("storage fault: %s", reason)


def recent(within: float = 30.0) -> str | None:
    """The storage fault a request of this process met last, if within `within` seconds."""
    if not _seen:
        return None
    reason, when = max(_seen.items(), key=lambda item: item[1])
    age = time.monotonic() - when
    return f"{reason} (met {age:.0f} s ago)" if age <= within else None


def room_problem(settings: Settings) -> str | None:
    """Why a SQLite database cannot take writes now, as far as it can be seen without
    writing, or None: its filesystem is mounted read-only, or has less than
    `min_free_disk_bytes` free (for an unprivileged user). None for another database."""
    path = sqlite_file(settings.database_url)
    if path is None:
        return None
    try:
        stat = os.statvfs(path.parent)
    except OSError as error:
        return f"cannot read the filesystem of {path} ({error.strerror})"
    if stat.f_flag & os.ST_RDONLY:
        return f"the filesystem of {path} is mounted read-only"
    free = stat.f_bavail * stat.f_frsize
    if free >= settings.min_free_disk_bytes:
        return None
    return (
        f"{free / 2**20:.1f} MiB free on the filesystem of {path}, below "
        f"MOFQL_MIN_FREE_DISK_BYTES ({settings.min_free_disk_bytes / 2**20:.0f} MiB)"
    )


def problem(settings: Settings) -> str | None:
    """What /readyz says of the storage: on SQLite what `room_problem` sees; on a database
    server, whose disk cannot be seen from here, the last fault a request of this process
    met, for 30 s."""
    if sqlite_file(settings.database_url) is not None:
        return room_problem(settings)
    return recent()


class Gate:
    """Whether a worker may claim a job: not while `room_problem` says so, nor for a
    while after a storage fault (`pause`: 1 s, doubling with every fault in a row up to
    `MAX_PAUSE`, since a database server's disk cannot be measured from here; `clear` once
    a job ran without one). Logs when the queue pauses and when it goes on, once each."""

    MAX_PAUSE = 30.0

    def __init__(self, settings: Settings, clock: Callable[[], float] = time.monotonic) -> None:
        self.settings, self.clock = settings, clock
        self.reason: str | None = None  # what paused it, while paused
        self._until = 0.0
        self._pause = 1.0
        self._said: str | None = None

    def pause(self, reason: str) -> None:
        self.reason, self._until = reason, self.clock() + self._pause
        self._pause = min(2 * self._pause, self.MAX_PAUSE)
        self._say(reason)

    def clear(self) -> None:
        self._pause = 1.0

    def closed(self) -> str | None:
        """Why no job may be claimed now, or None."""
        why = room_problem(self.settings)
        if why is None and self.clock() < self._until:
            why = self.reason
        if why is None and self._said is not None:
            log.warning("the queue goes on")
        self._say(why)
        return why

    def _say(self, why: str | None) -> None:
        if why is not None and why != self._said:
            log.warning("the queue is paused: %s", why)
        self._said = why
