"""The tables. The schema itself is owned by the migrations; these mirror them."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    false,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base
from server.states import JobStatus


def utcnow() -> datetime:
    """Now in UTC, without a zone: every timestamp in the database is naive UTC."""
    return datetime.now(UTC).replace(tzinfo=None)


def aware(moment: datetime | None) -> datetime | None:
    """A database timestamp as UTC with its zone, for answers (`...Z`)."""
    return None if moment is None else moment.replace(tzinfo=UTC)


class Sweep(Base):
    __tablename__ = "sweeps"

    pk: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    id: Mapped[str] = mapped_column(String(40), unique=True)
    name: Mapped[str | None] = mapped_column(String(200))
    base: Mapped[dict[str, Any]] = mapped_column(JSON)
    grid: Mapped[dict[str, Any]] = mapped_column(JSON)
    # the token that created it (None: auth was off, or it was created before 0007 by
    # cells of several tokens or none), which alone sees it unless admin (`TokenIdentity.owns`)
    token_pk: Mapped[int | None] = mapped_column(
        ForeignKey("api_tokens.pk", ondelete="SET NULL"), index=True
    )
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint(
            "status IN (" + ", ".join(f"'{s.value}'" for s in JobStatus) + ")", name="status"
        ),
        Index("ix_jobs_status_pk", "status", "pk"),
        Index("ix_jobs_token_pk_status", "token_pk", "status"),
        Index("ix_jobs_token_pk_pk", "token_pk", "pk"),  # a token's list, newest first
    )

    pk: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    id: Mapped[str] = mapped_column(String(40), unique=True)
    name: Mapped[str | None] = mapped_column(String(200))
    status: Mapped[str] = mapped_column(String(16), default=JobStatus.queued.value)
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    total_episodes: Mapped[int] = mapped_column(Integer)
    episodes_done: Mapped[int] = mapped_column(Integer, default=0)
    total_steps: Mapped[int] = mapped_column(Integer, default=0)
    latest_global_hypervolume: Mapped[float | None] = mapped_column(Float)
    wall_time: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    # the attempts that do not count against MOFQL_MAX_ATTEMPTS: `attempts` when a user last
    # resumed the job (0: never), plus one for each later attempt a storage fault ended
    # (`server.storage`); `attempts` and `job_attempts` keep the whole history
    resumed_after_attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    lease_owner: Mapped[str | None] = mapped_column(String(80))
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime)
    sweep_pk: Mapped[int | None] = mapped_column(ForeignKey("sweeps.pk"), index=True)
    sweep_cell: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    # the token it was submitted with (None: auth was off, or before 0004), for the quota
    # of queued jobs and for who sees it (`server.auth.TokenIdentity.owns`)
    token_pk: Mapped[int | None] = mapped_column(ForeignKey("api_tokens.pk", ondelete="SET NULL"))
    # the headline figures of the stored evaluation (`Evaluation.data["headline"]`), set
    # with it when the job succeeds: a job reads without loading its whole evaluation
    quality: Mapped[dict[str, float] | None] = mapped_column(JSON(none_as_null=True))
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class JobAttempt(Base):
    """One claim of a job by a worker, and how it ended."""

    __tablename__ = "job_attempts"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    attempt: Mapped[int] = mapped_column(Integer, primary_key=True)
    worker_id: Mapped[str] = mapped_column(String(80))
    resumed_from: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime)
    result: Mapped[str | None] = mapped_column(String(16))
    error: Mapped[str | None] = mapped_column(Text)


class EpisodeMetric(Base):
    __tablename__ = "episode_metrics"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    episode: Mapped[int] = mapped_column(Integer, primary_key=True)
    steps: Mapped[int] = mapped_column(Integer)
    global_hypervolume: Mapped[float] = mapped_column(Float)
    outcome: Mapped[str] = mapped_column(String(16))
    return_ep: Mapped[float] = mapped_column(Float)
    return_et: Mapped[float] = mapped_column(Float)
    return_eo: Mapped[float] = mapped_column(Float)
    # every `probe_every` episodes the probe of the current policy (`mofql.evaluation.probe`)
    probe: Mapped[dict[str, float] | None] = mapped_column(JSON(none_as_null=True))


class Checkpoint(Base):
    """The latest checkpoint of a job (`mofql.train.Checkpoint.to_bytes`), kept until the
    job succeeds: a cancelled or failed job keeps its last, to be resumed or downloaded."""

    __tablename__ = "checkpoints"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    episodes_done: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class PolicyArtifact(Base):
    """The policy file of a succeeded job (`mofql.Policy.to_bytes`)."""

    __tablename__ = "policies"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)
    n_rules: Mapped[int] = mapped_column(Integer)
    n_actions: Mapped[int] = mapped_column(Integer)
    n_rays: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class Evaluation(Base):
    """The harness's measurement of a succeeded job's policy
    (`mofql.quality.stored.evaluate_policy`), stored when the job succeeded."""

    __tablename__ = "evaluations"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class QSetPoint(Base):
    """One point of the learned Q-set of (rule, action)."""

    __tablename__ = "q_set_points"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    rule: Mapped[int] = mapped_column(Integer, primary_key=True)
    action: Mapped[int] = mapped_column(Integer, primary_key=True)
    point: Mapped[int] = mapped_column(Integer, primary_key=True)
    q_ep: Mapped[float] = mapped_column(Float)
    q_et: Mapped[float] = mapped_column(Float)
    q_eo: Mapped[float] = mapped_column(Float)


class FrontPoint(Base):
    """The global Q of one training ray at the policy's default start state."""

    __tablename__ = "front_points"

    job_pk: Mapped[int] = mapped_column(ForeignKey("jobs.pk", ondelete="CASCADE"), primary_key=True)
    ray: Mapped[int] = mapped_column(Integer, primary_key=True)
    theta: Mapped[float] = mapped_column(Float)
    phi: Mapped[float] = mapped_column(Float)
    q_ep: Mapped[float] = mapped_column(Float)
    q_et: Mapped[float] = mapped_column(Float)
    q_eo: Mapped[float] = mapped_column(Float)


class IdempotencyKey(Base):
    """The first answer to a submission that carried an `Idempotency-Key`. A key is the
    token's own: two tokens may each use "k" (one key per token, and one among the
    submissions made while auth was off, by the two partial unique indexes)."""

    __tablename__ = "idempotency_keys"
    __table_args__ = (
        Index(
            "ix_idempotency_keys_token_pk_key",
            "token_pk",
            "key",
            unique=True,
            sqlite_where=text("token_pk IS NOT NULL"),
            postgresql_where=text("token_pk IS NOT NULL"),
        ),
        Index(
            "ix_idempotency_keys_key",
            "key",
            unique=True,
            sqlite_where=text("token_pk IS NULL"),
            postgresql_where=text("token_pk IS NULL"),
        ),
    )

    pk: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    # the token that submitted (None: auth was off); its keys go with its row
    token_pk: Mapped[int | None] = mapped_column(ForeignKey("api_tokens.pk", ondelete="CASCADE"))
    key: Mapped[str] = mapped_column(String(255))
    request_hash: Mapped[str] = mapped_column(String(64))
    status_code: Mapped[int] = mapped_column(Integer)
    response: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class ApiToken(Base):
    """A bearer token, by its SHA-256. A revoked token keeps its row, marked `revoked_at`."""

    __tablename__ = "api_tokens"

    pk: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    # the read-only scope: reads and policy queries only (`server.auth.service.is_write`),
    # of every job and sweep
    read_only: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    # the admin scope: sees and manages every job and sweep (`TokenIdentity.owns`)
    admin: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    expires_at: Mapped[datetime | None] = mapped_column(DateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime)


class AuthSetting(Base):
    """Whether /v1 needs a bearer token: one row, set on by every `mofql token create` and
    off only by `mofql token auth off`, so revoking or deleting every token does not open
    the API."""

    __tablename__ = "auth_settings"
    __table_args__ = (CheckConstraint("pk = 1", name="one_row"),)

    pk: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    required: Mapped[bool] = mapped_column(Boolean)


class Worker(Base):
    __tablename__ = "workers"

    id: Mapped[str] = mapped_column(String(80), primary_key=True)
    host: Mapped[str] = mapped_column(String(255))
    pid: Mapped[int] = mapped_column(Integer)
    started_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    heartbeat_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    ready_at: Mapped[datetime | None] = mapped_column(DateTime)  # NULL while warming up
    stopped_at: Mapped[datetime | None] = mapped_column(DateTime)
    job_pk: Mapped[int | None] = mapped_column(Integer)
