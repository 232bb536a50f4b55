"""The worker's side of the database: the workers table (registration, heartbeats; who is
alive and ready is /readyz's question, `server.health`), the queue (claims), leases,
attempts, checkpoints written and jobs finished."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import timedelta
from typing import Any

from sqlalchemy import delete, func, insert, or_, select, update
from sqlalchemy.orm import Session

from server.jobs.repository import move, rows_matched
from server.models import Checkpoint, EpisodeMetric, Job, JobAttempt, Worker, utcnow
from server.states import JobStatus


def register(session: Session, worker_id: str, host: str, pid: int, ready: bool = True) -> None:
    """A new worker; `ready=False` for one that warms up first (then `ready` when it has)."""
    session.add(Worker(id=worker_id, host=host, pid=pid, ready_at=utcnow() if ready else None))


def ready(session: Session, worker_id: str) -> None:
    session.execute(
        update(Worker)
        .where(Worker.id == worker_id)
        .values(ready_at=utcnow(), heartbeat_at=utcnow())
    )


def heartbeat(session: Session, worker_id: str, job_pk: int | None) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(heartbeat_at=utcnow(), job_pk=job_pk)
    )


def stopped(session: Session, worker_id: str) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(stopped_at=utcnow(), job_pk=None)
    )


def get(session: Session, worker_id: str) -> Worker | None:
    return session.get(Worker, worker_id)


# --- the queue and leases ---
class LeaseLost(Exception):
    """This worker no longer holds the job (its lease expired and another took it over)."""


def claim(session: Session, worker_id: str, lease_seconds: float) -> Job | None:
    """Take the oldest queued job, or a running one whose lease expired, for `worker_id`.

    The update is conditional on the status and attempts that were read (every claim counts
    an attempt, so they are a version): two workers never both win a job, on any database.
    On PostgreSQL the candidate is also selected `FOR UPDATE SKIP LOCKED`, so a job another
    worker's open claim has locked is passed over instead of waited for, and workers claiming
    at once take different jobs. On SQLite a writing transaction holds the whole file
    (`BEGIN IMMEDIATE`), so claims run one after another anyway.

    A claim's moment is never before the job's creation: the clock is read again once the
    candidates are read (on SQLite the claim may have waited for the file meanwhile, while
    the job was submitted), and a job created by an API whose clock runs ahead of this
    worker's starts at its creation, so `started_at >= created_at` always (the lease keeps
    this worker's clock, by which it is renewed)."""
    now = utcnow()
    claimable = or_(
        Job.status == JobStatus.queued.value,
        (Job.status == JobStatus.running.value) & (Job.lease_expires_at < now),
    )
    candidates = select(Job).where(claimable).order_by(Job.pk)
    if session.get_bind().dialect.name == "postgresql":
        candidates = candidates.limit(1).with_for_update(skip_locked=True)
    else:
        candidates = candidates.limit(8)
    for job in session.scalars(candidates):
        now = utcnow()
        started = max(now, job.created_at)
        won = rows_matched(
            session,
            update(Job)
            .where(
                Job.pk == job.pk,
                Job.status == job.status,
                Job.attempts == job.attempts,  # every claim counts, so this is a version
            )
            .values(
                status=JobStatus.running.value,
                lease_owner=worker_id,
                lease_expires_at=now + timedelta(seconds=lease_seconds),
                attempts=Job.attempts + 1,
                started_at=func.coalesce(Job.started_at, started),
                updated_at=started,
            ),
        )
        if won == 1:
            session.refresh(job)
            return job
    return None


def begin_attempt(session: Session, job: Job, worker_id: str, resumed_from: int) -> None:
    """Record the attempt; drop the metrics after the checkpoint (they will be redone)."""
    session.execute(
        delete(EpisodeMetric).where(
            EpisodeMetric.job_pk == job.pk, EpisodeMetric.episode >= resumed_from
        )
    )
    last = session.scalar(
        select(EpisodeMetric)
        .where(EpisodeMetric.job_pk == job.pk)
        .order_by(EpisodeMetric.episode.desc())
        .limit(1)
    )
    session.execute(
        update(Job)
        .where(Job.pk == job.pk)
        .values(
            episodes_done=resumed_from,
            latest_global_hypervolume=None if last is None else last.global_hypervolume,
        )
    )
    session.execute(
        update(JobAttempt)
        .where(JobAttempt.job_pk == job.pk, JobAttempt.ended_at.is_(None))
        .values(ended_at=utcnow(), result="lost", error="the worker's lease expired")
    )
    session.add(
        JobAttempt(
            job_pk=job.pk, attempt=job.attempts, worker_id=worker_id, resumed_from=resumed_from
        )
    )


def record_episodes(
    session: Session,
    job_pk: int,
    worker_id: str,
    lease_seconds: float,
    rows: Sequence[dict[str, Any]],
    steps: int,
    wall_time: float,
) -> bool:
    """Write episode metrics and extend the lease; return whether cancel was requested.
    Raises `LeaseLost` when this worker no longer holds the job."""
    now = utcnow()
    values: dict[str, Any] = {
        "lease_expires_at": now + timedelta(seconds=lease_seconds),
        "updated_at": now,
        "total_steps": Job.total_steps + steps,
        "wall_time": Job.wall_time + wall_time,
    }
    if rows:
        values["episodes_done"] = rows[-1]["episode"] + 1
        values["latest_global_hypervolume"] = rows[-1]["global_hypervolume"]
    cancel = session.execute(
        update(Job)
        .where(
            Job.pk == job_pk,
            Job.lease_owner == worker_id,
            Job.status == JobStatus.running.value,
        )
        .values(**values)
        .returning(Job.cancel_requested)
    ).scalar()
    if cancel is None:
        raise LeaseLost(job_pk)
    if rows:
        session.execute(insert(EpisodeMetric), [{"job_pk": job_pk, **row} for row in rows])
    return bool(cancel)


def renew_lease(session: Session, job_pk: int, owner: str, lease_seconds: float) -> bool:
    """Extend `owner`'s lease of a running job; False when it no longer holds it."""
    renewed = rows_matched(
        session,
        update(Job)
        .where(Job.pk == job_pk, Job.lease_owner == owner, Job.status == JobStatus.running.value)
        .values(lease_expires_at=utcnow() + timedelta(seconds=lease_seconds)),
    )
    return renewed == 1


def expire_lease(session: Session, job_pk: int, owner: str) -> None:
    """Let the job be claimed again now: its holder is known to be gone."""
    session.execute(
        update(Job)
        .where(Job.pk == job_pk, Job.lease_owner == owner, Job.status == JobStatus.running.value)
        .values(lease_expires_at=utcnow() - timedelta(seconds=1))
    )


def cancel_requested(session: Session, job_pk: int) -> bool:
    return bool(session.scalar(select(Job.cancel_requested).where(Job.pk == job_pk)))


def save_checkpoint(session: Session, job_pk: int, episodes_done: int, data: bytes) -> None:
    checkpoint = session.get(Checkpoint, job_pk)
    if checkpoint is None:
        session.add(Checkpoint(job_pk=job_pk, episodes_done=episodes_done, data=data))
    else:
        checkpoint.episodes_done, checkpoint.data = episodes_done, data
        checkpoint.created_at = utcnow()


def _end_attempt(session: Session, job_pk: int, result: str, error: str | None = None) -> None:
    session.execute(
        update(JobAttempt)
        .where(JobAttempt.job_pk == job_pk, JobAttempt.ended_at.is_(None))
        .values(ended_at=utcnow(), result=result, error=error)
    )


def finish(
    session: Session,
    job_pk: int,
    worker_id: str,
    target: JobStatus,
    error: str | None = None,
    counted: bool = True,
) -> None:
    """End the running job in `target` (a terminal state, or queued to release it). Its
    checkpoint goes once it has succeeded; a cancelled or failed job keeps its last.
    `counted=False` releases it without counting this attempt against `max_attempts` (a
    storage fault ended it: `server.storage`), its attempt's result "paused"."""
    now = utcnow()
    values: dict[str, Any] = {"lease_owner": None, "lease_expires_at": None}
    if not counted:
        values["resumed_after_attempts"] = Job.resumed_after_attempts + 1
    if target != JobStatus.queued:
        values["finished_at"] = now
    if error is not None:
        values["error"] = error
    moved = rows_matched(
        session,
        move(
            job_pk,
            target,
            Job.status == JobStatus.running.value,
            Job.lease_owner == worker_id,
            **values,
        ),
    )
    if moved != 1:
        raise LeaseLost(job_pk)
    result = target.value if target != JobStatus.queued else "released" if counted else "paused"
    _end_attempt(session, job_pk, result, error)
    if target == JobStatus.succeeded:  # a cancelled or failed job keeps it, to be resumed
        session.execute(delete(Checkpoint).where(Checkpoint.job_pk == job_pk))
