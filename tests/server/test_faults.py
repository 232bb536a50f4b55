"""Faults: a worker killed mid-job, a damaged checkpoint, the whole service restarted. The
killed worker and the restart run on SQLite and on PostgreSQL (`backend_service`,
`database_url`)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

import mofql
from mofql.agent import stored_tables
from mofql.policy import Policy
from server.testing import free_port
from tests.service import (
    LONG,
    MOFQL,
    TINY,
    Service,
    kill_worker_of,
    resumed_after_a_kill,
    submit,
    wait_episode,
    wait_for,
)


def _episodes(client, job_id: str) -> list[int]:
    return [m["episode"] for m in client.get(f"/v1/jobs/{job_id}/metrics").json()["items"]]


def test_a_killed_worker_job_resumes_and_ends_as_if_never_interrupted(backend_service):
    service = backend_service
    with service.client() as client:
        job = resumed_after_a_kill(service, client, LONG, "killed")
        assert _episodes(client, job["id"]) == list(range(150))  # contiguous: none lost, none twice
        # GET /v1/jobs/{id}/attempts: the killed worker's claim lost, another's from the
        # last checkpoint succeeded
        lost, resumed = client.get(f"/v1/jobs/{job['id']}/attempts").json()["items"]
        assert (lost["attempt"], lost["result"], lost["resumed_from"]) == (1, "lost", 0)
        assert (resumed["attempt"], resumed["result"]) == (2, "succeeded")
        assert resumed["resumed_from"] >= 20 and resumed["resumed_from"] % 10 == 0
        assert lost["worker_id"] != resumed["worker_id"] and lost["error"]
        assert lost["ended_at"] <= resumed["started_at"] <= resumed["ended_at"]

        downloaded = client.get(f"/v1/policies/{job['id']}/download").content
        served = Policy.from_bytes(downloaded)
        uninterrupted = mofql.run(mofql.TrainConfig.from_dict(job["config"]))
        assert downloaded == uninterrupted.policy.to_bytes()  # the same file, byte for byte
        np.testing.assert_array_equal(served.tables.counts, uninterrupted.policy.tables.counts)
        np.testing.assert_array_equal(
            served.tables.points, stored_tables(uninterrupted.policy.tables).points
        )
        served_metrics = client.get(f"/v1/jobs/{job['id']}/metrics").json()["items"]
        assert served_metrics == [  # the probes too (every 50 episodes), across the resumption
            {**m.to_dict(), "episode_return": list(m.episode_return)} for m in uninterrupted.metrics
        ]


def test_a_job_that_keeps_failing_ends_failed_with_its_error(service, client):
    job = submit(client, LONG, name="damaged")
    wait_episode(client, job["id"], 12)
    kill_worker_of(service, job["id"])
    service.sql(
        "UPDATE checkpoints SET data = X'00' WHERE job_pk = (SELECT pk FROM jobs WHERE id = :id)",
        id=job["id"],
    )
    done = wait_for(client, job["id"], timeout=60)
    assert done["status"] == "failed"
    assert "not a mofql checkpoint" in done["error"]
    assert done["attempts"] == 3  # the killed attempt, then two that failed on the damage


def test_a_restarted_service_keeps_every_job_and_resumes_the_running_one(tmp_path, database_url):
    service = Service(tmp_path, workers=1, database_url=database_url)
    try:
        service.start()
        with service.client() as client:
            finished = wait_for(client, submit(client)["id"])
            assert finished["status"] == "succeeded", finished["error"]
            assert _episodes(client, finished["id"]) == list(range(TINY["episodes"]))
            running = submit(client, {**LONG, "episodes": 100_000})
            queued = submit(client)
            wait_episode(client, running["id"], 3)
        service.stop()  # SIGTERM: the worker hands its job back, checkpointed
        ((status, done),) = service.sql(
            "SELECT status, episodes_done FROM jobs WHERE id = :id", id=running["id"]
        )
        assert status == "queued" and done >= 3
        service.start()
        with service.client() as client:
            assert client.get(f"/v1/jobs/{finished['id']}").json()["status"] == "succeeded"
            assert _episodes(client, finished["id"]) == list(range(TINY["episodes"]))
            act = client.post(
                f"/v1/policies/{finished['id']}/act",
                json={"observation": [5, 5, 5, 0, 0], "theta": 0, "phi": 0},
            )
            assert act.status_code == 200
            assert client.get(f"/v1/jobs/{queued['id']}").json()["status"] in (
                "queued",
                "running",
                "succeeded",
            )
            resumed = wait_for(client, running["id"], until=("running",))
            assert resumed["attempts"] == 2
            wait_episode(client, running["id"], done + 2)
            client.post(f"/v1/jobs/{running['id']}/cancel")
            cancelled = wait_for(client, running["id"])
            assert cancelled["status"] == "cancelled"
            assert _episodes(client, running["id"]) == list(range(cancelled["progress"]["episode"]))
            assert wait_for(client, queued["id"])["status"] == "succeeded"
    finally:
        service.stop()


# one episode of 10,000 steps at H = 50: seconds, far longer than a 1 s lease
SLOW_EPISODE = {
    "episodes": 1,
    "n_rays": 50,
    "eval_starts": 2,
    "max_steps": 10_000,
    "arena_width": 2000.0,
    "arena_height": 2000.0,
    "target_x": 1900.0,
    "target_y": 1000.0,
    "obstacle_x": 1500.0,
    "obstacle_y": 1500.0,
    "pursuer": "straight",
    "start_evader_y_min": 1000.0,
    "start_evader_y_max": 1000.0,
}


def test_an_episode_longer_than_the_lease_keeps_its_job(tmp_path):
    service = Service(tmp_path, workers=2, MOFQL_LEASE_SECONDS="1")
    service.start()
    try:
        with service.client() as client:
            job = submit(client, SLOW_EPISODE)
            done = wait_for(client, job["id"], timeout=120)
            assert done["status"] == "succeeded", done["error"]
            assert done["wall_time"] > 1.0  # the episode did outlast the lease
            assert done["attempts"] == 1  # and no other worker took the job meanwhile
            assert _episodes(client, job["id"]) == [0]
    finally:
        service.stop()


def _processes_with(marker: str) -> list[int]:
    """The pids of live processes whose environment holds `marker` (what a process started
    by `mofql serve` inherits)."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as f:
                environment = f.read()
            with open(f"/proc/{entry}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:  # gone, or not ours to read
            continue
        if marker.encode() in environment and state != "Z":
            pids.append(int(entry))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_no_worker_outlives_a_service_killed_at_any_moment_of_its_start_up(tmp_path):
    """SIGKILL `mofql serve` (the process alone, as an OOM killer would) before, while and
    after it starts its workers: 10 s later no process it started is alive."""
    service = Service(tmp_path, workers=2)
    service.command("db", "upgrade")  # so that start-up reaches the workers sooner
    delays = (0.1, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0)
    left: dict[float, list[str]] = {}
    try:
        for delay in delays:
            marker = f"MOFQL_TEST_MARKER={uuid.uuid4().hex}"
            name, _, value = marker.partition("=")
            serve = subprocess.Popen(
                [MOFQL, "serve", "--port", str(free_port()), "--workers", "2"],
                env={**service.env, name: value},
                cwd=tmp_path,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            time.sleep(delay)
            started = [p for p in _processes_with(marker) if p != serve.pid]
            serve.kill()
            serve.wait()
            deadline = time.monotonic() + 10
            while _processes_with(marker) and time.monotonic() < deadline:
                time.sleep(0.2)
            for pid in _processes_with(marker):  # what is left, for the failure message
                with contextlib.suppress(OSError), open(f"/proc/{pid}/cmdline", "rb") as f:
                    left.setdefault(delay, []).append(f"{pid}: {f.read()[:120]!r}")
            if delay == delays[-1]:
                assert len(started) >= 2  # by then the workers were running
    finally:
        for described in left.values():
            for pid in (int(d.split(":")[0]) for d in described):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
    assert left == {}


def test_a_database_error_is_stored_without_its_statement_or_parameters(tmp_path):
    """What a failed attempt leaves on the job's row names the driver's error, not the SQL
    statement and the values it carried (which the worker's log keeps)."""
    import sqlalchemy
    from sqlalchemy import text

    from server.worker.runner import stored_message

    engine = sqlalchemy.create_engine(f"sqlite:///{tmp_path / 'x.db'}")
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE t (k INTEGER PRIMARY KEY)"))
        connection.execute(text("INSERT INTO t VALUES (1)"))
    with pytest.raises(sqlalchemy.exc.IntegrityError) as raised, engine.begin() as connection:
        connection.execute(text("INSERT INTO t VALUES (:secret)"), {"secret": 1})
    engine.dispose()
    assert "INSERT" in str(raised.value)  # the full message has the statement
    message = stored_message(raised.value)
    assert message == "database error: IntegrityError: UNIQUE constraint failed: t.k"
    assert stored_message(ValueError("not a mofql checkpoint")) == (
        "ValueError: not a mofql checkpoint"
    )


def test_an_evaluation_with_a_non_finite_number_is_refused_not_stored(service):
    from server.db import Database
    from server.jobs import repository as jobs
    from server.settings import Settings

    db = Database(Settings(database_url=service.database_url))
    stored = service.sql("SELECT count(*) FROM evaluations")
    try:
        evaluation = {"headline": {"return_hypervolume": float("nan")}, "preferences": []}
        with pytest.raises(ValueError, match=r"evaluation.headline.return_hypervolume = nan"):
            db.transaction(lambda s: jobs.store_evaluation(s, 1, evaluation))
        assert service.sql("SELECT count(*) FROM evaluations") == stored
    finally:
        db.dispose()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_test_run_takes_its_service_and_workers_with_it(tmp_path):
    """A process that started a service (as a test run does) and is then SIGKILLed leaves
    no `mofql serve` and no worker behind."""
    starter = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; from server.testing import ServeProcess; "
            "s = ServeProcess(Path(sys.argv[1]), workers=1); s.start(); "
            "print(s.process.pid, flush=True); time.sleep(600)",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    serve = int(starter.stdout.readline())
    children = [int(p) for p in os.listdir("/proc") if p.isdigit() and _parent(int(p)) == serve]
    assert children, "the service started no worker"
    starter.kill()
    starter.wait()
    deadline = time.monotonic() + 30
    while any(_alive(pid) for pid in (serve, *children)):
        assert time.monotonic() < deadline, "the service outlived the run that started it"
        time.sleep(0.2)


def _parent(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
