"""Every query on jobs and what belongs to them. Status changes are conditional updates
whose allowed source states come from `states.SOURCES`, so no path can break the machine."""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from datetime import datetime
from typing import Any, cast

from sqlalchemy import CursorResult, Executable, Update, delete, exists, func, or_, select, update
from sqlalchemy.orm import Session

from server.models import (
    Checkpoint,
    EpisodeMetric,
    Evaluation,
    IdempotencyKey,
    Job,
    JobAttempt,
    Sweep,
    utcnow,
)
from server.states import RESUMABLE, SOURCES, TERMINAL, JobStatus


def new_id(prefix: str) -> str:
    return f"{prefix}_{uuid.uuid4().hex}"


def rows_matched(session: Session, statement: Executable) -> int:
    """The rows an UPDATE or DELETE matched. The ORM answers these with a `CursorResult`
    (SQLAlchemy's docs), though `Session.execute` is typed as returning a `Result`
    (sqlalchemy#9185)."""
    return cast(CursorResult[Any], session.execute(statement)).rowcount


def move(job_pk: int, target: JobStatus, *conditions: Any, **values: Any) -> Update:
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


def get_job(session: Session, job_id: str, *conditions: Any) -> Job | None:
    """The job of that id, if it meets `conditions` (whose it is:
    `server.auth.repository.owned`)."""
    return session.scalar(select(Job).where(Job.id == job_id, *conditions))


def list_jobs(
    session: Session, status: str | None, before_pk: int | None, limit: int, *conditions: Any
) -> list[Job]:
    """Newest first; `before_pk` is the cursor; only those that meet `conditions`."""
    query = select(Job).where(*conditions).order_by(Job.pk.desc()).limit(limit)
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
    moved = rows_matched(
        session,
        move(
            job_pk,
            JobStatus.cancelled,
            Job.status == JobStatus.queued.value,
            finished_at=now,
            cancel_requested=True,
        ),
    )
    return moved == 1


def request_cancel(session: Session, job_pk: int) -> bool:
    """Ask a running job's worker to stop after its current episode."""
    done = rows_matched(
        session,
        update(Job)
        .where(Job.pk == job_pk, Job.status == JobStatus.running.value)
        .values(cancel_requested=True, updated_at=utcnow()),
    )
    return done == 1


def resume(session: Session, job_pk: int) -> bool:
    """Queue a cancelled or failed job again, to continue from its checkpoint; its tries
    count afresh from here (`resumed_after_attempts`). False when it was in another state."""
    moved = rows_matched(
        session,
        move(
            job_pk,
            JobStatus.queued,
            Job.status.in_([s.value for s in RESUMABLE]),
            cancel_requested=False,
            error=None,
            finished_at=None,
            lease_owner=None,
            lease_expires_at=None,
            resumed_after_attempts=Job.attempts,
        ),
    )
    return moved == 1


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
def idempotent_answer(session: Session, key: str, token_pk: int | None) -> IdempotencyKey | None:
    """The token's answer to the key `key` (`token_pk` None: the key as used without a token)."""
    column = IdempotencyKey.token_pk
    token = column.is_(None) if token_pk is None else column == token_pk
    return session.scalar(select(IdempotencyKey).where(IdempotencyKey.key == key, token))


def remember_answer(
    session: Session,
    key: str,
    token_pk: int | None,
    request_hash: str,
    status_code: int,
    response: dict[str, Any],
) -> None:
    session.add(
        IdempotencyKey(
            key=key,
            token_pk=token_pk,
            request_hash=request_hash,
            status_code=status_code,
            response=response,
        )
    )


def latest_checkpoint(session: Session, job_pk: int) -> Checkpoint | None:
    return session.get(Checkpoint, job_pk)


def _non_finite(value: Any, path: str = "evaluation") -> str | None:
    """The path of the first number in `value` (JSON types) that is NaN or infinite."""
    if isinstance(value, float) and not math.isfinite(value):
        return f"{path} = {value!r}"
    if isinstance(value, dict):
        items: Any = value.items()
    elif isinstance(value, list | tuple):
        items = enumerate(value)
    else:
        return None
    for key, item in items:
        found = _non_finite(item, f"{path}[{key!r}]" if isinstance(key, int) else f"{path}.{key}")
        if found is not None:
            return found
    return None


def store_evaluation(session: Session, job_pk: int, evaluation: dict[str, Any]) -> None:
    """The harness's evaluation of the job's policy, and its headline figures on the job;
    refused (ValueError) if it holds a number JSON cannot carry, which no client could read."""
    found = _non_finite(evaluation)
    if found is not None:
        raise ValueError(f"the policy's evaluation holds a non-finite number ({found}): not stored")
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


def curve_series(
    session: Session, job_pk: int, points: int, probe_every: int
) -> tuple[int, int, list[float], list[tuple[int, dict[str, float]]]]:
    """A job's learning curve in at most `points` values, whatever its episodes: the
    episodes done, `stride` and the mean global hypervolume of each `stride` consecutive
    episodes (stride 1: every episode), and at most `points` of its probes (every probe, or
    every m-th). Averaged and thinned in SQL, so memory and time stay bounded by `points`."""
    done = session.scalar(
        select(func.count()).select_from(EpisodeMetric).where(EpisodeMetric.job_pk == job_pk)
    )
    stride = max(1, -(-int(done or 0) // points))
    bucket = EpisodeMetric.episode // stride
    means = session.execute(
        select(func.avg(EpisodeMetric.global_hypervolume))
        .where(EpisodeMetric.job_pk == job_pk)
        .group_by(bucket)
        .order_by(bucket)
    ).scalars()
    hypervolumes = [float(v) for v in means]
    probed = select(EpisodeMetric.episode, EpisodeMetric.probe).where(
        EpisodeMetric.job_pk == job_pk, EpisodeMetric.probe.is_not(None)
    )
    if probe_every > 0:
        # the probes fall on episodes e with (e + 1) % probe_every == 0: keep every m-th
        every = probe_every * max(1, -(-int(done or 0) // (probe_every * points)))
        probed = probed.where((EpisodeMetric.episode + 1) % every == 0)
    rows = session.execute(probed.order_by(EpisodeMetric.episode).limit(points)).all()
    probes = [(int(e), cast(dict[str, float], p)) for e, p in rows]  # `probed`: not NULL
    return int(done or 0), stride, hypervolumes, probes


def evaluation_data(session: Session, job_pk: int) -> dict[str, Any] | None:
    return session.scalar(select(Evaluation.data).where(Evaluation.job_pk == job_pk))


def attempts(session: Session, job_pk: int) -> list[JobAttempt]:
    return list(
        session.scalars(
            select(JobAttempt).where(JobAttempt.job_pk == job_pk).order_by(JobAttempt.attempt)
        )
    )


# --- what the job events poll reads (server/jobs/events.py) ---
# the columns that change whenever a job does, as the poll compares them
SIGNATURE = (Job.status, Job.episodes_done, Job.updated_at, Job.cancel_requested, Job.attempts)
UNFINISHED = (JobStatus.queued.value, JobStatus.running.value)


def signatures(
    session: Session, *, unfinished_or_after: int | None = None, pks: Sequence[int] | None = None
) -> list[tuple[int, str, int | None, tuple[Any, ...]]]:
    """(pk, id, token_pk, signature) of every job; or of those queued, running or with a
    primary key above `unfinished_or_after`; or of those of `pks`."""
    query = select(Job.pk, Job.id, Job.token_pk, *SIGNATURE)
    if unfinished_or_after is not None:
        query = query.where(or_(Job.status.in_(UNFINISHED), Job.pk > unfinished_or_after))
    if pks is not None:
        query = query.where(Job.pk.in_(pks))
    return [
        (pk, job_id, token_pk, tuple(rest))
        for pk, job_id, token_pk, *rest in session.execute(query)
    ]


def count_jobs(session: Session) -> int:
    return int(session.scalar(select(func.count()).select_from(Job)) or 0)


def job_pks(session: Session) -> set[int]:
    return set(session.scalars(select(Job.pk)))


def jobs_by_pk(session: Session, pks: Sequence[int]) -> list[Job]:
    return list(session.scalars(select(Job).where(Job.pk.in_(pks))))
