"""Storage faults against a real `mofql serve` on SQLite: the database's filesystem full
while jobs run (a small tmpfs filled up, then emptied), and the database file deleted or
replaced under the running service. Neither costs a job an attempt or loses a write
silently; /readyz says what is wrong."""

from __future__ import annotations

import contextlib
import shutil
import sqlite3
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine
from sqlalchemy.pool import NullPool

from tests.service import TINY, Service, submit, until, wait_episode, wait_for

LONG = {**TINY, "episodes": 400, "n_rays": 5, "max_steps": 400}


@contextlib.contextmanager
def small_filesystem(path: Path, mib: int) -> Iterator[Path]:
    """A tmpfs of `mib` MiB mounted at `path` (root only; skipped where it cannot be)."""
    path.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small filesystem here: {mounted.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def fill(path: Path) -> None:
    """Write `path` until its filesystem has no byte left."""
    chunk = b"\0" * 2**20
    with path.open("wb", buffering=0) as ballast:
        with contextlib.suppress(OSError):
            while True:
                ballast.write(chunk)
        with contextlib.suppress(OSError):
            while True:  # the last partial MiB
                ballast.write(b"\0" * 4096)


def test_a_full_disk_pauses_the_queue_and_costs_no_job_an_attempt(tmp_path):
    """With one attempt allowed, a job that met a full disk would end failed: the queue
    pauses instead, /readyz says why, and every job succeeds whole once there is room."""
    with small_filesystem(tmp_path / "disk", 48) as disk:
        service = Service(
            tmp_path,
            workers=1,
            database_url=f"sqlite:///{disk / 'mofql.db'}",
            MOFQL_MAX_ATTEMPTS="1",
            MOFQL_MIN_FREE_DISK_BYTES=str(8 * 2**20),
        )
        with service, service.client() as client:
            running = submit(client, LONG, name="running")
            queued = [submit(client, TINY, name=f"queued {i}") for i in range(2)]
            wait_episode(client, running["id"], 10)
            fill(disk / "ballast")

            ready = client.get("/readyz")
            assert ready.status_code == 503
            assert "MiB free" in ready.json()["checks"]["storage"], ready.json()
            time.sleep(5)  # the running job meets the full disk; the paused queue waits
            jobs = client.get("/v1/jobs").json()["items"]  # reads go on
            assert {j["status"] for j in jobs} <= {"running", "queued"}, jobs
            submitted = client.post("/v1/jobs", json={"config": TINY, "name": "while full"})
            assert submitted.status_code in (201, 503), submitted.text  # never a 500
            if submitted.status_code == 503:
                assert submitted.json()["type"] == "urn:mofql:storage"
                assert submitted.headers["retry-after"]
            else:
                queued.append(submitted.json())

            (disk / "ballast").unlink()
            until(lambda: client.get("/readyz").status_code == 200, 30, "/readyz ready again")
            # the running job was handed back once the disk took the write, uncounted
            paused = until(
                lambda: [
                    a
                    for a in client.get(f"/v1/jobs/{running['id']}/attempts").json()["items"]
                    if a["result"] == "paused"
                ],
                30,
                "the running job handed back",
            )
            assert "disk is full" in paused[0]["error"], paused
            for job in [running, *queued]:
                done = wait_for(client, job["id"], timeout=240)
                assert done["status"] == "succeeded", done["error"]
                episodes = [
                    m["episode"]
                    for m in client.get(
                        f"/v1/jobs/{job['id']}/metrics", params={"limit": 1000}
                    ).json()["items"]
                ]
                assert episodes == list(range(done["config"]["episodes"]))  # none lost or twice
        log = service.log.read_text()
        assert log.count("the queue is paused") <= 4, log[-3000:]  # said, not in a loop
        assert "the queue goes on" in log


def test_a_database_file_deleted_or_replaced_under_the_service_is_never_split(tmp_path):
    """Deleted: every request answers 503 naming it, no new empty file appears, /readyz
    says so. Replaced by a copy: nothing is written to the copy either. Restarted on the
    copy, the service serves what the copy holds."""
    service = Service(tmp_path, workers=1)
    database = service.database
    assert database is not None
    with service, service.client() as client:
        first = submit(client, TINY, name="before")
        assert wait_for(client, first["id"])["status"] == "succeeded"
        copy = tmp_path / "copy.db"
        service.command("db", "backup", str(copy))
        for suffix in ("", "-wal", "-shm"):
            Path(f"{database}{suffix}").unlink(missing_ok=True)

        for answer in (
            client.post("/v1/jobs", json={"config": TINY, "name": "lost?"}),
            client.get("/v1/jobs"),
            client.get(f"/v1/jobs/{first['id']}"),
        ):
            assert answer.status_code == 503, answer.text
            assert answer.json()["type"] == "urn:mofql:storage"
            assert "was deleted" in answer.json()["detail"]
        ready = client.get("/readyz")
        assert ready.status_code == 503 and "was deleted" in ready.json()["checks"]["database"]
        time.sleep(2)  # the worker's claims meanwhile
        assert not database.exists()  # no fresh empty database under its name

        shutil.copy(copy, database)
        answer = client.post("/v1/jobs", json={"config": TINY, "name": "into the copy?"})
        assert answer.status_code == 503 and "was replaced" in answer.json()["detail"]
        assert client.get("/readyz").status_code == 503
        time.sleep(2)
    with sqlite3.connect(database) as connection:  # the copy as it was put there
        names = [name for (name,) in connection.execute("SELECT name FROM jobs")]
    assert names == ["before"]
    log = service.log.read_text()
    assert 1 <= log.count("was deleted while the service ran") <= 4, log[-3000:]

    with Service(tmp_path, workers=1) as again, again.client() as client:
        assert [j["name"] for j in client.get("/v1/jobs").json()["items"]] == ["before"]
        later = submit(client, TINY, name="after")
        assert wait_for(client, later["id"])["status"] == "succeeded"


def test_a_command_on_a_missing_database_file_creates_none(tmp_path):
    """Only a migration creates the database file: another command says what to run."""
    service = Service(tmp_path, workers=0)
    assert service.database is not None
    listed = service.command("token", "list", check=False)
    assert listed.returncode != 0
    assert "mofql db upgrade" in listed.stderr, listed.stderr
    assert not service.database.exists()


def _read_only(database_url: str, on: bool) -> None:
    """Make the PostgreSQL database read-only (or writable again) for every connection: the
    setting for new ones, and every open one ended, so that the service reconnects."""
    engine = create_engine(database_url, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    try:
        with engine.connect() as connection:
            name = connection.exec_driver_sql("SELECT current_database()").scalar()
            value = "on" if on else "off"
            connection.exec_driver_sql("SET default_transaction_read_only = off")  # this one
            connection.exec_driver_sql(
                f'ALTER DATABASE "{name}" SET default_transaction_read_only = {value}'
            )
            connection.exec_driver_sql(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                "WHERE datname = current_database() AND pid <> pg_backend_pid()"
            )
    finally:
        engine.dispose()


def test_a_read_only_postgresql_database_pauses_the_queue_and_costs_no_attempt(
    tmp_path, postgres_url
):
    """PostgreSQL turned read-only under a running job (and every connection dropped): the
    job is not failed though one attempt is allowed, a submission is a 503 saying why, and
    once it is writable again the job goes on from its checkpoint and succeeds whole."""
    with (
        Service(tmp_path, workers=1, database_url=postgres_url, MOFQL_MAX_ATTEMPTS="1") as service,
        service.client() as client,
    ):
        running = submit(client, LONG, name="running")
        wait_episode(client, running["id"], 10)
        _read_only(postgres_url, True)

        submitted = client.post("/v1/jobs", json={"config": TINY, "name": "while read-only"})
        assert submitted.status_code == 503, submitted.text
        assert submitted.json()["type"] == "urn:mofql:storage"
        assert "read-only" in submitted.json()["detail"]
        ready = client.get("/readyz")
        assert ready.status_code == 503 and "read-only" in ready.json()["checks"]["storage"]
        time.sleep(5)
        assert client.get(f"/v1/jobs/{running['id']}").json()["status"] in ("running", "queued")

        _read_only(postgres_url, False)
        done = wait_for(client, running["id"], timeout=240)
        assert done["status"] == "succeeded", done["error"]
        attempts = client.get(f"/v1/jobs/{running['id']}/attempts").json()["items"]
        assert [a["result"] for a in attempts] == ["paused", "succeeded"], attempts
        # the first fault it met: the dropped connection, or the read-only database
        assert attempts[0]["error"].startswith("paused: the database"), attempts
        metrics = client.get(f"/v1/jobs/{running['id']}/metrics", params={"limit": 1000}).json()[
            "items"
        ]
        assert [m["episode"] for m in metrics] == list(range(LONG["episodes"]))
