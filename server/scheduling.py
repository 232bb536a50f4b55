"""`QueryGate`: the policy queries yield to every other request.

The API is one process: its event loop answers every request, and the threads that run the
synchronous routes (the job list, a job, its metrics...) need the interpreter the loop holds
while it answers queries. Twenty clients that send their next `act` the moment one is
answered keep the loop busy without a pause, and then a job list waited 255 ms at the
median and 607 ms at worst, /healthz up to 169 ms (measured: docs/performance.md, "The
largest admissible policy under concurrent queries").

So the queries (`POST /v1/policies/{id}/act`, `act-batch`, `rollout`: the computed answers
that a controller asks for in a loop) are admitted at most `concurrency` at a time, and
while any other request is being handled none is admitted: the loop finishes the queries
it has, then the other request has the interpreter to itself. A query waits this way at
most `patience` seconds: a stream of other requests (or a long one, such as a figure drawn
in the figure process) delays queries by that much, never stops them. An other request
counts from its start to the start of its answer, less the time it waits for its client's
body (a slow upload holds nothing back); an event stream counts until its headers go out.
A query that waits costs nothing: its body is not read until it is admitted. A query
whose policy is read from the database gives its place back while it waits for that
(`aside`): a first query on a large policy holds no query on a policy in memory back.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import deque
from collections.abc import AsyncIterator
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass, field

from starlette.types import ASGIApp, Message, Receive, Scope, Send

QUERY_PREFIX = "/v1/policies/"
QUERY_ROUTES = ("/act", "/act-batch", "/rollout")
CONCURRENCY = 4  # queries answered at once
PATIENCE_SECONDS = 0.05  # the longest a query waits for other requests


def is_query(scope: Scope) -> bool:
    path: str = scope["path"]
    return (
        scope["method"] == "POST" and path.startswith(QUERY_PREFIX) and path.endswith(QUERY_ROUTES)
    )


_PLACE = "mofql.query_place"  # the scope's key of a query's `_Place`


def aside(scope: Scope) -> AbstractAsyncContextManager[None]:
    """A context in which the request's query gives its place back: for what it only waits
    on (its policy read from the database, seconds for a large one), so that queries on
    policies in memory are not held behind it. Any other request: nothing happens."""
    place = scope.get(_PLACE)
    return place.aside() if place is not None else contextlib.nullcontext()


class _Place:
    """A query's place among the `concurrency` answered at once."""

    def __init__(self, gate: QueryGate) -> None:
        self.gate, self.held = gate, False

    async def take(self) -> None:
        await self.gate._admit()
        self.held = True

    def give_back(self) -> None:
        if self.held:
            self.held = False
            self.gate.running -= 1
            self.gate._wake()

    @contextlib.asynccontextmanager
    async def aside(self) -> AsyncIterator[None]:
        self.give_back()
        try:
            yield
        finally:
            await self.take()


@dataclass
class _Waiter:
    arrived: float
    admitted: asyncio.Future[None] = field(default_factory=asyncio.Future)


class QueryGate:
    """ASGI middleware: the queries admitted `concurrency` at a time, after every other
    request being handled, or after `patience` seconds of waiting (module docstring)."""

    def __init__(
        self,
        app: ASGIApp,
        concurrency: int = CONCURRENCY,
        patience: float = PATIENCE_SECONDS,
    ) -> None:
        self.app, self.concurrency, self.patience = app, concurrency, patience
        self.others = 0  # other requests being handled (not waiting on their client)
        self.running = 0  # queries admitted and not yet answered
        self._waiting: deque[_Waiter] = deque()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
        elif is_query(scope):
            await self._query(scope, receive, send)
        else:
            await self._other(scope, receive, send)

    async def _query(self, scope: Scope, receive: Receive, send: Send) -> None:
        place = _Place(self)
        await place.take()
        scope[_PLACE] = place
        try:
            await self.app(scope, receive, send)
        finally:
            place.give_back()

    async def _admit(self) -> None:
        if self.running < self.concurrency and self.others == 0 and not self._waiting:
            self.running += 1
            return
        waiter = _Waiter(time.monotonic())
        self._waiting.append(waiter)
        asyncio.get_running_loop().call_later(self.patience, self._wake)
        try:
            await waiter.admitted
        except asyncio.CancelledError:
            if waiter.admitted.done() and not waiter.admitted.cancelled():
                self.running -= 1  # admitted as it was cancelled: give the place back
                self._wake()
            else:
                self._waiting.remove(waiter)
            raise

    def _wake(self) -> None:
        """Admit the waiting queries that may go now, oldest first."""
        now = time.monotonic()
        while self._waiting and self.running < self.concurrency:
            head = self._waiting[0]
            if self.others > 0 and now - head.arrived < self.patience:
                break
            self._waiting.popleft()
            if head.admitted.done():  # cancelled while it waited
                continue
            self.running += 1
            head.admitted.set_result(None)

    async def _other(self, scope: Scope, receive: Receive, send: Send) -> None:
        counting, answered = False, False

        def count(on: bool) -> None:
            nonlocal counting
            on = on and not answered
            if on != counting:
                counting = on
                self.others += 1 if on else -1
                if self.others == 0:
                    self._wake()

        async def receive_counted() -> Message:
            count(False)  # waiting for the client is not being handled
            try:
                return await receive()
            finally:
                count(True)

        async def send_counted(message: Message) -> None:
            nonlocal answered
            if message["type"] == "http.response.start":
                answered = True
                count(False)
            await send(message)

        count(True)
        try:
            await self.app(scope, receive_counted, send_counted)
        finally:
            answered = True
            count(False)
