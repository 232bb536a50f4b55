"""Settings of the service, read from `MOFQL_*` environment variables (pydantic-settings)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every setting of the service; each is the environment variable `MOFQL_<NAME>`."""

    model_config = SettingsConfigDict(env_prefix="MOFQL_", extra="ignore", frozen=True)

    database_url: str = Field("sqlite:///mofql.db", description="SQLAlchemy URL of the database")
    host: str = Field("127.0.0.1", description="address the API listens on")
    port: int = Field(8000, ge=0, le=65535, description="port the API listens on")
    workers: int = Field(2, ge=0, le=256, description="training worker processes of `serve`")
    token_required: bool = Field(
        False, description="require a bearer token on /v1 even before any token exists"
    )
    # --- limits ---
    max_body_bytes: int = Field(1_000_000, ge=1024, description="largest request body")
    max_episodes: int = Field(1_000_000, ge=1, description="most episodes of one job")
    max_rays: int = Field(200, ge=1, description="largest H (n_rays) of one job")
    max_page_size: int = Field(200, ge=1, description="largest `limit` of a list")
    max_sweep_cells: int = Field(1000, ge=1, description="most jobs one sweep may create")
    max_rollout_steps: int = Field(10_000, ge=1, description="longest rollout answered")
    max_batch_states: int = Field(5000, ge=1, description="most states of one act-batch request")
    max_job_memory_bytes: int = Field(
        2 * 1024**3,
        ge=1024**2,
        description="most memory one job may need, as estimated before it runs (mofql.cost)",
    )
    max_job_seconds: float = Field(
        7 * 86400.0,
        gt=0,
        description="most time on one core one job may need at most, as estimated (mofql.cost)",
    )
    max_queued_jobs_per_token: int = Field(
        2000, ge=1, description="most queued jobs of one token (all tokenless jobs: one quota)"
    )
    max_sweep_seconds: float = Field(
        30 * 86400.0,
        gt=0,
        description="most estimated time on one core of all the jobs of one sweep",
    )
    # --- workers ---
    lease_seconds: float = Field(
        30.0, gt=0, description="a running job whose lease is this old is resumed elsewhere"
    )
    poll_seconds: float = Field(0.5, gt=0, description="how often an idle worker looks for work")
    checkpoint_every: int = Field(25, ge=1, description="episodes between checkpoints")
    max_attempts: int = Field(
        3, ge=1, description="tries before a job ends failed (a storage fault counts none)"
    )
    min_free_disk_bytes: int = Field(
        64 * 1024**2,
        ge=0,
        description="the queue pauses while the filesystem of a SQLite database has less free "
        "(0: never)",
    )
    retention_days: float | None = Field(
        None,
        gt=0,
        description="finished jobs older than this are deleted by the API (unset: kept forever)",
    )
    worker_threads: int = Field(
        1, ge=1, le=256, description="threads a worker trains one job on (at most the cores)"
    )
    # --- experiment tracking (docs/tracking.md): the operator's alone, no job chooses it ---
    tracking: str = Field(
        "",
        description="where every job is tracked, comma-separated: mlflow:<tracking URI> (mlflow "
        "alone: MLflow's MLFLOW_TRACKING_URI), tensorboard:<log dir> (a folder per job id); "
        "empty: nowhere",
    )
    tracking_experiment: str = Field(
        "mofql", min_length=1, description="the MLflow experiment of the jobs' runs"
    )
    # --- executor ---
    executor: Literal["local", "ray"] = Field(
        "local", description="local: worker processes here; ray: one dispatcher, jobs as Ray tasks"
    )
    ray_address: str | None = Field(
        None, description="Ray cluster to submit to (e.g. ray://head:10001); unset: a local one"
    )
    ray_max_inflight: int | None = Field(
        None, ge=1, description="Ray tasks running at once (default: the cluster's CPUs)"
    )
    # --- API process ---
    policy_cache_bytes: int = Field(
        1024**3, ge=0, description="most memory the policies kept in memory may hold"
    )
    token_cache_seconds: float = Field(
        2.0, ge=0, description="how long the API trusts its in-memory copy of the tokens"
    )
    curve_points: int = Field(
        10_000,
        ge=10,
        description="most values a learning-curve figure draws: a longer job's curve is the "
        "mean of each run of consecutive episodes",
    )
    forwarded_allow_ips: str = Field(
        "",
        description="proxies whose X-Forwarded-For and X-Forwarded-Proto are believed "
        "(comma-separated addresses or networks, * for any); empty: none, and the access log "
        "names the connecting peer",
    )
    # --- connections ---
    header_timeout_seconds: float = Field(
        10.0,
        gt=0,
        description="a request's headers must arrive within this long of its first byte (of "
        "the connection, for its first request); later: 408 and the connection closed",
    )
    body_timeout_seconds: float = Field(
        30.0,
        gt=0,
        description="a request's declared body must arrive within this long of its headers; "
        "later: 408 and the connection closed",
    )
    max_connections: int | None = Field(
        None,
        ge=1,
        description="most connections the API serves at once; a request on one more is "
        "answered 503 (unset: 1000, or fewer if the open-file limit leaves room for fewer)",
    )
    max_event_streams: int = Field(
        200, ge=1, description="most open /v1/events streams in all; one more is answered 503"
    )
    max_event_streams_per_token: int = Field(
        10,
        ge=1,
        description="most open /v1/events streams of one token; one more is answered 429 "
        "(while auth is off only the total applies)",
    )
    busy_timeout_seconds: float = Field(
        30.0, gt=0, description="how long a query waits for a locked SQLite file"
    )
    # --- figures ---
    figure_processes: int = Field(
        1, ge=1, le=64, description="processes that draw the PNG figures, apart from the API's"
    )
    figure_queue: int = Field(
        8, ge=0, description="figures that may wait for a figure process; one more is a 503"
    )
    figure_cache_bytes: int = Field(
        256 * 1024**2, ge=0, description="most memory the policies each figure process keeps"
    )
    figure_niceness: int = Field(
        10, ge=0, le=19, description="added to the figure processes' nice value (Unix)"
    )

    @field_validator("tracking")
    @classmethod
    def _tracking_targets(cls, value: str) -> str:
        """Refused at start unless each target parses and its extra is installed."""
        if value.strip():
            from mofql.tracking import parse_targets  # loads the learner: only when tracking

            parse_targets(value)
        return value
