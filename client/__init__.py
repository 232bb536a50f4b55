"""mofql client: drive the mofql training service from Python.

    from client import Client

    with Client("http://127.0.0.1:8000") as mofql:
        job = mofql.jobs.submit({"episodes": 200, "n_rays": 10}, name="first")
        job = mofql.jobs.wait(job.id)            # progress bar on a terminal
        action = mofql.policies.act(job.id, ((1, 5, 0), (3, 1)), theta=0.785, phi=0.785)
        print(action.steering)

`AsyncClient` offers the same calls, awaited. Errors are the exceptions of
`client._exceptions` (all `MofqlError`)."""

from client._base import VERSION
from client._client import (
    AsyncClient,
    AsyncJobs,
    AsyncPolicies,
    AsyncSweeps,
    Client,
    Jobs,
    Policies,
    Sweeps,
)
from client._exceptions import (
    APIError,
    BadRequest,
    Conflict,
    ConnectionFailed,
    JobCancelled,
    JobFailed,
    MofqlError,
    NotFound,
    ServerError,
    Timeout,
    TransportError,
    Unauthorized,
    ValidationFailed,
    WaitTimedOut,
)
from client._models import (
    Action,
    Attempt,
    AxisName,
    CheckpointPolicy,
    Curve,
    EpisodeMetric,
    Evaluation,
    FieldError,
    FiredRule,
    Front,
    GameState,
    Job,
    PreferenceEvaluation,
    Problem,
    Progress,
    QSets,
    Quality,
    RayQ,
    ReturnFront,
    Rollout,
    Sweep,
    SweepCell,
    Version,
)

__version__ = VERSION

__all__ = [
    "APIError",
    "Action",
    "AsyncClient",
    "AsyncJobs",
    "AsyncPolicies",
    "AsyncSweeps",
    "Attempt",
    "AxisName",
    "BadRequest",
    "CheckpointPolicy",
    "Client",
    "Conflict",
    "ConnectionFailed",
    "Curve",
    "EpisodeMetric",
    "Evaluation",
    "FieldError",
    "FiredRule",
    "Front",
    "GameState",
    "Job",
    "JobCancelled",
    "JobFailed",
    "Jobs",
    "MofqlError",
    "NotFound",
    "Policies",
    "PreferenceEvaluation",
    "Problem",
    "Progress",
    "QSets",
    "Quality",
    "RayQ",
    "ReturnFront",
    "Rollout",
    "ServerError",
    "Sweep",
    "SweepCell",
    "Sweeps",
    "Timeout",
    "TransportError",
    "Unauthorized",
    "ValidationFailed",
    "Version",
    "WaitTimedOut",
    "__version__",
]
