"""The Ray executor on a real local Ray instance: a job, a cancel, a killed task resumed,
a small sweep; the same seed gives the same Q-sets as the local executor."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest

import mofql
from mofql.agent import stored_tables
from mofql.policy import Policy
from tests.service import TINY, Service, submit, wait_for

ray = pytest.importorskip("ray", reason="the Ray executor needs the `ray` extra")


@pytest.fixture(scope="session")
def ray_address() -> Iterator[str]:
    ray.init(num_cpus=2, include_dashboard=False)  # one real local Ray for the session
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


@pytest.fixture(scope="module")
def on_ray(tmp_path_factory, ray_address) -> Iterator[Service]:
    service = Service(
        tmp_path_factory.mktemp("ray"), MOFQL_EXECUTOR="ray", MOFQL_RAY_ADDRESS=ray_address
    )
    service.start()
    yield service
    service.stop()


def _same_q_sets_as_a_local_run(client, job: dict) -> None:
    served = Policy.from_bytes(client.get(f"/v1/policies/{job['id']}/download").content)
    local = mofql.run(mofql.TrainConfig.from_dict(job["config"])).policy
    np.testing.assert_array_equal(served.tables.counts, local.tables.counts)
    np.testing.assert_array_equal(served.tables.points, stored_tables(local.tables).points)


def _holder(service: Service, job_id: str) -> tuple[str, int]:
    rows = service.sql(
        "SELECT j.lease_owner, w.pid FROM jobs j JOIN workers w ON w.id = j.lease_owner "
        "WHERE j.id = :id",
        id=job_id,
    )
    return rows[0] if rows else ("", 0)


def test_a_job_runs_as_a_ray_task_with_the_local_executors_result(on_ray):
    with on_ray.client() as client:
        job = submit(client, name="on-ray")
        done = wait_for(client, job["id"])
        assert done["status"] == "succeeded", done["error"]
        assert done["attempts"] == 1
        (worker,) = on_ray.sql(
            "SELECT a.worker_id FROM job_attempts a JOIN jobs j ON j.pk = a.job_pk "
            "WHERE j.id = :id",
            id=job["id"],
        )[0]
        assert worker.startswith("dispatcher-") and "-task-" in worker
        episodes = [
            m["episode"] for m in client.get(f"/v1/jobs/{job['id']}/metrics").json()["items"]
        ]
        assert episodes == list(range(TINY["episodes"]))
        _same_q_sets_as_a_local_run(client, done)
        assert client.get("/readyz").json()["checks"]["workers"].endswith("ready")


def test_cancel_reaches_the_running_task(on_ray):
    with on_ray.client() as client:
        job = submit(client, {**TINY, "episodes": 100_000})
        deadline = time.monotonic() + 60
        while client.get(f"/v1/jobs/{job['id']}").json()["progress"]["episode"] < 2:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        client.post(f"/v1/jobs/{job['id']}/cancel")
        done = wait_for(client, job["id"], timeout=15)
        assert done["status"] == "cancelled" and done["progress"]["episode"] < 100_000


def test_a_killed_task_is_resumed_from_its_checkpoint(on_ray):
    long = {**TINY, "episodes": 150, "n_rays": 5, "max_steps": 400}
    with on_ray.client() as client:
        job = submit(client, long, name="killed-on-ray")
        deadline = time.monotonic() + 120
        while client.get(f"/v1/jobs/{job['id']}").json()["progress"]["episode"] < 25:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        owner, pid = _holder(on_ray, job["id"])
        assert "-task-" in owner and pid != os.getpid()
        os.kill(pid, signal.SIGKILL)  # the Ray worker process running the task
        done = wait_for(client, job["id"], timeout=180)
        assert done["status"] == "succeeded", done["error"]
        assert done["attempts"] == 2
        episodes = [
            m["episode"] for m in client.get(f"/v1/jobs/{job['id']}/metrics").json()["items"]
        ]
        assert episodes == list(range(150))
        _same_q_sets_as_a_local_run(client, done)


def test_a_small_sweep_runs_on_ray(on_ray):
    with on_ray.client() as client:
        sweep = client.post(
            "/v1/sweeps", json={"base": {**TINY, "episodes": 4}, "grid": {"seed": [1, 2, 3]}}
        ).json()
        deadline = time.monotonic() + 300  # three jobs, each evaluated with its planning
        while not sweep["done"]:
            assert time.monotonic() < deadline
            time.sleep(0.2)
            sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
        assert sweep["counts"]["succeeded"] == 3
