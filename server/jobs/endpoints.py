"""/v1/jobs: thin routes over `server.jobs.service`."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response, StreamingResponse

from server.deps import DatabaseDep, JobID, SettingsDep, TokenDep
from server.figures import PNG, render
from server.jobs import service
from server.jobs.schemas import (
    AttemptList,
    CurveProbe,
    CurveRead,
    EvaluationRead,
    JobCreate,
    JobList,
    JobRead,
    MetricList,
)
from server.pagination import Cursor, JobsLimit, MetricsLimit
from server.problems import field_error, invalid
from server.states import JobStatus

router = APIRouter(prefix="/jobs", tags=["jobs"])

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,  # an empty key would be one key shared by every client that sends it
        max_length=255,
        description="resubmitting with the same key and body answers the same job, created once",
    ),
]


@router.post("", status_code=201, response_model=JobRead, summary="Submit a training job")
def submit_job(
    body: JobCreate,
    db: DatabaseDep,
    settings: SettingsDep,
    token: TokenDep,
    idempotency_key: IdempotencyKey = None,
) -> JSONResponse:
    submitted = service.submit(db, settings, body, idempotency_key, token.pk)
    headers = {"Idempotent-Replayed": "true"} if submitted.replayed else None
    return JSONResponse(submitted.job, status_code=submitted.status, headers=headers)


@router.get("", response_model=JobList, summary="List jobs, newest first")
def list_jobs(
    db: DatabaseDep,
    token: TokenDep,
    limit: JobsLimit,
    status: JobStatus | None = None,
    cursor: Cursor = None,
) -> JobList:
    """The jobs this token may see: its own (an admin or read-only token: every job)."""
    items, next_cursor = service.list_jobs(db, status, cursor, limit, token)
    return JobList(items=items, next_cursor=next_cursor)


@router.get("/{job_id}", response_model=JobRead, summary="A job's status and progress")
def get_job(job_id: JobID, db: DatabaseDep, token: TokenDep) -> JobRead:
    return service.get(db, job_id, token)


@router.post("/{job_id}/cancel", response_model=JobRead, summary="Cancel a job")
def cancel_job(job_id: JobID, db: DatabaseDep, token: TokenDep) -> JobRead:
    return service.cancel(db, job_id, token)


@router.delete(
    "/{job_id}",
    status_code=204,
    response_class=Response,
    summary="Delete a finished job and all it owns",
)
def delete_job(job_id: JobID, db: DatabaseDep, token: TokenDep, request: Request) -> Response:
    """Its policy, metrics, Q-sets, front, checkpoint, evaluation and attempts go with it; a
    queued or running job is a 409 (cancel it first)."""
    service.delete(db, job_id, token)
    request.app.state.policies.forget(job_id)
    return Response(status_code=204)


@router.post("/{job_id}/resume", response_model=JobRead, summary="Resume a cancelled or failed job")
def resume_job(job_id: JobID, db: DatabaseDep, settings: SettingsDep, token: TokenDep) -> JobRead:
    """Queued again; a worker continues it from its last checkpoint, to the result an
    uninterrupted run gives."""
    return service.resume(db, settings, job_id, token)


@router.get(
    "/{job_id}/checkpoint/policy",
    summary="The policy of the job's last checkpoint",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def checkpoint_policy(job_id: JobID, db: DatabaseDep, token: TokenDep) -> Response:
    """A policy file (`mofql.Policy.from_bytes` reads it) of a running, cancelled or failed
    job as of its last checkpoint; `Checkpoint-Episodes` says how many episodes it had done."""
    checkpoint = service.checkpoint_policy(db, job_id, token)
    episodes = checkpoint.episodes_done
    return Response(
        checkpoint.data,
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": (
                f'attachment; filename="policy-{job_id}-episode-{episodes}.npz"'
            ),
            "Checkpoint-Episodes": str(episodes),
        },
    )


@router.get("/{job_id}/metrics", response_model=MetricList, summary="Per-episode metrics")
def job_metrics(
    job_id: JobID, db: DatabaseDep, token: TokenDep, limit: MetricsLimit, cursor: Cursor = None
) -> MetricList:
    items, next_cursor = service.metrics(db, job_id, token, cursor, limit)
    return MetricList(items=items, next_cursor=next_cursor)


@router.get(
    "/{job_id}/metrics.csv",
    summary="Every episode's metrics as CSV",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {}}}},
)
def job_metrics_csv(job_id: JobID, db: DatabaseDep, token: TokenDep) -> StreamingResponse:
    """A header, then one row an episode in order: the columns of the JSON metrics (the
    return as `return_ep`, `return_et`, `return_eo`) and each probe value in a column of its
    own, empty on an episode without a probe. Streamed 10,000 episodes at a time."""
    return StreamingResponse(
        service.metrics_csv(db, job_id, token),
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="metrics-{job_id}.csv"'},
    )


@router.get("/{job_id}/attempts", response_model=AttemptList, summary="Every claim of the job")
def job_attempts(job_id: JobID, db: DatabaseDep, token: TokenDep) -> AttemptList:
    """Each time a worker claimed the job: which worker, from which episode (its checkpoint),
    when, and how it ended (succeeded, failed with its error, cancelled, released to another
    worker, paused by a storage fault (not counted against the attempts), lost when the
    worker's lease expired)."""
    return service.attempts(db, job_id, token)


@router.get(
    "/{job_id}/evaluation",
    response_model=EvaluationRead,
    summary="The stored evaluation of a succeeded job's policy",
)
def job_evaluation(job_id: JobID, db: DatabaseDep, token: TokenDep) -> EvaluationRead:
    """Greedy episodes of the policy from the harness's held-out starts at every preference,
    the front of their returns and the headline figures (409 until the job has succeeded)."""
    return service.evaluation(db, job_id, token)


@router.get("/{job_id}/curve", response_model=CurveRead, summary="Learning curve values")
def job_curve_values(
    job_id: JobID,
    db: DatabaseDep,
    token: TokenDep,
    settings: SettingsDep,
    points: Annotated[
        int | None,
        Query(ge=10, description="at most this many values (default and most: MOFQL_CURVE_POINTS)"),
    ] = None,
) -> CurveRead:
    """What curve.png draws, as numbers, in at most `points` values whatever the episodes
    (a running job too; 409 before its first episode): past that, the mean of each `stride`
    consecutive episodes and every m-th probe, averaged and thinned in the database."""
    most = settings.curve_points
    if points is not None and points > most:
        raise invalid(
            [field_error(["query", "points"], f"at most {most} (MOFQL_CURVE_POINTS)", "points")]
        )
    curve = service.curve(db, job_id, token, points or most)
    return CurveRead(
        episodes=curve.episodes,
        stride=curve.stride,
        global_hypervolume=curve.hypervolumes,
        probes=[CurveProbe(episode=e, probe=p) for e, p in curve.probes],
    )


@router.get("/{job_id}/curve.png", summary="Learning curve", response_class=Response, responses=PNG)
async def job_curve(job_id: JobID, db: DatabaseDep, token: TokenDep, request: Request) -> Response:
    """Global hypervolume per episode so far (a running job too), and beside it the probes
    of the policy: outcome rates at the axis preferences and their return hypervolume. A
    long job is drawn in at most `MOFQL_CURVE_POINTS` values (means of consecutive episodes)."""
    request.app.state.figures.check_room()  # a full queue is a 503 before anything is read
    points = request.app.state.settings.curve_points
    curve = await run_in_threadpool(service.curve, db, job_id, token, points)
    return await render(request, "curve_figure", *curve.figure_arguments())
