"""`Client` and `AsyncClient`: the same calls (`_calls`) and the same logic (`_flows`),
driven with httpx synchronously or with asyncio. The two differ only in how a request is
sent and how a wait is slept; their methods mirror each other one to one."""

from __future__ import annotations

import asyncio
import builtins
import time
from collections.abc import AsyncIterator, Callable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any, TypeVar

import httpx

from client import _calls as calls
from client import _flows as flows
from client import _models as m
from client._base import Call, ClientBase, timeout_of
from client._progress import Progress

T = TypeVar("T")


def _send(http: httpx.Client, call: Call[Any]) -> tuple[httpx.Response | None, Exception | None]:
    try:
        return http.request(
            call.method,
            call.path,
            json=call.json,
            params=call.params,
            headers=call.headers,
            timeout=timeout_of(call, http.timeout),
        ), None
    except httpx.TransportError as error:
        return None, error


async def _send_async(
    http: httpx.AsyncClient, call: Call[Any]
) -> tuple[httpx.Response | None, Exception | None]:
    try:
        return await http.request(
            call.method,
            call.path,
            json=call.json,
            params=call.params,
            headers=call.headers,
            timeout=timeout_of(call, http.timeout),
        ), None
    except httpx.TransportError as error:
        return None, error


class Client(ClientBase):
    """A synchronous client of the mofql service.

    `base_url` and `token` default to `MOFQL_URL` (else http://MOFQL_HOST:MOFQL_PORT, where
    `mofql serve` listens by the same variables: http://127.0.0.1:8000 without them) and
    `MOFQL_TOKEN`. Reads, policy queries and job submissions (each with its own
    idempotency key, reused across retries) are retried `max_retries` times with
    exponential backoff and jitter on connection errors, 429 and 5xx."""

    _http: httpx.Client
    jobs: Jobs
    policies: Policies
    sweeps: Sweeps
    _http_class = httpx.Client

    def _answer(self, step: flows.Step) -> Any:
        """What a flow's step is resumed with: a request's answer, or nothing after a sleep."""
        if isinstance(step, flows.Sleep):
            time.sleep(step.seconds)
            return None
        assert isinstance(step, flows.Send), step
        return _send(self._http, step.call)

    def _drive(self, flow: flows.Flow[T]) -> T:
        try:
            step = next(flow)
            while True:
                step = flow.send(self._answer(step))
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]

    def _call(self, call: Call[T]) -> T:
        return self._drive(flows.request(self._retries, call))

    def _every(self, page_of: Callable[[str | None], Call[Any]]) -> Iterator[Any]:
        """Every item of a paged list (`flows.every`), as the iteration goes."""
        flow = flows.every(self._retries, page_of)
        try:
            step = next(flow)
            while True:
                if isinstance(step, flows.Item):
                    yield step.value
                    step = flow.send(None)
                else:
                    step = flow.send(self._answer(step))
        except StopIteration:
            return

    def version(self) -> m.Version:
        return self._call(calls.version())

    def figure(self, kind: str, identifier: str, path: str | Path, state: Any = None) -> Path:
        """Write a figure PNG: `trajectories` or `front` of a job's policy (at `state`, by
        default its default start), `curve` of a job, or `sweep` of a sweep."""
        data: bytes = self._call(calls.figure(kind, identifier, state))
        path = Path(path)
        path.write_bytes(data)
        return path

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class Jobs:
    def __init__(self, client: Client) -> None:
        self._client = client

    def submit(
        self,
        config: Any = None,
        *,
        name: str | None = None,
        preset: str = "default",
        idempotency_key: str | None = None,
    ) -> m.Job:
        """Submit a training job; `config` is a mapping of `TrainConfig` fields (or a
        `mofql.TrainConfig`), every other field its default."""
        return self._client._call(calls.submit(config or {}, name, preset, idempotency_key))

    def get(self, job_id: str) -> m.Job:
        return self._client._call(calls.get_job(job_id))

    def list(self, status: str | None = None, page_size: int = 50) -> Iterator[m.Job]:
        """Every job (newest first), fetching page after page as the iteration goes."""
        yield from self._client._every(lambda cursor: calls.list_jobs(status, cursor, page_size))

    def cancel(self, job_id: str) -> m.Job:
        return self._client._call(calls.cancel(job_id))

    def delete(self, job_id: str) -> None:
        """Delete a finished job and all it owns (`Conflict` while it is queued or running:
        cancel it first)."""
        self._client._call(calls.delete_job(job_id))

    def resume(self, job_id: str) -> m.Job:
        """Queue a cancelled or failed job again, to continue from its last checkpoint."""
        return self._client._call(calls.resume(job_id))

    def download_checkpoint(self, job_id: str, path: str | Path) -> m.CheckpointPolicy:
        """Write the policy of the job's last checkpoint (a running, cancelled or failed
        job; `Conflict` when it has none) to `path`, readable by `mofql.Policy.load`."""
        data, episodes = self._client._call(calls.checkpoint_policy(job_id))
        path = Path(path)
        path.write_bytes(data)
        return m.CheckpointPolicy(path=path, episodes_done=episodes)

    def metrics(self, job_id: str) -> builtins.list[m.EpisodeMetric]:
        """Every episode's metrics, in order."""
        return self._client._drive(flows.metrics(self._client._retries, job_id))

    def metrics_csv(self, job_id: str) -> str:
        """Every episode's metrics as CSV: a header, then a row an episode, each probe value
        in a column of its own (empty on an episode without a probe)."""
        return self._client._call(calls.metrics_csv(job_id))

    def curve(self, job_id: str, points: int | None = None) -> m.Curve:
        """The learning curve so far in at most `points` values (the server's
        `MOFQL_CURVE_POINTS` by default and at most): means of consecutive episodes past
        that (`Conflict` before the first episode)."""
        return self._client._call(calls.curve(job_id, points))

    def attempts(self, job_id: str) -> builtins.list[m.Attempt]:
        """Every claim of the job by a worker, the first first: from which episode, when,
        and how it ended."""
        return self._client._call(calls.attempts(job_id))

    def evaluation(self, job_id: str) -> m.Evaluation:
        """The stored evaluation of a succeeded job's policy (`Conflict` before it succeeded):
        every preference from the held-out starts, the return front, the headline."""
        return self._client._call(calls.evaluation(job_id))

    def wait(
        self,
        job_id: str,
        timeout: float | None = None,
        progress: bool = True,
        poll: float = 0.5,
        file: IO[str] | None = None,
    ) -> m.Job:
        """Wait until the job succeeds (returned); `JobFailed`, `JobCancelled` or
        `WaitTimedOut` otherwise. `progress` shows a bar on a terminal."""
        flow = flows.wait_job(
            self._client._retries, job_id, timeout, poll, Progress(progress, file)
        )
        return self._client._drive(flow)


class Policies:
    def __init__(self, client: Client) -> None:
        self._client = client

    def act(
        self,
        job_id: str,
        state: Any = None,
        theta: float | None = None,
        phi: float | None = None,
        *,
        observation: Any = None,
        preference: m.AxisName | None = None,
    ) -> m.Action:
        """The steering angle of the policy of job `job_id` for a game state (or the
        fuzzy inputs `observation`, as many values as the policy's inputs) and the
        preference `(theta, phi)` (an angle not given is 0), or the axis preference named
        `preference` (evade, target or obstacle) instead."""
        call = calls.act(job_id, state, theta, phi, observation, preference)
        return self._client._call(call)

    def act_batch(
        self,
        job_id: str,
        states: Any = None,
        theta: float | None = None,
        phi: float | None = None,
        *,
        observations: Any = None,
        preferences: Any = None,
        preference: m.AxisName | None = None,
    ) -> list[float]:
        """The steering angles for many game states (rows `[ex, ey, eh, px, py]` or with
        the pursuer's heading as a 6th value) or fuzzy inputs `observations`, at one
        preference `(theta, phi)` or named axis (`preference`), or one `[theta, phi]` row
        each (`preferences`); each as `act` answers it, in one request (at most the
        server's MOFQL_MAX_BATCH_STATES)."""
        call = calls.act_batch(job_id, states, observations, theta, phi, preferences, preference)
        return self._client._call(call)

    def rollout(
        self,
        job_id: str,
        state: Any,
        theta: float | None = None,
        phi: float | None = None,
        max_steps: int | None = None,
        *,
        preference: m.AxisName | None = None,
    ) -> m.Rollout:
        """A greedy episode from `state` of the preference `(theta, phi)`, or of the axis
        preference named `preference` (evade, target or obstacle) instead."""
        call = calls.rollout(job_id, state, theta, phi, max_steps, preference)
        return self._client._call(call)

    def front(self, job_id: str, state: Any = None) -> m.Front:
        """Global Q per ray at `state`, or at the policy's default start state."""
        return self._client._call(calls.front(job_id, state))

    def q_sets(self, job_id: str, rule: int, action: int | None = None) -> m.QSets:
        return self._client._call(calls.q_sets(job_id, rule, action))

    def download(self, job_id: str, path: str | Path) -> Path:
        """Write the policy file (readable by `mofql.Policy.load`) to `path`."""
        data: bytes = self._client._call(calls.download(job_id))
        path = Path(path)
        path.write_bytes(data)
        return path


class Sweeps:
    def __init__(self, client: Client) -> None:
        self._client = client

    def create(
        self,
        base: Any,
        grid: Mapping[str, builtins.list[Any]],
        *,
        name: str | None = None,
        preset: str = "default",
    ) -> m.Sweep:
        """One job per combination of the `grid`'s values over the `base` settings."""
        return self._client._call(calls.create_sweep(base, grid, name, preset))

    def get(self, sweep_id: str) -> m.Sweep:
        return self._client._call(calls.get_sweep(sweep_id))

    def list(self, page_size: int = 20) -> Iterator[m.Sweep]:
        """Every sweep (newest first), fetching page after page as the iteration goes."""
        yield from self._client._every(lambda cursor: calls.list_sweeps(cursor, page_size))

    def cancel(self, sweep_id: str) -> m.Sweep:
        """Cancel every unfinished cell at once (`Conflict` when all have finished)."""
        return self._client._call(calls.cancel_sweep(sweep_id))

    def delete(self, sweep_id: str) -> None:
        """Delete the sweep and its jobs (`Conflict` while a cell is queued or running)."""
        self._client._call(calls.delete_sweep(sweep_id))

    def wait(
        self,
        sweep_id: str,
        timeout: float | None = None,
        progress: bool = True,
        poll: float = 1.0,
        file: IO[str] | None = None,
    ) -> m.Sweep:
        """Wait until every cell has finished (whatever its status) and return the sweep."""
        flow = flows.wait_sweep(
            self._client._retries, sweep_id, timeout, poll, Progress(progress, file)
        )
        return self._client._drive(flow)


class AsyncClient(ClientBase):
    """The asynchronous twin of `Client`: the same calls, awaited."""

    _http: httpx.AsyncClient
    jobs: AsyncJobs
    policies: AsyncPolicies
    sweeps: AsyncSweeps
    _http_class = httpx.AsyncClient

    async def _answer(self, step: flows.Step) -> Any:
        if isinstance(step, flows.Sleep):
            await asyncio.sleep(step.seconds)
            return None
        assert isinstance(step, flows.Send), step
        return await _send_async(self._http, step.call)

    async def _drive(self, flow: flows.Flow[T]) -> T:
        try:
            step = next(flow)
            while True:
                step = flow.send(await self._answer(step))
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]

    async def _call(self, call: Call[T]) -> T:
        return await self._drive(flows.request(self._retries, call))

    async def _every(self, page_of: Callable[[str | None], Call[Any]]) -> AsyncIterator[Any]:
        flow = flows.every(self._retries, page_of)
        try:
            step = next(flow)
            while True:
                if isinstance(step, flows.Item):
                    yield step.value
                    step = flow.send(None)
                else:
                    step = flow.send(await self._answer(step))
        except StopIteration:
            return

    async def version(self) -> m.Version:
        return await self._call(calls.version())

    async def figure(self, kind: str, identifier: str, path: str | Path, state: Any = None) -> Path:
        data: bytes = await self._call(calls.figure(kind, identifier, state))
        path = Path(path)
        path.write_bytes(data)
        return path

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.aclose()


class AsyncJobs:
    def __init__(self, client: AsyncClient) -> None:
        self._client = client

    async def submit(
        self,
        config: Any = None,
        *,
        name: str | None = None,
        preset: str = "default",
        idempotency_key: str | None = None,
    ) -> m.Job:
        return await self._client._call(calls.submit(config or {}, name, preset, idempotency_key))

    async def get(self, job_id: str) -> m.Job:
        return await self._client._call(calls.get_job(job_id))

    async def list(self, status: str | None = None, page_size: int = 50) -> AsyncIterator[m.Job]:
        async for job in self._client._every(
            lambda cursor: calls.list_jobs(status, cursor, page_size)
        ):
            yield job

    async def cancel(self, job_id: str) -> m.Job:
        return await self._client._call(calls.cancel(job_id))

    async def delete(self, job_id: str) -> None:
        await self._client._call(calls.delete_job(job_id))

    async def resume(self, job_id: str) -> m.Job:
        return await self._client._call(calls.resume(job_id))

    async def download_checkpoint(self, job_id: str, path: str | Path) -> m.CheckpointPolicy:
        data, episodes = await self._client._call(calls.checkpoint_policy(job_id))
        path = Path(path)
        path.write_bytes(data)
        return m.CheckpointPolicy(path=path, episodes_done=episodes)

    async def metrics(self, job_id: str) -> builtins.list[m.EpisodeMetric]:
        return await self._client._drive(flows.metrics(self._client._retries, job_id))

    async def metrics_csv(self, job_id: str) -> str:
        return await self._client._call(calls.metrics_csv(job_id))

    async def curve(self, job_id: str, points: int | None = None) -> m.Curve:
        return await self._client._call(calls.curve(job_id, points))

    async def attempts(self, job_id: str) -> builtins.list[m.Attempt]:
        return await self._client._call(calls.attempts(job_id))

    async def evaluation(self, job_id: str) -> m.Evaluation:
        return await self._client._call(calls.evaluation(job_id))

    async def wait(
        self,
        job_id: str,
        timeout: float | None = None,
        progress: bool = True,
        poll: float = 0.5,
        file: IO[str] | None = None,
    ) -> m.Job:
        flow = flows.wait_job(
            self._client._retries, job_id, timeout, poll, Progress(progress, file)
        )
        return await self._client._drive(flow)


class AsyncPolicies:
    def __init__(self, client: AsyncClient) -> None:
        self._client = client

    async def act(
        self,
        job_id: str,
        state: Any = None,
        theta: float | None = None,
        phi: float | None = None,
        *,
        observation: Any = None,
        preference: m.AxisName | None = None,
    ) -> m.Action:
        call = calls.act(job_id, state, theta, phi, observation, preference)
        return await self._client._call(call)

    async def act_batch(
        self,
        job_id: str,
        states: Any = None,
        theta: float | None = None,
        phi: float | None = None,
        *,
        observations: Any = None,
        preferences: Any = None,
        preference: m.AxisName | None = None,
    ) -> list[float]:
        call = calls.act_batch(job_id, states, observations, theta, phi, preferences, preference)
        return await self._client._call(call)

    async def rollout(
        self,
        job_id: str,
        state: Any,
        theta: float | None = None,
        phi: float | None = None,
        max_steps: int | None = None,
        *,
        preference: m.AxisName | None = None,
    ) -> m.Rollout:
        call = calls.rollout(job_id, state, theta, phi, max_steps, preference)
        return await self._client._call(call)

    async def front(self, job_id: str, state: Any = None) -> m.Front:
        return await self._client._call(calls.front(job_id, state))

    async def q_sets(self, job_id: str, rule: int, action: int | None = None) -> m.QSets:
        return await self._client._call(calls.q_sets(job_id, rule, action))

    async def download(self, job_id: str, path: str | Path) -> Path:
        data: bytes = await self._client._call(calls.download(job_id))
        path = Path(path)
        path.write_bytes(data)
        return path


class AsyncSweeps:
    def __init__(self, client: AsyncClient) -> None:
        self._client = client

    async def create(
        self,
        base: Any,
        grid: Mapping[str, builtins.list[Any]],
        *,
        name: str | None = None,
        preset: str = "default",
    ) -> m.Sweep:
        return await self._client._call(calls.create_sweep(base, grid, name, preset))

    async def get(self, sweep_id: str) -> m.Sweep:
        return await self._client._call(calls.get_sweep(sweep_id))

    async def list(self, page_size: int = 20) -> AsyncIterator[m.Sweep]:
        async for sweep in self._client._every(lambda cursor: calls.list_sweeps(cursor, page_size)):
            yield sweep

    async def cancel(self, sweep_id: str) -> m.Sweep:
        return await self._client._call(calls.cancel_sweep(sweep_id))

    async def delete(self, sweep_id: str) -> None:
        await self._client._call(calls.delete_sweep(sweep_id))

    async def wait(
        self,
        sweep_id: str,
        timeout: float | None = None,
        progress: bool = True,
        poll: float = 1.0,
        file: IO[str] | None = None,
    ) -> m.Sweep:
        flow = flows.wait_sweep(
            self._client._retries, sweep_id, timeout, poll, Progress(progress, file)
        )
        return await self._client._drive(flow)


# each client's resources, once their classes exist (`ClientBase.__init__` makes them)
Client._resources = (Jobs, Policies, Sweeps)
AsyncClient._resources = (AsyncJobs, AsyncPolicies, AsyncSweeps)
