"""Slow clients and connection floods: what `mofql serve` puts around uvicorn.

- `SlowClientProtocol`: uvicorn's HTTP/1.1 protocol (h11) with a deadline on each request's
  headers and on its declared body (uvicorn has only the keep-alive timeout, which stops
  as soon as a byte arrives: a client that sends half its headers held the connection
  forever), and the connection cap: a request on a connection opened past
  `MOFQL_MAX_CONNECTIONS` is answered 503 as a problem document (uvicorn's
  `limit_concurrency` answers plain text, and counts a slow client's connection for as long
  as it stays open).
- `connection_limits`: the open-file budget those limits fit in. The soft limit is raised
  to the hard one; the service's own files (counted at start), its database connections
  and the accept queue are set aside; a connection past what is left is closed at once,
  unanswered, so that `accept()` never runs out of descriptors (asyncio then logs one
  traceback per queued connection, a thousand a second; 75 MB of log in 15 s, measured).
- `QuietRepeats`: a logging filter that lets one of identical records through per interval
  and counts the others, so that no loop can flood the log.
"""

from __future__ import annotations

import asyncio
import functools
import json
import logging
import os
import resource
import threading
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import h11
from starlette.types import Receive, Scope, Send
from uvicorn.protocols.http.h11_impl import H11Protocol

from server.problems import MEDIA_TYPE, Problem, send_raw
from server.settings import Settings

log = logging.getLogger("server")

DEFAULT_MAX_CONNECTIONS = 1000
MOST_BACKLOG = 128  # connections the kernel queues unaccepted (uvicorn's default: 2048)
# files beside those open at start: the database's connections (SQLAlchemy's pool of 5 + 10
# overflow, three files each on SQLite: the database, its WAL and its shared memory) and
# room for the files a request opens
DATABASE_FILES = 15 * 3 + 64
# a connection past the cap gets this long, at most, to send its headers and hear its 503
REFUSED_HEADER_SECONDS = 1.0


@dataclass(frozen=True)
class ConnectionLimits:
    header_seconds: float
    body_seconds: float
    served: int  # connections served at once; a request on one more is answered 503
    most_open: int  # connections open at once; one more is closed unanswered
    backlog: int
    open_files: int  # the process's (soft) open-file limit


def _open_now() -> int:
    for directory in ("/proc/self/fd", "/dev/fd"):
        try:
            return len(os.listdir(directory))
        except OSError:
            continue
    return 64


def connection_limits(settings: Settings) -> ConnectionLimits:
    """Raise the soft open-file limit to the hard one, then fit the connections in it:
    ValueError (one line, naming the setting and the limit) if `MOFQL_MAX_CONNECTIONS` does
    not fit. Called before the workers start, which it counts with the figure processes."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    wanted = hard if hard != resource.RLIM_INFINITY else 1 << 20
    if soft == resource.RLIM_INFINITY or soft < wanted:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (wanted, hard))
            soft = wanted
        except (ValueError, OSError):
            pass  # keep the soft limit there is
    # the workers and the figure processes start later: their pipes and each one's sentinel
    own = _open_now() + DATABASE_FILES + 8 + 2 * (settings.workers + settings.figure_processes)
    spare = max(0, soft - own)
    backlog = max(1, min(MOST_BACKLOG, spare // 8))
    # one burst of accepts (up to the backlog) may be open before any of them is closed,
    # and as many again waiting to be closed
    most_open = spare - 2 * backlog
    if settings.max_connections is None:
        served = min(DEFAULT_MAX_CONNECTIONS, most_open * 3 // 4)
    elif settings.max_connections > most_open:
        raise ValueError(
            f"{settings.max_connections} connections do not fit in this process's open-file "
            f"limit ({soft}, `ulimit -n`): beside the service's own {own} files and the accept "
            f"queue's, {max(0, most_open)} fit; lower it or raise the limit"
        )
    else:
        served = settings.max_connections
    if served < 1:
        raise ValueError(
            f"this process's open-file limit ({soft}, `ulimit -n`) leaves no room for "
            f"connections beside the service's own {own} files; raise it"
        )
    return ConnectionLimits(
        settings.header_timeout_seconds,
        settings.body_timeout_seconds,
        served,
        most_open,
        backlog,
        soft,
    )


def _problem_bytes(problem: Problem, path: str) -> bytes:
    """A whole answer, for a connection about to close (written outside h11's state: no
    request may have been read)."""
    body = json.dumps(problem.body(path)).encode()
    headers = {"content-type": MEDIA_TYPE, "content-length": str(len(body))}
    headers.update({name.lower(): value for name, value in (problem.headers or {}).items()})
    headers["connection"] = "close"
    head = f"HTTP/1.1 {problem.status} {problem.title}\r\n" + "".join(
        f"{name}: {value}\r\n" for name, value in headers.items()
    )
    return head.encode() + b"\r\n" + body


class SlowClientProtocol(H11Protocol):
    """One connection of the API. Its deadlines, each of a request:

    - headers: within `header_seconds` of the connection's opening (its first request) or of
      the request's first byte (a later one, on a kept-alive connection); else a 408 problem
      document if part of a request came, and the connection is closed;
    - a declared body (`Content-Length` or chunked): within `body_seconds` of the headers;
      else 408 (if no answer has started) and the connection is closed.

    A connection opened while `served` others are open answers its request 503 and closes
    (its headers get `REFUSED_HEADER_SECONDS`); one opened while `most_open` are is closed
    at once. `limits` is set on a subclass (`protocol_class`)."""

    limits: ClassVar[ConnectionLimits]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._deadline: asyncio.TimerHandle | None = None
        self._awaiting: object = None  # h11.IDLE (headers), h11.SEND_BODY or None
        self._header_seconds = self.limits.header_seconds
        self._refusal: Problem | None = None  # the 503 of a connection past the cap

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        open_now = len(self.connections)
        if open_now > self.limits.most_open:
            log.warning(
                "a connection was closed unanswered: the open-file limit (%d) leaves room for "
                "%d connections",
                self.limits.open_files,
                self.limits.most_open,
            )
            self.transport.abort()
            return
        if open_now > self.limits.served:
            self._refusal = _over_capacity(self.limits.served)
            self.app = functools.partial(_refuse, self._refusal)
            self._header_seconds = min(self._header_seconds, REFUSED_HEADER_SECONDS)
        self._follow()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._follow()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # a request that came while this answer went out (pipelined) gets its deadline now;
        # an idle kept-alive connection is uvicorn's keep-alive timeout's
        if self.conn.their_state is not h11.IDLE or self.conn.trailing_data[0]:
            self._follow()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _follow(self) -> None:
        """Arm the deadline of what the connection now waits for from the client."""
        state = self.conn.their_state
        awaiting = state if state in (h11.IDLE, h11.SEND_BODY) else None
        if awaiting is self._awaiting:
            return
        self._disarm()
        self._awaiting = awaiting
        if awaiting is h11.IDLE:
            self._deadline = self.loop.call_later(self._header_seconds, self._late)
        elif awaiting is h11.SEND_BODY:
            self._deadline = self.loop.call_later(self.limits.body_seconds, self._late)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None
        self._awaiting = None

    def _late(self) -> None:
        awaiting, self._deadline, self._awaiting = self._awaiting, None, None
        if self.transport.is_closing():
            return
        cycle = self.cycle if awaiting is h11.SEND_BODY else None
        partial = awaiting is h11.SEND_BODY or bool(self.conn.trailing_data[0])
        if partial and (cycle is None or not cycle.response_started):
            path = cycle.scope["path"] if cycle is not None else ""
            self.transport.write(_problem_bytes(self._refusal or self._timeout(awaiting), path))
        if cycle is not None:  # the app reading the body hears that the client left
            cycle.disconnected = True
            cycle.message_event.set()
        self.transport.close()

    def _timeout(self, awaiting: object) -> Problem:
        what, setting, seconds = (
            ("headers", "MOFQL_HEADER_TIMEOUT_SECONDS", self._header_seconds)
            if awaiting is h11.IDLE
            else ("body", "MOFQL_BODY_TIMEOUT_SECONDS", self.limits.body_seconds)
        )
        return Problem(
            408,
            "Request Timeout",
            f"the request's {what} did not arrive within {seconds:g} s ({setting})",
            "urn:mofql:timeout",
        )


def _over_capacity(served: int) -> Problem:
    return Problem(
        503,
        "Service Unavailable",
        f"the service serves {served} connections at once (MOFQL_MAX_CONNECTIONS) and has "
        "as many open; try again shortly",
        "urn:mofql:busy",
        headers={"Connection": "close", "Retry-After": "1"},
    )


async def _refuse(problem: Problem, scope: Scope, receive: Receive, send: Send) -> None:
    """The app of a connection past the cap: its request is answered `problem`."""
    await send_raw(send, problem, scope["path"])


def protocol_class(limits: ConnectionLimits) -> type[SlowClientProtocol]:
    """The protocol uvicorn runs (`uvicorn.run(..., http=...)`), with these limits."""

    class Limited(SlowClientProtocol):
        pass

    Limited.limits = limits
    return Limited


class QuietRepeats(logging.Filter):
    """Of identical records (the same logger, level and message) let one through per
    `interval` seconds; the next after it says how many were held back meanwhile."""

    def __init__(self, interval: float = 10.0) -> None:
        super().__init__()
        self.interval = interval
        self._lock = threading.Lock()
        self._seen: dict[tuple[str, int, str], list[float]] = {}  # key: [last let through, held]

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        key = (record.name, record.levelno, message)
        now = time.monotonic()
        with self._lock:
            seen = self._seen.get(key)
            if seen is not None and now - seen[0] < self.interval:
                seen[1] += 1
                return False
            held = int(seen[1]) if seen is not None else 0
            if len(self._seen) >= 1024:  # forget what has not repeated lately
                self._seen = {k: v for k, v in self._seen.items() if now - v[0] < self.interval}
            self._seen[key] = [now, 0]
        if held:
            record.msg = f"{message} (and {held} more like it before, not logged)"
            record.args = ()
        return True
