"""`GET /v1/events`: one server-sent-events stream of job changes for every client.

One task of the API process (`JobEvents`) polls the database every `interval` seconds
(0.5 s) while at least one client listens, and fans what changed out to every subscriber;
a client that listens costs a queue, not a query. A poll reads a few columns of the jobs
that can change (queued and running ones, and those that were unfinished at the previous
poll: the status index and the primary key, no scan of finished jobs), compares them with
what it saw last, and loads whole rows only for the jobs that changed. A deleted job is
found by counting the jobs: when the count is not what the poll expects, it reads the ids.

Each event is one SSE message:

    event: job
    id: 17
    data: {"type": "changed", "job": {...the job, as GET /v1/jobs/{id} answers it}}

    event: job
    id: 18
    data: {"type": "deleted", "job_id": "job_..."}

The stream opens with `event: ready` (`data: {"interval": 0.5}`) once the poll has seen
the jobs as they are after the client subscribed: a page loads the list after it and
applies every later event, so no change falls between the two. A comment line
`: keepalive` goes out every 15 s. The stream is authenticated like every /v1 route (the
middleware checks the `Authorization` header when it opens) and the token is checked again
every `RECHECK_SECONDS`: a token revoked or expired meanwhile ends the stream with
`event: unauthorized` and the 401 problem document as its data. A stream carries the
events of the jobs its token may see (`TokenIdentity.owns`: its own; an admin or read-only
token, or any request while auth is off, every job): the poll keeps each job's token.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import AsyncIterator, Iterable
from dataclasses import dataclass, field
from datetime import datetime
from typing import Annotated, Any, NamedTuple

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse

from server.auth import TokenIdentity, current_token
from server.db import Database
from server.jobs import repository
from server.jobs.service import to_read
from server.models import Job
from server.problems import Problem

log = logging.getLogger("server")

POLL_SECONDS = 0.5
KEEPALIVE_SECONDS = 15.0
RECHECK_SECONDS = 2.0
QUEUE_SIZE = 2000  # events a slow subscriber may fall behind before its stream is closed
_CHUNK = 500  # primary keys per IN (...) of a query

Signature = tuple[str, int, datetime, bool, int]


class JobEvent(NamedTuple):
    """One event of a poll (`data`, as the stream sends it) and the token of its job."""

    owner: int | None
    data: dict[str, Any]


@dataclass
class _Seen:
    """What a poll knows of every job: its signature by primary key, its id and token, and
    which were unfinished (these are read again at the next poll, to see them finish)."""

    signatures: dict[int, Signature] = field(default_factory=dict)
    ids: dict[int, str] = field(default_factory=dict)
    owners: dict[int, int | None] = field(default_factory=dict)
    unfinished: set[int] = field(default_factory=set)
    max_pk: int = 0


def _chunks(values: Iterable[int]) -> Iterable[list[int]]:
    values = sorted(values)
    for start in range(0, len(values), _CHUNK):
        yield values[start : start + _CHUNK]


class Subscriber:
    """One listening client: its queue of events, its token and the job ids it asked for
    (None: all it may see)."""

    def __init__(self, token: TokenIdentity, job_ids: frozenset[str] | None) -> None:
        self.token, self.job_ids = token, job_ids
        self.ready = False  # after the first poll that follows its subscription
        self.queue: asyncio.Queue[dict[str, Any] | None] = asyncio.Queue(QUEUE_SIZE)

    def close(self) -> None:
        """End its stream: what it still had queued is dropped."""
        while not self.queue.empty():
            self.queue.get_nowait()
        self.queue.put_nowait(None)

    def offer(self, job_event: JobEvent) -> bool:
        if not self.ready or not self.token.owns(job_event.owner):
            return True
        event = job_event.data
        job_id = event["job"]["id"] if event["type"] == "changed" else event["job_id"]
        if self.job_ids is not None and job_id not in self.job_ids:
            return True
        try:
            self.queue.put_nowait(event)
        except asyncio.QueueFull:
            return False
        return True


class JobEvents:
    """The shared poll of the jobs table and its subscribers. The poll runs only while
    someone listens; it starts with the first subscriber and stops after the last. At most
    `max_streams` subscribers in all (one more: 503) and `max_per_token` of one token (429;
    tokenless subscribers, while auth is off, count only in all)."""

    def __init__(
        self,
        db: Database,
        interval: float = POLL_SECONDS,
        max_streams: int = 200,
        max_per_token: int = 10,
    ) -> None:
        self.db, self.interval = db, interval
        self.max_streams, self.max_per_token = max_streams, max_per_token
        self.subscribers: set[Subscriber] = set()
        self.polls = 0  # polls made so far (tests count them)
        self._seen: _Seen | None = None
        self._task: asyncio.Task[None] | None = None
        self._sequence = 0

    def subscribe(self, token: TokenIdentity, job_ids: frozenset[str] | None = None) -> Subscriber:
        """A new subscriber; `Problem` 503 or 429 past the limits (nothing subscribed)."""
        if len(self.subscribers) >= self.max_streams:
            raise Problem(
                503,
                "Service Unavailable",
                f"{len(self.subscribers)} event streams are open, the most the service keeps "
                "at once (MOFQL_MAX_EVENT_STREAMS); try again later",
                "urn:mofql:busy",
                headers={"Retry-After": "10"},
            )
        if token.pk is not None:
            own = sum(1 for s in self.subscribers if s.token.pk == token.pk)
            if own >= self.max_per_token:
                raise Problem(
                    429,
                    "Too Many Requests",
                    f"token {token.name!r} has {own} event streams open, at most "
                    f"{self.max_per_token} (MOFQL_MAX_EVENT_STREAMS_PER_TOKEN); close one first",
                    "urn:mofql:quota",
                    headers={"Retry-After": "10"},
                )
        subscriber = Subscriber(token, job_ids)
        self.subscribers.add(subscriber)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run())
        return subscriber

    def unsubscribe(self, subscriber: Subscriber) -> None:
        self.subscribers.discard(subscriber)

    async def close(self) -> None:
        for subscriber in list(self.subscribers):
            subscriber.close()
        self.subscribers.clear()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def next_id(self) -> int:
        self._sequence += 1
        return self._sequence

    async def _run(self) -> None:
        while self.subscribers:
            started = time.monotonic()
            try:
                events = await run_in_threadpool(self.poll)
            except Exception:  # a locked or unreachable database: try again at the next tick
                log.exception("the job events poll failed")
                events = None
            for event in events or ():
                for subscriber in list(self.subscribers):
                    if not subscriber.offer(event):  # too far behind: it reconnects, reloads
                        self.subscribers.discard(subscriber)
                        subscriber.close()
            if events is not None:
                for subscriber in self.subscribers:
                    if not subscriber.ready:  # every change from here on reaches it
                        subscriber.ready = True
                        subscriber.queue.put_nowait({"type": "ready"})
            await asyncio.sleep(max(0.0, self.interval - (time.monotonic() - started)))
        self._seen = None  # nobody listens: start afresh with the next subscriber

    def poll(self) -> list[JobEvent]:
        """The events since the previous poll (none at the first, which learns the jobs)."""
        self.polls += 1
        with self.db.read() as session:
            seen = self._seen
            if seen is None:
                seen = _Seen()
                for pk, job_id, owner, signature in repository.signatures(session):
                    self._remember(seen, pk, job_id, owner, signature)  # type: ignore[arg-type]
                self._seen = seen
                return []
            rows: dict[int, tuple[str, int | None, Signature]] = {}
            found = repository.signatures(session, unfinished_or_after=seen.max_pk)
            for chunk in _chunks(seen.unfinished - {pk for pk, _, _, _ in found}):
                found += repository.signatures(session, pks=chunk)
            for pk, job_id, owner, signature in found:
                rows[pk] = (job_id, owner, signature)  # type: ignore[assignment]
            deleted: list[int] = []
            count = repository.count_jobs(session)
            expected = len(seen.signatures) + sum(1 for pk in rows if pk not in seen.signatures)
            if count != expected:  # a job was deleted (or appeared out of key order)
                present = repository.job_pks(session)
                deleted = [pk for pk in seen.signatures if pk not in present]
                for chunk in _chunks(present - seen.signatures.keys() - rows.keys()):
                    for pk, job_id, owner, sig in repository.signatures(session, pks=chunk):
                        rows[pk] = (job_id, owner, sig)  # type: ignore[assignment]
            changed = [pk for pk, (_, _, sig) in rows.items() if seen.signatures.get(pk) != sig]
            events: list[JobEvent] = []
            if changed:
                jobs: list[Job] = []
                for chunk in _chunks(changed):
                    jobs.extend(repository.jobs_by_pk(session, chunk))
                sweeps = repository.sweep_ids(session, {j.sweep_pk for j in jobs if j.sweep_pk})
                for job in sorted(jobs, key=lambda j: j.pk):
                    read = to_read(job, sweeps.get(job.sweep_pk) if job.sweep_pk else None)
                    data = {"type": "changed", "job": read.model_dump(mode="json")}
                    events.append(JobEvent(job.token_pk, data))
        for pk, (job_id, owner, signature) in rows.items():
            self._remember(seen, pk, job_id, owner, signature)
        for pk in deleted:
            data = {"type": "deleted", "job_id": seen.ids.pop(pk)}
            events.append(JobEvent(seen.owners.pop(pk), data))
            seen.signatures.pop(pk, None)
            seen.unfinished.discard(pk)
        return events

    @staticmethod
    def _remember(
        seen: _Seen, pk: int, job_id: str, owner: int | None, signature: Signature
    ) -> None:
        seen.signatures[pk] = signature
        seen.ids[pk] = job_id
        seen.owners[pk] = owner
        seen.max_pk = max(seen.max_pk, pk)
        if signature[0] in repository.UNFINISHED:
            seen.unfinished.add(pk)
        else:
            seen.unfinished.discard(pk)


def _message(event: str, data: Any, event_id: int | None = None) -> str:
    lines = [f"event: {event}"]
    if event_id is not None:
        lines.append(f"id: {event_id}")
    lines.append("data: " + json.dumps(data, separators=(",", ":")))
    return "\n".join(lines) + "\n\n"


router = APIRouter(tags=["events"])


@router.get("/events", include_in_schema=False)
async def job_events(
    request: Request,
    job: Annotated[list[str] | None, Query(max_length=64, description="only these jobs")] = None,
) -> StreamingResponse:
    """Every change of a job (its status, progress, cancel flag, attempts, quality), and
    each deletion, as server-sent events; `?job=ID` (repeatable) for some jobs only."""
    hub: JobEvents = request.app.state.events
    authorization = request.headers.get("authorization")
    subscriber = hub.subscribe(current_token(request), frozenset(job) if job else None)

    async def stream() -> AsyncIterator[str]:
        try:
            last_sent = last_check = time.monotonic()
            while True:
                try:
                    event = await asyncio.wait_for(subscriber.queue.get(), RECHECK_SECONDS)
                except TimeoutError:
                    event = {}
                now = time.monotonic()
                if now - last_check >= RECHECK_SECONDS:
                    last_check = now
                    problem = await _token_problem(request, authorization)
                    if problem is not None:
                        yield _message("unauthorized", problem)
                        return
                if event is None:  # closed: the service stops, or this client fell behind
                    return
                if event and event["type"] == "ready":
                    yield _message("ready", {"interval": hub.interval})
                    last_sent = now
                elif event:
                    yield _message("job", event, hub.next_id())
                    last_sent = now
                elif now - last_sent >= KEEPALIVE_SECONDS:
                    yield ": keepalive\n\n"
                    last_sent = now
        finally:
            hub.unsubscribe(subscriber)

    return StreamingResponse(
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


async def _token_problem(request: Request, authorization: str | None) -> dict[str, Any] | None:
    """The 401 problem (as JSON) if the token that opened the stream is no longer valid."""
    cache = request.app.state.tokens
    tokens = cache.cached()
    if tokens is None:
        tokens = await run_in_threadpool(cache.current)
    try:
        tokens.identify(authorization, time.time())
    except Problem as problem:
        return {
            "type": problem.type,
            "title": problem.title,
            "status": problem.status,
            "detail": problem.detail,
            "instance": request.url.path,
        }
    return None
