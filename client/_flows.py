"""The logic of every call, written once for both clients as generators ("flows").

A flow yields `Send(call)` when it needs an answer (the client sends the request and
resumes the flow with `(response, error)`), `Sleep(seconds)` when it waits and, for a paged
list, `Item(value)` for each item; it returns its result. `Client` drives flows with
httpx's sync API and `time.sleep`, `AsyncClient` with the async API and `asyncio.sleep`:
retries, waits and paging live only here."""

from __future__ import annotations

import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any, TypeVar

import httpx

from client import _calls as calls
from client import _models as m
from client._base import Call, Retries, result
from client._exceptions import (
    ConnectionFailed,
    JobCancelled,
    JobFailed,
    Timeout,
    TransportError,
    WaitTimedOut,
)
from client._progress import Progress

T = TypeVar("T")
Waited = TypeVar("Waited", m.Job, m.Sweep)


@dataclass(frozen=True)
class Send:
    call: Call[Any]


@dataclass(frozen=True)
class Sleep:
    seconds: float


@dataclass(frozen=True)
class Item:
    """One item of a paged list, handed out as the iteration goes (`every`)."""

    value: Any


Step = Send | Sleep | Item
Flow = Generator[Step, Any, T]


def _transport_error(error: Exception, call: Call[Any]) -> TransportError:
    where = f"{call.method} {call.path}"
    if isinstance(error, httpx.TimeoutException):
        return Timeout(f"{where}: no answer in time ({type(error).__name__})")
    return ConnectionFailed(f"{where}: cannot reach the service ({error})")


def request(retries: Retries, call: Call[T]) -> Flow[T]:
    """Send `call`, again after a backoff while it may be retried; its parsed answer."""
    attempt = 0
    while True:
        response, error = yield Send(call)
        delay = retries.delay(call, response, error, attempt)
        if delay is None:
            if error is not None:
                raise _transport_error(error, call) from None
            return result(call, response)
        yield Sleep(delay)
        attempt += 1


def every(retries: Retries, page_of: Callable[[str | None], Call[Any]]) -> Flow[None]:
    """Every item of a paged list (`page_of(cursor)` a page's call), as `Item`s, page after
    page as the iteration goes."""
    cursor = None
    while True:
        page = yield from request(retries, page_of(cursor))
        for item in page.items:
            yield Item(item)
        if page.next_cursor is None:
            return
        cursor = page.next_cursor


def collected(flow: Flow[None]) -> Flow[list[Any]]:
    """The items `flow` hands out, as one list."""
    items: list[Any] = []
    reply = None
    try:
        while True:
            step = flow.send(reply)
            if isinstance(step, Item):
                items.append(step.value)
                reply = None
            else:
                reply = yield step
    except StopIteration:
        return items


def metrics(retries: Retries, job_id: str) -> Flow[list[m.EpisodeMetric]]:
    return collected(every(retries, lambda cursor: calls.metrics(job_id, cursor)))


def _settled(job: m.Job) -> bool:
    """Whether a waited-for job is done; raises if it ended other than succeeded."""
    if job.status == "failed":
        raise JobFailed(job)
    if job.status == "cancelled":
        raise JobCancelled(job)
    return job.status == "succeeded"


def _wait(
    retries: Retries,
    call: Call[Waited],
    done: Callable[[Waited], bool],
    show: Callable[[Waited], None],
    kind: str,
    timeout: float | None,
    poll: float,
    bar: Progress,
) -> Flow[Waited]:
    """Poll `call` every `poll` seconds, each answer drawn (`show`, on `bar`), until `done`
    says so; `WaitTimedOut` after `timeout` seconds."""
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while True:
            thing = yield from request(retries, call)
            show(thing)
            if done(thing):
                return thing
            if deadline is not None and time.monotonic() >= deadline:
                raise WaitTimedOut(thing, timeout or 0.0, kind)
            yield Sleep(poll)
    finally:
        bar.close()


def wait_job(
    retries: Retries, job_id: str, timeout: float | None, poll: float, bar: Progress
) -> Flow[m.Job]:
    return _wait(retries, calls.get_job(job_id), _settled, bar.job, "job", timeout, poll, bar)


def wait_sweep(
    retries: Retries, sweep_id: str, timeout: float | None, poll: float, bar: Progress
) -> Flow[m.Sweep]:
    done = lambda sweep: sweep.done  # noqa: E731
    return _wait(retries, calls.get_sweep(sweep_id), done, bar.sweep, "sweep", timeout, poll, bar)
