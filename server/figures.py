"""Figures as PNG answers, drawn by processes of their own.

A figure costs up to about a second of CPU (the trajectory grid: 25 greedy rollouts and
25 panels). Drawn in a route, it held one of the threads that serve every synchronous
route, and its Python held the GIL against the event loop: under 45 concurrent figure
requests GET /v1/jobs/{id} took up to 12.8 s. So `Figures` draws them in
`MOFQL_FIGURE_PROCESSES` processes (spawned at the first figure), and a route awaits its
figure without holding a thread. At most `MOFQL_FIGURE_QUEUE` figures wait for a process;
one more is answered 503 (`urn:mofql:busy`) with `Retry-After`, the seconds the figures
ahead of it take to draw.

A figure process draws one figure at a time, so pyplot (not thread-safe) is safe there. It
reads a policy from the database itself and keeps it (an LRU of `MOFQL_FIGURE_CACHE_BYTES`)
rather than being sent one: a loaded policy is tens of MB, its file in the database a few.
It dies with the API (PR_SET_PDEATHSIG, as a worker does); one that dies otherwise is
replaced, and the figure it was drawing is drawn again by its replacement.

matplotlib is the optional `plot` extra: without it a figure route answers 501 saying how
to install it."""

from __future__ import annotations

import asyncio
import functools
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from fastapi import Request
from fastapi.responses import Response

from server.db import Database
from server.lifeline import signal_on_parent_death
from server.policy_cache import PolicyCache, PolicyFile
from server.problems import Problem
from server.settings import Settings

PNG: dict[int | str, dict[str, Any]] = {200: {"content": {"image/png": {}}}}


class Figures:
    """The figure processes of one API process, and the count of figures given to them."""

    def __init__(self, settings: Settings, load: Callable[[Database, str], PolicyFile]) -> None:
        """`load(db, job_id)`: a job's policy file (`server.policies.service.policy_file`,
        handed in: the policies domain stands above this module). It asks no token: a route
        finds the policy for its token (`server.deps.get_policy`) before it draws."""
        self.settings, self.load = settings, load
        self.processes = settings.figure_processes
        self.capacity = settings.figure_processes + settings.figure_queue
        self._given = 0  # figures drawing or waiting (counted on the event loop alone)
        self._seconds = 1.0  # a recent figure's drawing time, until one is measured
        self._pool: ProcessPoolExecutor | None = None

    def check_room(self) -> None:
        """The 503 of a full queue, for a route to ask before it reads what it would draw."""
        if self._given >= self.capacity:
            raise busy(math.ceil(self._seconds * self._given / self.processes))

    async def png(self, figure: str, *args: Any, policy_of: str | None = None) -> Response:
        """The PNG of `mofql.plots.<figure>(*args)`, with the policy of job `policy_of`
        first among the arguments when given."""
        self.check_room()
        self._given += 1
        try:
            data, seconds = await self._draw(figure, policy_of, args)
        finally:
            self._given -= 1
        self._seconds = seconds
        return Response(data, media_type="image/png")

    async def _draw(self, figure: str, job_id: str | None, args: tuple) -> tuple[bytes, float]:
        pool = self._current_pool()
        try:
            return await asyncio.wrap_future(pool.submit(_figure_png, figure, job_id, args))
        except BrokenProcessPool:  # a figure process died (killed, or out of memory)
            self._replace(pool)
        # once more, on new processes; should that fail too it is a 500
        pool = self._current_pool()
        return await asyncio.wrap_future(pool.submit(_figure_png, figure, job_id, args))

    def _current_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.processes,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start,
                initargs=(self.settings.model_dump(), os.getpid(), self.load),
            )
        return self._pool

    def _replace(self, broken: ProcessPoolExecutor) -> None:
        if self._pool is broken:  # not yet replaced by another figure that found it broken
            self._pool = None
        broken.shutdown(wait=False, cancel_futures=True)

    def close(self, grace: float = 1.0) -> None:
        """Stop the figure processes: the waiting figures cancelled, one being drawn given
        `grace` seconds and then killed, so that a SIGTERM of the service is not held up by
        a long figure (its request is answered by no one: the service is going away)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # the executor's own processes: it has no public way to stop one mid-task (3.14 adds
        # terminate_workers)
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + grace
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join(5)


def busy(retry_after: int) -> Problem:
    return Problem(
        503,
        "Service Unavailable",
        "every figure process is busy and the figure queue is full",
        "urn:mofql:busy",
        headers={"Retry-After": str(max(1, retry_after))},
    )


async def render(
    request: Request, figure: str, *args: Any, policy_of: str | None = None
) -> Response:
    """`Figures.png` of the request's app: the answer of a figure route."""
    figures: Figures = request.app.state.figures
    return await figures.png(figure, *args, policy_of=policy_of)


# --- in a figure process ---------------------------------------------------------------

_policies: Any = None  # the process's PolicyCache


def _start(
    settings_values: dict[str, Any], parent: int, load: Callable[[Database, str], PolicyFile]
) -> None:
    signal_on_parent_death(signal.SIGKILL)
    if os.getppid() != parent:  # the API died before the signal was asked for
        os._exit(0)

    global _policies
    settings = Settings(**settings_values)
    if settings.figure_niceness and hasattr(os, "nice"):
        os.nice(settings.figure_niceness)  # on a busy machine the API is served first
    _policies = PolicyCache(
        functools.partial(load, Database(settings)), settings.figure_cache_bytes
    )


def _figure_png(figure: str, job_id: str | None, args: tuple) -> tuple[bytes, float]:
    """The PNG of one figure, and the seconds it took to draw."""
    from mofql import plots

    began = time.perf_counter()
    if job_id is not None:
        args = (_policies.get(job_id).policy, *args)
    try:
        data = plots.png(getattr(plots, figure)(*args))
    except plots.FiguresUnavailable as error:
        raise Problem(501, "Not Implemented", str(error), "urn:mofql:figures") from None
    return data, time.perf_counter() - began
