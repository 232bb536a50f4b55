"""The client's one exception hierarchy:

MofqlError
├── TransportError          the service could not be reached, or did not answer in time
│   ├── ConnectionFailed
│   └── Timeout
├── APIError                the service answered an error (a problem document)
│   ├── BadRequest          400: malformed request
│   ├── Unauthorized        401: a token is needed, or it is not valid
│   ├── NotFound            404
│   ├── Conflict            409: e.g. cancelling a finished job
│   ├── ValidationFailed    413, 422: bad fields (see `.errors`) or over a limit
│   └── ServerError         5xx
├── JobFailed               a waited-for job ended failed (`.job.error` says why)
├── JobCancelled            a waited-for job ended cancelled
└── WaitTimedOut            a wait ran out of time (`.job` is the last state seen)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from client._models import Job, Problem, Sweep


class MofqlError(Exception):
    """Any error of the mofql client."""


class TransportError(MofqlError):
    """The request did not get an answer."""


class ConnectionFailed(TransportError):
    pass


class Timeout(TransportError):
    pass


class APIError(MofqlError):
    """The service answered with an error status and a problem document."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.status = problem.status
        self.title = problem.title
        self.detail = problem.detail
        self.errors = list(problem.errors or [])
        super().__init__(self.message())

    def message(self) -> str:
        """One readable line: the detail, then each bad field with its message."""
        line = f"{self.status} {self.title}: {self.detail}".rstrip(": ")
        if self.errors:
            fields = "; ".join(f"{e.field}: {e.message}" for e in self.errors)
            line = f"{line} ({fields})"
        return line


class BadRequest(APIError):
    pass


class Unauthorized(APIError):
    pass


class NotFound(APIError):
    pass


class Conflict(APIError):
    pass


class ValidationFailed(APIError):
    pass


class ServerError(APIError):
    pass


class JobFailed(MofqlError):
    def __init__(self, job: Job) -> None:
        self.job = job
        super().__init__(f"job {job.id} failed: {job.error}")


class JobCancelled(MofqlError):
    def __init__(self, job: Job) -> None:
        self.job = job
        super().__init__(
            f"job {job.id} was cancelled after {job.progress.episode} of "
            f"{job.progress.total} episodes"
        )


class WaitTimedOut(MofqlError):
    def __init__(self, what: Job | Sweep, timeout: float, kind: str) -> None:
        # `kind` ("job" or "sweep") is given by the wait: an id's form is the service's own
        self.job = what
        self.timeout = timeout
        self.kind = kind
        super().__init__(f"{kind} {what.id} did not finish within {timeout:g} s")


def error_for(problem: Problem) -> APIError:
    by_status: dict[int, type[APIError]] = {
        400: BadRequest,
        401: Unauthorized,
        404: NotFound,
        409: Conflict,
        413: ValidationFailed,
        422: ValidationFailed,
    }
    if problem.status >= 500:
        return ServerError(problem)
    return by_status.get(problem.status, APIError)(problem)
