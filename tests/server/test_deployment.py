"""docker-compose.yml, run without Docker: each profile's services as processes here, with
the file's commands and environments (the database and Ray addresses mapped to this
machine); every command one the CLI accepts; the compose tool's own check where installed."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
import yaml
from sqlalchemy import create_engine, text
from sqlalchemy.pool import NullPool

from mofql.cli import build_parser
from server.testing import MOFQL, free_port
from tests.service import submit, wait_for

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())


DEFAULT = {"migrate", "api", "worker"}
SCALE = {"postgres", "ray-head", "ray-worker", "migrate-pg", "api-pg", "dispatcher"}


def _environment(name: str, changes: dict[str, str]) -> dict[str, str]:
    """The environment a service's container gets, with `changes` (the database URL on this
    machine, the Ray address) made to what runs here; settings left to the shell (`${...}`)
    take their defaults."""
    env = {
        key: re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", str(value))
        for key, value in COMPOSE["services"][name]["environment"].items()
    }
    return {**os.environ, **env, **changes}


def _command(name: str, port: int) -> list[str]:
    """A service's command, on `port` instead of the container's 8000."""
    command = [str(part) for part in COMPOSE["services"][name]["command"]]
    assert command[0] == "mofql"
    if "--port" in command:
        command[command.index("--port") + 1] = str(port)
    return [MOFQL, *command[1:]]


def _run_profile(migrate: str, api: str, worker: str, changes: dict[str, str], tmp_path) -> dict:
    """What `docker compose up` does with these three services, as processes here: the
    migration first (it must exit 0: the others depend on its success), then the API and
    the worker on the same database; a job submitted to the API. The job as it ended."""
    port = free_port()
    migrated = subprocess.run(
        _command(migrate, port), env=_environment(migrate, changes), capture_output=True, text=True
    )
    assert migrated.returncode == 0, migrated.stderr
    log = (tmp_path / "compose.log").open("ab")
    processes = [
        subprocess.Popen(
            _command(name, port),
            env=_environment(name, changes),
            cwd=tmp_path,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        for name in (api, worker)
    ]
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
            deadline = time.monotonic() + 240
            while True:  # ready once the worker (its own container) has warmed up
                assert time.monotonic() < deadline, (tmp_path / "compose.log").read_text()[-3000:]
                assert all(p.poll() is None for p in processes), (
                    tmp_path / "compose.log"
                ).read_text()
                try:
                    if client.get("/readyz").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                time.sleep(0.2)
            return wait_for(client, submit(client, name=f"via {api}")["id"], timeout=240)
    finally:
        for process in processes:
            process.send_signal(signal.SIGTERM)
        for process in processes:
            try:
                process.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
        log.close()


@pytest.mark.service
def test_the_default_services_train_a_job_on_their_shared_database(tmp_path):
    """migrate, api (no workers of its own) and worker, as compose runs them, on the volume's
    SQLite file (here a directory of the test): the worker's processes train the API's job."""
    assert set(COMPOSE["services"]) == DEFAULT | SCALE
    url = "sqlite:////data/mofql.db"
    for name in DEFAULT:  # one database, on the shared volume, for all three
        assert COMPOSE["services"][name]["environment"]["MOFQL_DATABASE_URL"] == url
        assert "data:/data" in COMPOSE["services"][name]["volumes"]
    here = {"MOFQL_DATABASE_URL": f"sqlite:///{tmp_path / 'mofql.db'}"}
    job = _run_profile("migrate", "api", "worker", here, tmp_path)
    assert job["status"] == "succeeded", job["error"]  # the API serves with --workers 0


def test_the_scale_services_train_a_job_on_postgres_as_a_ray_task(tmp_path, postgres_url):
    """migrate-pg, api-pg and the Ray dispatcher, as the scale profile runs them, on a
    PostgreSQL database (the test server's) and a local Ray instead of the ray-head
    container: the job runs as a Ray task."""
    pytest.importorskip("ray", reason="the scale profile's dispatcher needs the `ray` extra")
    for name in ("migrate-pg", "api-pg", "dispatcher"):
        assert "@postgres:" in COMPOSE["services"][name]["environment"]["MOFQL_DATABASE_URL"]
    here = {"MOFQL_DATABASE_URL": postgres_url, "MOFQL_RAY_ADDRESS": "local"}
    job = _run_profile("migrate-pg", "api-pg", "dispatcher", here, tmp_path)
    assert job["status"] == "succeeded", job["error"]
    engine = create_engine(postgres_url, poolclass=NullPool)
    with engine.connect() as connection:
        (worker,) = connection.execute(
            text(
                "SELECT a.worker_id FROM job_attempts a JOIN jobs j ON j.pk = a.job_pk "
                "WHERE j.id = :id"
            ),
            {"id": job["id"]},
        ).one()
    engine.dispose()
    assert worker.startswith("dispatcher-") and "-task-" in worker


@pytest.mark.parametrize("name", ["migrate", "api", "worker", "migrate-pg", "api-pg", "dispatcher"])
def test_each_service_command_is_a_valid_mofql_command(name):
    command = COMPOSE["services"][name]["command"]
    assert command[0] == "mofql"
    args = build_parser().parse_args(command[1:])  # raises on a verb or flag that is gone
    assert callable(args.handler)


def test_the_compose_tool_accepts_the_file():
    tool = (
        ["docker", "compose"]
        if shutil.which("docker")
        and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0
        else ["docker-compose"]
        if shutil.which("docker-compose")
        else None
    )
    if tool is None:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed")
    checked = subprocess.run(
        [*tool, "-f", str(ROOT / "docker-compose.yml"), "--profile", "scale", "config", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert checked.returncode == 0, checked.stderr
