"""The real service for the tests: `mofql serve` as a process on a loopback port, with its
own database (a SQLite file, or a PostgreSQL database) and real worker processes, and
helpers to drive it over HTTP."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
from sqlalchemy import create_engine, make_url, text
from sqlalchemy.pool import NullPool

from server.testing import MOFQL, ServeProcess

# a job that trains in well under a second once the kernels are loaded
TINY = {"episodes": 20, "n_rays": 3, "eval_starts": 2, "max_steps": 150}
# a job long enough to lose its worker mid-way (checkpoints every 10 episodes)
LONG = {**TINY, "episodes": 150, "n_rays": 5, "max_steps": 400}


# the PostgreSQL server of the tests: a URL whose role may create databases (`.ci/run` sets it)
POSTGRES_URL_VARIABLE = "MOFQL_TEST_POSTGRES_URL"


@contextmanager
def fresh_postgres_database(admin_url: str) -> Iterator[str]:
    """The URL of a new, empty database on the server of `admin_url`, dropped afterwards
    (with any connection still open to it)."""
    name = f"test_{uuid.uuid4().hex}"
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    try:
        with admin.connect() as connection:
            connection.exec_driver_sql(f'CREATE DATABASE "{name}"')
        try:
            yield make_url(admin_url).set(database=name).render_as_string(hide_password=False)
        finally:
            with admin.connect() as connection:
                connection.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    finally:
        admin.dispose()


class Service(ServeProcess):
    """`server.testing.ServeProcess` with the tests' settings (a 3 s lease, fast polling,
    checkpoints every 10 episodes, no token cache), any other setting as a keyword
    (`MOFQL_...="..."`), and helpers to reach its database."""

    def __init__(
        self,
        directory: Path,
        workers: int = 2,
        *,
        database_url: str | None = None,
        open_files: int | None = None,
        **settings: str,
    ) -> None:
        test_settings = {
            "MOFQL_LEASE_SECONDS": "3",
            "MOFQL_POLL_SECONDS": "0.1",
            "MOFQL_CHECKPOINT_EVERY": "10",
            "MOFQL_TOKEN_CACHE_SECONDS": "0",
        }
        super().__init__(
            directory,
            workers,
            database_url=database_url,
            env={**test_settings, **settings},
            open_files=open_files,
        )
        url = make_url(self.database_url)
        # the SQLite file (for the tests that lock it), None on another database
        self.database = (
            Path(url.database) if url.get_backend_name() == "sqlite" and url.database else None
        )

    def command(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """`mofql <args>` against this service's database."""
        return subprocess.run(
            [MOFQL, *args],
            env=self.env,
            cwd=self.directory,
            capture_output=True,
            text=True,
            check=check,
            timeout=120,
        )

    def sql(self, query: str, **params) -> list[tuple]:
        engine = create_engine(self.database_url, poolclass=NullPool)
        try:
            with engine.begin() as connection:
                result = connection.execute(text(query), params)
                return [tuple(row) for row in result] if result.returns_rows else []
        finally:
            engine.dispose()

    def client(self, **kwargs) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30, **kwargs)


def until(condition, timeout: float = 60.0, what: str = "the condition"):
    """`condition()`'s first true value, polled every 0.2 s; fails after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        assert time.monotonic() < deadline, f"not within {timeout:g} s: {what}"
        time.sleep(0.2)


def wait_for(
    client: httpx.Client,
    job_id: str,
    timeout: float = 120.0,
    until: tuple[str, ...] = ("succeeded", "failed", "cancelled"),
) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in until:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")


def submit(client: httpx.Client, config: dict | None = None, **body) -> dict:
    answer = client.post("/v1/jobs", json={"config": config or TINY, **body})
    assert answer.status_code == 201, answer.text
    return answer.json()


def wait_episode(client: httpx.Client, job_id: str, episode: int, timeout: float = 120.0) -> dict:
    """The job once it has done at least `episode` episodes."""
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["progress"]["episode"] >= episode:
            return job
        assert time.monotonic() < deadline, f"job {job_id} at {job['progress']} after {timeout} s"
        time.sleep(0.05)


def kill_worker_of(service: Service, job_id: str) -> int:
    """SIGKILL the worker process that holds the job; its pid."""
    (pid,) = service.sql(
        "SELECT w.pid FROM jobs j JOIN workers w ON w.id = j.lease_owner WHERE j.id = :id",
        id=job_id,
    )[0]
    os.kill(pid, signal.SIGKILL)
    return pid


def resumed_after_a_kill(service: Service, client: httpx.Client, config: dict, name: str) -> dict:
    """A job of `config` whose worker is SIGKILLed once it has done 25 episodes, once it has
    succeeded in its second attempt on another worker."""
    job = submit(client, config, name=name)
    wait_episode(client, job["id"], 25)
    kill_worker_of(service, job["id"])
    done = wait_for(client, job["id"], timeout=180)
    assert done["status"] == "succeeded", done["error"]
    assert done["attempts"] == 2
    return done
