"""What the sync and the async client share: settings, how a call is built, when it is
retried and how long to wait, and how an answer becomes a model or an exception."""

from __future__ import annotations

import os
import random
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import httpx
from pydantic import BaseModel, ValidationError

from client._exceptions import ServerError, error_for
from client._models import GameState, Problem

T = TypeVar("T")
VERSION = "0.1.0"  # the client's (`client.__version__`), sent as its User-Agent
# where `mofql serve` listens by default (its MOFQL_HOST, MOFQL_PORT)
DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", "8000"
# a service listening on every address is reached at this machine's own
ANY_ADDRESS = {"0.0.0.0": "127.0.0.1", "::": "::1", "": "127.0.0.1"}
RETRY_STATUSES = frozenset({429, 500, 502, 503, 504})


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request: where, what, whether repeating it is safe, and how to read the answer."""

    method: str
    path: str
    parse: Callable[[httpx.Response], T]
    json: Any = None
    params: dict[str, Any] | None = None
    headers: dict[str, str] = field(default_factory=dict)
    retryable: bool = True  # a repeat changes nothing (a read, or a keyed submission)
    unhurried: bool = False  # its answer may take minutes (deleting a large sweep): no read timeout


def timeout_of(call: Call[Any], default: httpx.Timeout) -> httpx.Timeout:
    """The client's timeouts for `call`, without the read timeout if it is unhurried."""
    if not call.unhurried:
        return default
    return httpx.Timeout(connect=default.connect, read=None, write=default.write, pool=default.pool)


def model(cls: type[BaseModel]) -> Callable[[httpx.Response], Any]:
    return lambda response: cls.model_validate(response.json())


def default_url() -> str:
    """`MOFQL_URL`, else where `mofql serve` listens as the same environment configures it:
    `http://MOFQL_HOST:MOFQL_PORT` (127.0.0.1 and 8000 by default; a service on every
    address, 0.0.0.0 or ::, reached on this machine)."""
    url = os.environ.get("MOFQL_URL")
    if url:
        return url
    host = os.environ.get("MOFQL_HOST", DEFAULT_HOST).strip()
    host = ANY_ADDRESS.get(host, host)
    if ":" in host and not host.startswith("["):  # an IPv6 address, bracketed in a URL
        host = f"[{host}]"
    return f"http://{host}:{os.environ.get('MOFQL_PORT', DEFAULT_PORT).strip()}"


def settings(base_url: str | None, token: str | None) -> tuple[str, str | None]:
    """The service's URL and token: given, else `default_url()` / `MOFQL_TOKEN`."""
    url = base_url or default_url()
    return url.rstrip("/"), token if token is not None else os.environ.get("MOFQL_TOKEN")


def headers(token: str | None) -> dict[str, str]:
    out = {"User-Agent": f"mofql-client/{VERSION}", "Accept": "application/json"}
    if token:
        out["Authorization"] = f"Bearer {token}"
    return out


def backoff(attempt: int, retry_after: str | None, base: float, cap: float) -> float:
    """Seconds before retry `attempt` (0-based): the server's `Retry-After` when it gave one,
    else exponential backoff with full jitter."""
    if retry_after is not None:
        try:
            return min(cap, max(0.0, float(retry_after)))
        except ValueError:
            pass
    return random.uniform(0.0, min(cap, base * 2**attempt))


def should_retry(
    call: Call[Any], response: httpx.Response | None, attempt: int, limit: int
) -> bool:
    if not call.retryable or attempt >= limit:
        return False
    return response is None or response.status_code in RETRY_STATUSES


@dataclass(frozen=True)
class Retries:
    limit: int
    backoff_base: float
    backoff_max: float

    def __post_init__(self) -> None:
        if self.limit < 0:
            raise ValueError(f"max_retries must be at least 0, got {self.limit}")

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


class ClientBase:
    """What `Client` and `AsyncClient` set up alike: the URL and token (given, else
    `default_url()`, `MOFQL_TOKEN`), the retry policy, the httpx client of their kind
    (`_http_class`) and their resources (`_resources`: jobs, policies, sweeps)."""

    _http_class: type[httpx.Client] | type[httpx.AsyncClient]
    _resources: tuple[type, type, type]

    def __init__(
        self,
        base_url: str | None = None,
        token: str | None = None,
        timeout: float = 30.0,
        max_retries: int = 3,
        *,
        backoff_base: float = 0.25,
        backoff_max: float = 8.0,
        transport: Any = None,  # an httpx.BaseTransport (Client) or AsyncBaseTransport
    ) -> None:
        self._retries = Retries(max_retries, backoff_base, backoff_max)
        self.base_url, token = settings(base_url, token)
        self._http = self._http_class(
            base_url=self.base_url, headers=headers(token), timeout=timeout, transport=transport
        )
        jobs, policies, sweeps = self._resources
        self.jobs, self.policies, self.sweeps = jobs(self), policies(self), sweeps(self)


def result(call: Call[T], response: httpx.Response) -> T:
    """The parsed answer, or the `APIError` its problem document describes."""
    if response.is_success:
        return call.parse(response)
    try:
        problem = Problem.model_validate(response.json())
    except (ValueError, ValidationError):
        problem = Problem(
            status=response.status_code,
            title=response.reason_phrase,
            detail=response.text[:200] or "no detail",
        )
    error = error_for(problem)
    if response.status_code >= 500 and not isinstance(error, ServerError):
        error = ServerError(problem)
    raise error


def idempotency_key(key: str | None) -> str:
    return key or f"mofql-client-{uuid.uuid4().hex}"


def game_state(state: Any) -> dict[str, Any]:
    """A state as the service takes it, from a `GameState`, a mapping, or
    `((ex, ey, eh), (px, py[, ph]))`."""
    if isinstance(state, GameState):
        return state.model_dump(exclude_none=True)
    if isinstance(state, dict):
        return GameState.model_validate(state).model_dump(exclude_none=True)
    try:
        evader, pursuer = state
        return GameState.of(tuple(evader), tuple(pursuer)).model_dump(exclude_none=True)
    except (TypeError, ValueError, IndexError):
        raise ValueError(
            "a state is a GameState, a mapping {'evader': {...}, 'pursuer': {...}}, or "
            f"((evader x, y, heading), (pursuer x, y[, heading])); got {state!r}"
        ) from None
