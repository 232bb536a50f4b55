"""The logic of every call, written once for both clients as generators ("flows").

A flow yields `Send(call)` when it needs an answer (the client sends the request and
resumes the flow with `(response, error)`) and `Sleep(seconds)` when it waits; it returns
its result. `Client` drives flows with httpx's sync API and `time.sleep`, `AsyncClient`
with the async API and `asyncio.sleep`: retries, waits and paging live only here."""

from __future__ import annotations

import time
from collections.abc import Generator
from dataclasses import dataclass
from typing import Any, TypeVar

import httpx

from client import _calls as calls
from client import _models as m
from client._base import Call, backoff, result, should_retry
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


@dataclass(frozen=True)
class Send:
    call: Call[Any]


@dataclass(frozen=True)
class Sleep:
    seconds: float


Step = Send | Sleep
Flow = Generator[Step, Any, T]


@dataclass(frozen=True)
class Retries:
    limit: int
    backoff_base: float
    backoff_max: float

    def delay(
        self,
        call: Call[Any],
        response: httpx.Response | None,
        error: Exception | None,
        attempt: int,
    ) -> float | None:
        """Seconds before trying `call` again, or None to stop. A connection that was never
        made is retried for any call: the request did not reach the service."""
        never_sent = isinstance(error, httpx.ConnectError) and attempt < self.limit
        if not (never_sent or should_retry(call, response, attempt, self.limit)):
            return None
        retry_after = None if response is None else response.headers.get("retry-after")
        return backoff(attempt, retry_after, self.backoff_base, self.backoff_max)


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


def metrics(retries: Retries, job_id: str) -> Flow[list[m.EpisodeMetric]]:
    items: list[m.EpisodeMetric] = []
    cursor = None
    while True:
        page = yield from request(retries, calls.metrics(job_id, cursor))
        items += page.items
        if page.next_cursor is None:
            return items
        cursor = page.next_cursor


def _settled(job: m.Job) -> bool:
    """Whether a waited-for job is done; raises if it ended other than succeeded."""
    if job.status == "failed":
        raise JobFailed(job)
    if job.status == "cancelled":
        raise JobCancelled(job)
    return job.status == "succeeded"


def wait_job(
    retries: Retries, job_id: str, timeout: float | None, poll: float, bar: Progress
) -> Flow[m.Job]:
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while True:
            job = yield from request(retries, calls.get_job(job_id))
            bar.job(job)
            if _settled(job):
                return job
            if deadline is not None and time.monotonic() >= deadline:
                raise WaitTimedOut(job, timeout or 0.0, "job")
            yield Sleep(poll)
    finally:
        bar.close()


def wait_sweep(
    retries: Retries, sweep_id: str, timeout: float | None, poll: float, bar: Progress
) -> Flow[m.Sweep]:
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while True:
            sweep = yield from request(retries, calls.get_sweep(sweep_id))
            bar.sweep(sweep)
            if sweep.done:
                return sweep
            if deadline is not None and time.monotonic() >= deadline:
                raise WaitTimedOut(sweep, timeout or 0.0, "sweep")
            yield Sleep(poll)
    finally:
        bar.close()
