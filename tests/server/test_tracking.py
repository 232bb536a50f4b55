"""A service whose operator set MOFQL_TRACKING: each job is a run in MLflow (a real SQLite
store, read back with MLflow's client) and a folder of TensorBoard event files (read back
with TensorBoard's reader), and an attempt that resumes a job continues its run."""

from __future__ import annotations

from pathlib import Path

import pytest
from mlflow import MlflowClient
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from mofql.config import TrainConfig
from mofql.tracking import JOB_TAG, config_params
from tests.service import LONG, Service, resumed_after_a_kill, submit, wait_for

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """A service (2 workers) tracking on MLflow and TensorBoard in its own folder (MLflow's
    artifacts: ./mlruns of its working directory, that folder)."""
    folder = tmp_path_factory.mktemp("tracked")
    spec = f"mlflow:sqlite:///{folder / 'runs.db'},tensorboard:{folder / 'tb'}"
    service = Service(folder, MOFQL_TRACKING=spec)
    service.start()
    yield service
    service.stop()


def _run_of(service: Service, job_id: str):
    """The MLflow client of the service's store, and the one run tagged with `job_id`."""
    client = MlflowClient(f"sqlite:///{service.directory / 'runs.db'}")
    experiment = client.get_experiment_by_name("mofql")
    (found,) = client.search_runs([experiment.experiment_id], f"tags.`{JOB_TAG}` = '{job_id}'")
    return client, found


def _served_metrics(http, job_id: str) -> list[dict]:
    return http.get(f"/v1/jobs/{job_id}/metrics", params={"limit": 200}).json()["items"]


def _scalars(service: Service, job_id: str, tag: str) -> list[tuple[int, float]]:
    events = EventAccumulator(str(service.directory / "tb" / job_id), size_guidance={"scalars": 0})
    events.Reload()
    return [(e.step, e.value) for e in events.Scalars(tag)]


def test_a_job_is_a_run_tagged_with_its_id_with_every_episode_and_its_policy(tracked, tmp_path):
    with tracked.client() as http:
        done = wait_for(http, submit(http, name="tracked one")["id"])
        assert done["status"] == "succeeded", done["error"]
        served = _served_metrics(http, done["id"])
        policy_file = http.get(f"/v1/policies/{done['id']}/download").content
    client, found = _run_of(tracked, done["id"])
    assert found.info.run_name == "tracked one" and found.info.status == "FINISHED"
    assert found.data.params == config_params(TrainConfig.from_dict(done["config"]))
    history = [(m.step, m.value) for m in client.get_metric_history(found.info.run_id, "steps")]
    assert history == [(m["episode"], m["steps"]) for m in served]
    assert len(served) == done["config"]["episodes"]
    run_id = found.info.run_id
    assert Path(client.download_artifacts(run_id, "policy.npz", str(tmp_path))).read_bytes() == (
        policy_file
    )
    curve = Path(client.download_artifacts(run_id, "curve.png", str(tmp_path)))
    assert curve.read_bytes().startswith(PNG)
    assert [step for step, _ in _scalars(tracked, done["id"], "steps")] == [
        m["episode"] for m in served
    ]


def test_a_job_whose_worker_was_killed_goes_on_in_the_same_run_with_no_episode_twice(tracked):
    with tracked.client() as http:
        job = resumed_after_a_kill(tracked, http, LONG, "killed")
        served = _served_metrics(http, job["id"])
    assert [m["episode"] for m in served] == list(range(LONG["episodes"]))
    client, found = _run_of(tracked, job["id"])  # one run of the two attempts
    assert found.info.status == "FINISHED"
    history = client.get_metric_history(found.info.run_id, "global_hypervolume")
    assert [(m.step, m.value) for m in history] == [
        (m["episode"], m["global_hypervolume"]) for m in served
    ]
    captured = client.get_metric_history(found.info.run_id, "outcomes/captured")
    assert captured[-1].value == sum(m["outcome"] == "captured" for m in served)
    steps = [step for step, _ in _scalars(tracked, job["id"], "global_hypervolume")]
    assert steps == list(range(LONG["episodes"]))
