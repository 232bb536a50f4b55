"""Every query on jobs and what belongs to them. Status changes are conditional updates
whose allowed source states come from `states.SOURCES`, so no path can break the machine."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from datetime import datetime, timedelta
from typing import Any

import numpy as np
from sqlalchemy import delete, exists, func, insert, or_, select, update
from sqlalchemy.orm import Session

from server.jobs.states import RESUMABLE, SOURCES, TERMINAL, JobStatus
from server.models import (
    Checkpoint,
    EpisodeMetric,
    Evaluation,
    FrontPoint,
    IdempotencyKey,
    Job,
    JobAttempt,
    PolicyArtifact,
    QSetPoint,
    Sweep,
    utcnow,
)


class LeaseLost(Exception):
    """This worker no longer holds the job (its lease expired and another took it over)."""


def new_id(prefix: str) -> str:
    return f"{prefix}_{uuid.uuid4().hex}"


def _move(job_pk: int, target: JobStatus, *conditions: Any, **values: Any):
    """The conditional update that moves a job to `target`."""
    now = utcnow()
    return (
        update(Job)
        .where(Job.pk == job_pk, Job.status.in_(SOURCES[target]), *conditions)
        .values(status=target.value, updated_at=now, **values)
    )


# --- jobs ---
def add_job(
    session: Session,
    config: dict[str, Any],
    name: str | None,
    sweep_pk: int | None = None,
    sweep_cell: dict[str, Any] | None = None,
    token_pk: int | None = None,
) -> Job:
    job = Job(
        id=new_id("job"),
        name=name,
        status=JobStatus.queued.value,
        config=config,
        total_episodes=int(config["episodes"]),
        episodes_done=0,
        total_steps=0,
        wall_time=0.0,
        attempts=0,
        cancel_requested=False,
        sweep_pk=sweep_pk,
        sweep_cell=sweep_cell,
        token_pk=token_pk,
    )
    session.add(job)
    session.flush()
    return job


def queued_count(session: Session, token_pk: int | None) -> int:
    """The queued jobs submitted with the token `token_pk` (None: without a token)."""
    token = Job.token_pk.is_(None) if token_pk is None else Job.token_pk == token_pk
    query = select(func.count()).where(Job.status == JobStatus.queued.value, token)
    return int(session.scalar(query) or 0)


def get_job(session: Session, job_id: str) -> Job | None:
    return session.scalar(select(Job).where(Job.id == job_id))


def list_jobs(session: Session, status: str | None, before_pk: int | None, limit: int) -> list[Job]:
    """Newest first; `before_pk` is the cursor."""
    query = select(Job).order_by(Job.pk.desc()).limit(limit)
    if status is not None:
        query = query.where(Job.status == status)
    if before_pk is not None:
        query = query.where(Job.pk < before_pk)
    return list(session.scalars(query))


def get_job_by_pk(session: Session, job_pk: int) -> Job | None:
    return session.get(Job, job_pk)


def sweep_ids(session: Session, sweep_pks: set[int]) -> dict[int, str]:
    if not sweep_pks:
        return {}
    rows = session.execute(select(Sweep.pk, Sweep.id).where(Sweep.pk.in_(sweep_pks)))
    return {pk: sweep_id for pk, sweep_id in rows}


def cancel_queued(session: Session, job_pk: int) -> bool:
    now = utcnow()
    moved = session.execute(
        _move(
            job_pk,
            JobStatus.cancelled,
            Job.status == JobStatus.queued.value,
            finished_at=now,
            cancel_requested=True,
        )
    )
    return moved.rowcount == 1


def request_cancel(session: Session, job_pk: int) -> bool:
    """Ask a running job's worker to stop after its current episode."""
    done = session.execute(
        update(Job)
        .where(Job.pk == job_pk, Job.status == JobStatus.running.value)
        .values(cancel_requested=True, updated_at=utcnow())
    )
    return done.rowcount == 1


def resume(session: Session, job_pk: int) -> bool:
    """Queue a cancelled or failed job again, to continue from its checkpoint; its tries
    count afresh from here (`resumed_after_attempts`). False when it was in another state."""
    moved = session.execute(
        _move(
            job_pk,
            JobStatus.queued,
            Job.status.in_([s.value for s in RESUMABLE]),
            cancel_requested=False,
            error=None,
            finished_at=None,
            lease_owner=None,
            lease_expires_at=None,
            resumed_after_attempts=Job.attempts,
        )
    )
    return moved.rowcount == 1


def delete_finished(session: Session, *conditions: Any) -> list[str]:
    """Delete the finished jobs that meet `conditions` and everything they own, and return
    their ids. Their policy, metrics, Q-set points, front, checkpoint, evaluation and
    attempts go with them by the foreign keys' ON DELETE CASCADE (SQLite enforces them on
    the service's connections, `server.db`); the idempotency keys that answered them go
    too (a resubmission with such a key creates a new job), and so does a sweep left
    without jobs. A queued or running job is never deleted: the status is a condition of
    the delete itself."""
    deleted = session.execute(
        delete(Job)
        .where(Job.status.in_([s.value for s in TERMINAL]), *conditions)
        .returning(Job.id, Job.sweep_pk)
        .execution_options(synchronize_session=False)
    ).all()
    ids = [job_id for job_id, _ in deleted]
    if ids:
        session.execute(
            delete(IdempotencyKey)
            .where(IdempotencyKey.response["id"].as_string().in_(ids))
            .execution_options(synchronize_session=False)
        )
    delete_empty_sweeps(session, {sweep_pk for _, sweep_pk in deleted if sweep_pk is not None})
    return ids


def delete_empty_sweeps(session: Session, sweep_pks: set[int]) -> None:
    """Delete those of the sweeps `sweep_pks` that have no job left."""
    if sweep_pks:
        session.execute(
            delete(Sweep)
            .where(Sweep.pk.in_(sweep_pks), ~exists().where(Job.sweep_pk == Sweep.pk))
            .execution_options(synchronize_session=False)
        )


def finished_before(session: Session, moment: datetime) -> int | None:
    """The first submitted of the jobs that finished before `moment`, or None."""
    query = (
        select(Job.pk)
        .where(Job.status.in_([s.value for s in TERMINAL]), Job.finished_at < moment)
        .order_by(Job.pk)
        .limit(1)
    )
    return session.scalar(query)


# --- idempotency ---
def idempotent_answer(session: Session, key: str) -> IdempotencyKey | None:
    return session.get(IdempotencyKey, key)


def remember_answer(
    session: Session, key: str, request_hash: str, status_code: int, response: dict[str, Any]
) -> None:
    session.add(
        IdempotencyKey(
            key=key, request_hash=request_hash, status_code=status_code, response=response
        )
    )


# --- the worker's side ---
def claim(session: Session, worker_id: str, lease_seconds: float) -> Job | None:
    """Take the oldest queued job, or a running one whose lease expired, for `worker_id`.

    The update is conditional on the status and attempts that were read (every claim counts
    an attempt, so they are a version): two workers never both win a job, on any database.
    On PostgreSQL the candidate is also selected `FOR UPDATE SKIP LOCKED`, so a job another
    worker's open claim has locked is passed over instead of waited for, and workers claiming
    at once take different jobs. On SQLite a writing transaction holds the whole file
    (`BEGIN IMMEDIATE`), so claims run one after another anyway."""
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
        won = session.execute(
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
                started_at=func.coalesce(Job.started_at, now),
                updated_at=now,
            )
        )
        if won.rowcount == 1:
            session.refresh(job)
            return job
    return None


def latest_checkpoint(session: Session, job_pk: int) -> Checkpoint | None:
    return session.get(Checkpoint, job_pk)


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
    renewed = session.execute(
        update(Job)
        .where(Job.pk == job_pk, Job.lease_owner == owner, Job.status == JobStatus.running.value)
        .values(lease_expires_at=utcnow() + timedelta(seconds=lease_seconds))
    )
    return renewed.rowcount == 1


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
) -> None:
    """End the running job in `target` (a terminal state, or queued to release it). Its
    checkpoint goes once it has succeeded; a cancelled or failed job keeps its last."""
    now = utcnow()
    values: dict[str, Any] = {"lease_owner": None, "lease_expires_at": None}
    if target != JobStatus.queued:
        values["finished_at"] = now
    if error is not None:
        values["error"] = error
    moved = session.execute(
        _move(
            job_pk,
            target,
            Job.status == JobStatus.running.value,
            Job.lease_owner == worker_id,
            **values,
        )
    )
    if moved.rowcount != 1:
        raise LeaseLost(job_pk)
    result = "released" if target == JobStatus.queued else target.value
    _end_attempt(session, job_pk, result, error)
    if target == JobStatus.succeeded:  # a cancelled or failed job keeps it, to be resumed
        session.execute(delete(Checkpoint).where(Checkpoint.job_pk == job_pk))


def store_policy(
    session: Session,
    job_pk: int,
    data: bytes,
    q_sets: tuple[np.ndarray, np.ndarray],
    front: Sequence[dict[str, Any]],
    shape: tuple[int, int, int],
) -> None:
    """The policy file, its Q-set tables and its front at the default start state."""
    points, counts = q_sets
    n_rules, n_actions, n_rays = shape
    session.add(
        PolicyArtifact(
            job_pk=job_pk, data=data, n_rules=n_rules, n_actions=n_actions, n_rays=n_rays
        )
    )
    rule, action = np.nonzero(counts > 0)
    rows = [
        {
            "job_pk": job_pk,
            "rule": int(r),
            "action": int(a),
            "point": k,
            "q_ep": float(points[r, a, k, 0]),
            "q_et": float(points[r, a, k, 1]),
            "q_eo": float(points[r, a, k, 2]),
        }
        for r, a in zip(rule.tolist(), action.tolist(), strict=True)
        for k in range(int(counts[r, a]))
    ]
    for start in range(0, len(rows), 20_000):
        session.execute(insert(QSetPoint), rows[start : start + 20_000])
    session.execute(insert(FrontPoint), [{"job_pk": job_pk, **row} for row in front])


def store_evaluation(session: Session, job_pk: int, evaluation: dict[str, Any]) -> None:
    """The harness's evaluation of the job's policy, and its headline figures on the job."""
    session.add(Evaluation(job_pk=job_pk, data=evaluation))
    session.execute(update(Job).where(Job.pk == job_pk).values(quality=evaluation["headline"]))


# --- reading results ---
def metrics(session: Session, job_pk: int, start: int, limit: int) -> list[EpisodeMetric]:
    return list(
        session.scalars(
            select(EpisodeMetric)
            .where(EpisodeMetric.job_pk == job_pk, EpisodeMetric.episode >= start)
            .order_by(EpisodeMetric.episode)
            .limit(limit)
        )
    )


def policy_data(session: Session, job_pk: int) -> bytes | None:
    return session.scalar(select(PolicyArtifact.data).where(PolicyArtifact.job_pk == job_pk))


def evaluation_data(session: Session, job_pk: int) -> dict[str, Any] | None:
    return session.scalar(select(Evaluation.data).where(Evaluation.job_pk == job_pk))


def q_set_points(session: Session, job_pk: int, rule: int, action: int | None) -> list[QSetPoint]:
    query = select(QSetPoint).where(QSetPoint.job_pk == job_pk, QSetPoint.rule == rule)
    if action is not None:
        query = query.where(QSetPoint.action == action)
    return list(session.scalars(query.order_by(QSetPoint.action, QSetPoint.point)))


def front_points(session: Session, job_pk: int) -> list[FrontPoint]:
    return list(
        session.scalars(
            select(FrontPoint).where(FrontPoint.job_pk == job_pk).order_by(FrontPoint.ray)
        )
    )


def attempts(session: Session, job_pk: int) -> list[JobAttempt]:
    return list(
        session.scalars(
            select(JobAttempt).where(JobAttempt.job_pk == job_pk).order_by(JobAttempt.attempt)
        )
    )
