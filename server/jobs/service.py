"""What the jobs routes do, between the HTTP layer and the repository."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from mofql.config import TrainConfig
from mofql.cost import Cost, estimate, format_bytes
from mofql.evaluation import PROBE_KEYS
from mofql.policy import Policy
from mofql.train import Checkpoint
from server.auth import TokenIdentity
from server.auth.repository import owned
from server.db import Database
from server.jobs import repository
from server.jobs.journal import job_event
from server.jobs.schemas import (
    AttemptList,
    AttemptRead,
    EpisodeMetricRead,
    EvaluationRead,
    JobCreate,
    JobRead,
    Progress,
    Quality,
)
from server.models import Job, aware, utcnow
from server.pagination import decode_cursor, encode_cursor, split_page
from server.problems import Problem, conflict, field_error, invalid, not_found
from server.settings import Settings
from server.states import RESUMABLE, TERMINAL, JobStatus


def make_config(
    values: dict[str, Any], preset: str, settings: Settings, where: str = "config"
) -> tuple[TrainConfig, Cost]:
    """The core's config of a checked body and its estimated cost, with the core's own
    cross-field checks and the service's limits as 422 problems naming the field."""
    try:
        config = TrainConfig.preset(preset, **values)
    except ValueError as error:
        message = str(error).removeprefix("invalid training config: ")
        raise invalid([field_error([where], message, "value_error")]) from None
    errors = []
    if config.episodes > settings.max_episodes:
        errors.append(
            field_error(
                [where, "episodes"],
                f"at most {settings.max_episodes} episodes are allowed on this server",
                "limit",
            )
        )
    if config.n_rays > settings.max_rays:
        errors.append(
            field_error(
                [where, "n_rays"],
                f"at most {settings.max_rays} rays are allowed on this server",
                "limit",
            )
        )
    if errors:
        raise invalid(errors)
    cost = estimate(config)
    cost_errors(cost, settings, where)
    return config, cost


def cost_errors(cost: Cost, settings: Settings, where: str) -> None:
    """422 when a job's estimated memory or time (`mofql.cost`) is over the server's
    limits, naming the fields that drive it and the estimate."""
    errors = []
    if cost.memory_bytes > settings.max_job_memory_bytes:
        errors.append(
            field_error(
                [where],
                f"this job would need {cost.describe()} (its Q-tables alone "
                f"{format_bytes(cost.table_bytes)}: rules x n_actions x n_rays, the rules "
                "set by the *_sets fields; its metrics grow with episodes); this server "
                f"allows {format_bytes(settings.max_job_memory_bytes)} per job",
                "cost",
            )
        )
    elif 0 < settings.policy_cache_bytes < cost.table_bytes:  # a job that fits, its policy not
        errors.append(
            field_error(
                [where],
                f"this job's policy would hold {format_bytes(cost.table_bytes)} in memory "
                "(its Q-tables: rules x n_actions x n_rays, the rules set by the *_sets "
                "fields), more than this server keeps of policies "
                f"({format_bytes(settings.policy_cache_bytes)}, MOFQL_POLICY_CACHE_BYTES): "
                "every query would read it anew",
                "cost",
            )
        )
    if cost.seconds > settings.max_job_seconds:
        errors.append(
            field_error(
                [where],
                f"this job could need {cost.describe()} (episodes x max_steps / "
                "decision_interval decisions, each costing with n_rays, n_actions and the "
                "fired rules; and eval_starts per episode); this server allows "
                f"{settings.max_job_seconds / 3600:.1f} hours of one core per job",
                "cost",
            )
        )
    if errors:
        raise invalid(errors)


QUOTA_RETRY_SECONDS = 60


def check_quota(session: Session, settings: Settings, token_pk: int | None, adding: int) -> None:
    """429 when `adding` more queued jobs would put the token's over
    `MOFQL_MAX_QUEUED_JOBS_PER_TOKEN` (counted in the transaction that adds them)."""
    queued = repository.queued_count(session, token_pk)
    most = settings.max_queued_jobs_per_token
    if queued + adding > most:
        whose = "this token has" if token_pk is not None else "there are"
        raise Problem(
            429,
            "Too Many Requests",
            f"{whose} {queued} queued jobs and this request adds {adding}; at most {most} "
            "may wait at once: retry when some have started, or cancel some",
            "urn:mofql:quota",
            headers={"Retry-After": str(QUOTA_RETRY_SECONDS)},
        )


def to_read(job: Job, sweep_id: str | None = None) -> JobRead:
    return JobRead(
        id=job.id,
        name=job.name,
        status=job.status,  # type: ignore[arg-type]
        config=job.config,
        progress=Progress(
            episode=job.episodes_done,
            total=job.total_episodes,
            global_hypervolume=job.latest_global_hypervolume,
        ),
        steps=job.total_steps,
        wall_time=job.wall_time,
        attempts=job.attempts,
        cancel_requested=job.cancel_requested,
        error=job.error,
        sweep_id=sweep_id,
        quality=None if job.quality is None else Quality.model_validate(job.quality),
        created_at=aware(job.created_at),
        started_at=aware(job.started_at),
        finished_at=aware(job.finished_at),
        updated_at=aware(job.updated_at),
    )


def _read(session: Session, job: Job) -> JobRead:
    sweep = repository.sweep_ids(session, {job.sweep_pk} if job.sweep_pk else set())
    return to_read(job, sweep.get(job.sweep_pk) if job.sweep_pk else None)


@dataclass(frozen=True)
class Submitted:
    """The answer to a submission: its status, the job, and whether it replays an earlier
    submission with the same Idempotency-Key."""

    status: int
    job: dict[str, Any]
    replayed: bool


def submit(
    db: Database,
    settings: Settings,
    body: JobCreate,
    idempotency_key: str | None,
    token_pk: int | None = None,
) -> Submitted:
    """Create a job of the token `token_pk`; with a key, a resubmission of the same body by
    the same token gets the first answer's status and the same job, as it is now, and
    creates nothing. A key is the token's own: another token's "k" is another key."""
    config, _ = make_config(body.config.model_dump(exclude_unset=True), body.preset, settings)
    values = config.to_dict()
    request_hash = hashlib.sha256(
        json.dumps({"config": values, "name": body.name}, sort_keys=True).encode()
    ).hexdigest()

    def replay(session: Session) -> Submitted | None:
        stored = repository.idempotent_answer(session, idempotency_key, token_pk)  # type: ignore[arg-type]
        if stored is None:
            return None
        if stored.request_hash != request_hash:
            raise Problem(
                422,
                "Unprocessable Content",
                "this Idempotency-Key was already used with another request body",
                "urn:mofql:idempotency-key-reused",
            )
        # the first answer's status, and the job as it is now (not as first stored)
        job = repository.get_job(session, stored.response["id"])
        answer = stored.response if job is None else _read(session, job).model_dump(mode="json")
        return Submitted(stored.status_code, answer, replayed=True)

    def create(session: Session) -> Submitted:
        if idempotency_key is not None:
            earlier = replay(session)
            if earlier is not None:
                return earlier
        check_quota(session, settings, token_pk, 1)
        job = repository.add_job(session, values, body.name, token_pk=token_pk)
        answer = to_read(job).model_dump(mode="json")
        if idempotency_key is not None:
            repository.remember_answer(
                session, idempotency_key, token_pk, request_hash, 201, answer
            )
        return Submitted(201, answer, replayed=False)

    try:
        submitted = db.transaction(create)
    except IntegrityError:  # the same key, submitted at the same moment by another request
        with db.read() as session:
            earlier = replay(session)
        if earlier is None:
            raise
        return earlier
    if not submitted.replayed:
        job_event(submitted.job["id"], "submitted", submitted.job["name"])
    return submitted


def get(db: Database, job_id: str, token: TokenIdentity) -> JobRead:
    with db.read() as session:
        return _read(session, job_or_404(session, job_id, token))


def job_or_404(session: Session, job_id: str, token: TokenIdentity) -> Job:
    """The job, if `token` may see it (`TokenIdentity.owns`); else the same 404 as for a job
    that does not exist, so that no token learns of another's jobs. Every route that names
    a job finds it here."""
    job = repository.get_job(session, job_id, owned(token, Job.token_pk))
    if job is None:
        raise not_found("job", job_id)
    return job


def list_jobs(
    db: Database, status: JobStatus | None, cursor: str | None, limit: int, token: TokenIdentity
) -> tuple[list[JobRead], str | None]:
    """The jobs `token` may see, newest first."""
    before = decode_cursor(cursor)
    with db.read() as session:
        rows = repository.list_jobs(
            session,
            status.value if status else None,
            before,
            limit + 1,
            owned(token, Job.token_pk),
        )
        page, more = split_page(rows, limit)
        sweeps = repository.sweep_ids(session, {j.sweep_pk for j in page if j.sweep_pk})
        items = [to_read(j, sweeps.get(j.sweep_pk) if j.sweep_pk else None) for j in page]
    return items, encode_cursor(page[-1].pk) if more else None


def cancel_unfinished(session: Session, job: Job) -> None:
    """Cancel a queued or running job in `session`'s transaction: a queued one ends
    cancelled at once, a running one gets `cancel_requested` and its worker stops after
    the current episode, keeping its checkpoint (what a sweep's cancel does to each cell)."""
    if not repository.cancel_queued(session, job.pk):
        repository.request_cancel(session, job.pk)


def cancel(db: Database, job_id: str, token: TokenIdentity) -> JobRead:
    """Queued: cancelled at once. Running: its worker stops after the current episode.
    Finished: 409."""

    def work(session: Session) -> JobRead:
        job = job_or_404(session, job_id, token)
        if job.status in TERMINAL:
            raise conflict(f"job {job_id} is already {job.status}; it cannot be cancelled")
        cancel_unfinished(session, job)
        session.refresh(job)
        return _read(session, job)

    job = db.transaction(work)
    # a running job's worker says when it has stopped
    job_event(job.id, "cancelled" if job.status == "cancelled" else "cancel requested", job.name)
    return job


def delete(db: Database, job_id: str, token: TokenIdentity) -> None:
    """Delete a finished job and everything it owns; a queued or running one is a 409."""

    def work(session: Session) -> None:
        job = job_or_404(session, job_id, token)
        # the status is a condition of the delete, so a job resumed meanwhile stays
        if not repository.delete_finished(session, Job.pk == job.pk):
            session.refresh(job)
            raise conflict(
                f"job {job_id} is {job.status}: only a finished job can be deleted; cancel it "
                f"first (POST /v1/jobs/{job_id}/cancel) and delete it once it has stopped"
            )

    db.transaction(work)


def resume(db: Database, settings: Settings, job_id: str, token: TokenIdentity) -> JobRead:
    """Queue a cancelled or failed job again; a worker continues it from its last
    checkpoint (from the start if it has none). Any other state is a 409."""

    def work(session: Session) -> JobRead:
        job = job_or_404(session, job_id, token)
        if job.status not in RESUMABLE:
            raise conflict(
                f"job {job_id} is {job.status}: only a cancelled or failed job can be resumed"
            )
        check_quota(session, settings, job.token_pk, 1)  # it joins its submitter's queue
        if not repository.resume(session, job.pk):
            session.refresh(job)
            raise conflict(f"job {job_id} is {job.status}: it was changed meanwhile")
        session.refresh(job)
        return _read(session, job)

    job = db.transaction(work)
    job_event(job.id, "resumed", job.name)
    return job


@dataclass(frozen=True)
class CheckpointPolicy:
    """The policy file of a job's last checkpoint, and the episodes it had done then."""

    data: bytes
    episodes_done: int


def checkpoint_policy(db: Database, job_id: str, token: TokenIdentity) -> CheckpointPolicy:
    """The policy of a job's latest checkpoint as a policy file (`Policy.to_bytes`), for a
    running, cancelled or failed job; 409 when it has none."""
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        stored = repository.latest_checkpoint(session, job.pk)
        if stored is None:
            if job.status == JobStatus.succeeded:
                raise conflict(
                    f"job {job_id} succeeded and its checkpoints are gone: download its "
                    f"policy (GET /v1/policies/{job_id}/download)"
                )
            raise conflict(
                f"job {job_id} is {job.status} with {job.episodes_done} episodes done and has "
                "no checkpoint yet (a worker saves one every MOFQL_CHECKPOINT_EVERY episodes)"
            )
        data = stored.data
    try:
        checkpoint = Checkpoint.from_bytes(data)
    except ValueError as error:
        raise conflict(f"job {job_id}'s checkpoint cannot be read: {error}") from None
    policy = Policy(checkpoint.config, checkpoint.tables)
    return CheckpointPolicy(policy.to_bytes(), checkpoint.episodes_done)


def delete_expired(db: Database, older_than: timedelta) -> str | None:
    """Delete one job that finished more than `older_than` ago (and its sweep, if that
    leaves it without jobs); its id, or None when there is none. One job a transaction:
    deleting a large job's rows takes up to a second on SQLite (H = 10 with full Q-sets),
    whose write lock the workers need meanwhile."""
    moment = utcnow() - older_than

    def oldest(session: Session) -> str | None:
        job_pk = repository.finished_before(session, moment)
        if job_pk is None:
            return None
        ids = repository.delete_finished(session, Job.pk == job_pk, Job.finished_at < moment)
        return ids[0] if ids else None

    return db.transaction(oldest)


def metrics(
    db: Database, job_id: str, token: TokenIdentity, cursor: str | None, limit: int
) -> tuple[list[EpisodeMetricRead], str | None]:
    start = decode_cursor(cursor) or 0
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        rows = repository.metrics(session, job.pk, start, limit + 1)
    page, more = split_page(rows, limit)
    items = [
        EpisodeMetricRead(
            episode=m.episode,
            steps=m.steps,
            global_hypervolume=m.global_hypervolume,
            outcome=m.outcome,
            episode_return=(m.return_ep, m.return_et, m.return_eo),
            probe=m.probe,
        )
        for m in page
    ]
    return items, encode_cursor(page[-1].episode + 1) if more else None


# the columns of metrics.csv: an episode's metrics, its return per objective, then its probe
METRIC_COLUMNS = (
    "episode",
    "steps",
    "global_hypervolume",
    "outcome",
    "return_ep",
    "return_et",
    "return_eo",
    *PROBE_KEYS,
)
CSV_PAGE = 10_000  # episodes read and written at a time: a 1e6-episode job is 100 reads


def metrics_csv(db: Database, job_id: str, token: TokenIdentity) -> Iterator[str]:
    """Every episode's metrics as CSV text, page after page: the header, then one row an
    episode in order, a probe's values in its columns (empty on an episode without one).
    An unknown job is a 404 here, before anything is streamed."""
    with db.read() as session:
        job_pk = job_or_404(session, job_id, token).pk

    def pages() -> Iterator[str]:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(METRIC_COLUMNS)
        start = 0
        while True:
            with db.read() as session:
                rows = repository.metrics(session, job_pk, start, CSV_PAGE)
            for m in rows:
                probe = m.probe or {}
                writer.writerow(
                    [
                        m.episode,
                        m.steps,
                        m.global_hypervolume,
                        m.outcome,
                        m.return_ep,
                        m.return_et,
                        m.return_eo,
                        *(probe.get(key, "") for key in PROBE_KEYS),
                    ]
                )
            yield buffer.getvalue()
            buffer.seek(0)
            buffer.truncate()
            if len(rows) < CSV_PAGE:
                return
            start = rows[-1].episode + 1

    return pages()


def attempts(db: Database, job_id: str, token: TokenIdentity) -> AttemptList:
    """Every claim of the job by a worker, the first first."""
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        rows = repository.attempts(session, job.pk)
        items = [
            AttemptRead(
                attempt=a.attempt,
                worker_id=a.worker_id,
                resumed_from=a.resumed_from,
                started_at=aware(a.started_at),
                ended_at=aware(a.ended_at),
                result=a.result,
                error=a.error,
            )
            for a in rows
        ]
    return AttemptList(items=items)


def evaluation(db: Database, job_id: str, token: TokenIdentity) -> EvaluationRead:
    """The stored evaluation of a succeeded job's policy; 409 before it succeeded."""
    with db.read() as session:
        job = job_or_404(session, job_id, token)
        if job.status != JobStatus.succeeded:
            raise conflict(f"job {job_id} is {job.status}: only a succeeded job has an evaluation")
        data = repository.evaluation_data(session, job.pk)
    if data is None:
        raise conflict(
            f"job {job_id} succeeded before this service stored evaluations; measure its "
            "policy with `mofql compare --policy FILE` on the downloaded file"
        )
    return EvaluationRead.model_validate(data)


@dataclass(frozen=True)
class Curve:
    """What a job's learning curve draws."""

    name: str
    hypervolumes: list[float]  # the mean global hypervolume of each `stride` episodes so far
    probes: list[tuple[int, dict[str, float]]]  # (episode, probe) of the probed episodes
    probe_every: int
    probe_starts: int
    stride: int = 1  # episodes a value of `hypervolumes` averages
    episodes: int = 0  # finished so far

    def figure_arguments(self) -> tuple:
        """The arguments of `mofql.plots.curve_figure` that draw it (curve.png)."""
        title = f"Learning curve of {self.name}"
        return (
            self.hypervolumes,
            title,
            self.probes,
            self.probe_every,
            self.probe_starts,
            self.stride,
            self.episodes,
        )


def curve(db: Database, job_id: str, token: TokenIdentity, points: int) -> Curve:
    """The learning curve of a job so far (a running job too), in at most `points` values
    (`repository.curve_series`); 409 before its first episode."""
    with db.read() as session:
        found = job_curve(session, job_or_404(session, job_id, token), points)
    if not found.hypervolumes:
        raise conflict(f"job {job_id} has no finished episode yet")
    return found


def job_curve(session: Session, job: Job, points: int) -> Curve:
    """`job`'s learning curve so far in at most `points` values (none before its first
    episode); what a tracked job's curve.png artifact draws too."""
    probe_every = job.config.get("probe_every", 0)  # a job older than probes had none
    done, stride, hypervolumes, probes = repository.curve_series(
        session, job.pk, points, probe_every
    )
    return Curve(
        job.name or job.id,
        hypervolumes,
        probes,
        probe_every,
        job.config.get("probe_starts", 0),
        stride,
        done,
    )
