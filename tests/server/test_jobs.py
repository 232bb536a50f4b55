"""Jobs over HTTP against the real service: submit, progress, metrics, list, cancel,
idempotent submission."""

from __future__ import annotations

import csv
import io
import math
import time
import uuid
from datetime import UTC, datetime
from json import dumps, loads

import numba
import numpy as np
import pytest

import mofql
from client import _models as client_models
from mofql.agent import stored_tables
from mofql.policy import Policy
from tests.service import (
    TINY,
    Service,
    kill_worker_of,
    submit,
    until,
    wait_episode,
    wait_for,
)

PROBE_KEYS = {
    f"{axis}.{outcome}"
    for axis in ("evade_only", "target_only", "obstacle_only")
    for outcome in ("target", "captured", "collision", "out_of_bounds", "timeout")
} | {"return_hypervolume"}


def test_a_submitted_job_runs_to_success_with_every_episode_recorded(client):
    job = submit(client, name="first")
    assert job["status"] == "queued"
    assert job["progress"] == {"episode": 0, "total": 20, "global_hypervolume": None}
    assert job["quality"] is None
    assert job["config"]["n_rays"] == 3 and job["config"]["tau"] == 2.0  # defaults filled in
    done = wait_for(client, job["id"])
    assert done["status"] == "succeeded", done["error"]
    assert done["progress"]["episode"] == 20
    assert done["attempts"] == 1
    assert done["started_at"] <= done["finished_at"]
    metrics = client.get(f"/v1/jobs/{job['id']}/metrics").json()
    assert [m["episode"] for m in metrics["items"]] == list(range(20))
    assert metrics["next_cursor"] is None
    assert done["progress"]["global_hypervolume"] == metrics["items"][-1]["global_hypervolume"]
    assert done["steps"] == sum(m["steps"] for m in metrics["items"])
    assert set(done["quality"]) == {
        "target_only_target_rate",
        "obstacle_only_collision_rate",
        "evade_only_capture_rate",
        "return_hypervolume",
        "normalised_expected_utility",
    }
    assert {m["outcome"] for m in metrics["items"]} <= {
        "captured",
        "collision",
        "target",
        "out_of_bounds",
        "timeout",
    }


def test_the_service_log_has_a_line_for_each_event_of_a_job(service, client):
    name = "logged \x1b[31mred\nwith a second line"  # a user's name, escaped in the log
    finished = submit(client, name=name)["id"]
    assert wait_for(client, finished)["status"] == "succeeded"
    cancelled = submit(client, {**TINY, "episodes": 100_000}, name="long")["id"]
    wait_episode(client, cancelled, 1)
    client.post(f"/v1/jobs/{cancelled}/cancel")
    assert wait_for(client, cancelled)["status"] == "cancelled"

    def events(job_id: str, count: int) -> list[str]:
        """The job's lines of the log (the API's and the workers'), once there are `count`."""
        mark = f" server.jobs job {job_id} "
        lines = service.log.read_text().splitlines()
        said = [f"job {job_id} " + line.split(mark, 1)[1] for line in lines if mark in line]
        return said if len(said) >= count else []

    said = until(lambda: events(finished, 3), 30, "the job's events in the log")
    (claimed,) = [line for line in said if line.startswith(f"job {finished} claimed by worker ")]
    assert claimed.endswith(f" (attempt 1), name {name!r}")
    assert set(said) == {
        f"job {finished} submitted, name {name!r}",
        claimed,
        f"job {finished} succeeded, name {name!r}",
    }
    said = until(lambda: events(cancelled, 4), 30, "the cancelled job's events")
    assert {
        f"job {cancelled} submitted, name 'long'",
        f"job {cancelled} cancel requested, name 'long'",
        f"job {cancelled} cancelled, name 'long'",
    } < set(said)
    assert name not in service.log.read_text()  # the raw escape sequence and line break


def test_probes_come_every_probe_every_episodes_as_in_a_local_run(client):
    done = wait_for(client, submit(client, {**TINY, "probe_every": 5}, name="probed")["id"])
    assert done["status"] == "succeeded", done["error"]
    served = client.get(f"/v1/jobs/{done['id']}/metrics").json()["items"]
    probed = [m["episode"] for m in served if m["probe"] is not None]
    assert probed == [4, 9, 14, 19]
    assert all(m["probe"] is None for m in served if m["episode"] not in probed)
    for m in served:
        if m["probe"] is not None:
            assert set(m["probe"]) == PROBE_KEYS
            rates = {k: v for k, v in m["probe"].items() if k != "return_hypervolume"}
            assert all(0.0 <= v <= 1.0 for v in rates.values())
            for axis in ("evade_only", "target_only", "obstacle_only"):  # one outcome each
                assert sum(v for k, v in rates.items() if k.startswith(axis)) == pytest.approx(1)
            assert m["probe"]["return_hypervolume"] >= 0.0
    local = mofql.run(mofql.TrainConfig.from_dict(done["config"])).metrics
    assert served == [{**m.to_dict(), "episode_return": list(m.episode_return)} for m in local]


def test_the_evaluation_of_a_succeeded_job_and_its_quality(client, finished_job):
    answer = client.get(f"/v1/jobs/{finished_job['id']}/evaluation")
    assert answer.status_code == 200, answer.text
    evaluation = answer.json()
    assert finished_job["quality"] == evaluation["headline"]
    assert evaluation["starts"] == 200
    assert len(evaluation["preferences"]) == 28
    assert [p["preference"] for p in evaluation["preferences"][-3:]] == [
        "evade only",
        "target only",
        "obstacle only",
    ]
    assert evaluation["front"]["hypervolume"] == evaluation["headline"]["return_hypervolume"]
    listed = client.get("/v1/jobs", params={"status": "succeeded", "limit": 200}).json()["items"]
    assert [j["quality"] for j in listed if j["id"] == finished_job["id"]] == [
        evaluation["headline"]
    ]
    # the yardstick: the policy against the planner on the same starts and preferences
    yardstick = evaluation["yardstick"]
    assert yardstick is not None, "TINY's game plans within the budget"
    neu = finished_job["quality"]["normalised_expected_utility"]
    assert isinstance(neu, float) and math.isfinite(neu)
    assert neu == yardstick["normalised_expected_utility"] > 0
    assert yardstick["planner"] == {"beam": 64, "cell": 0.125, "headings": 16, "controllers": True}
    assert len(yardstick["regret"]) == len(evaluation["preferences"]) == 28
    assert all(math.isfinite(r) for r in yardstick["regret"])
    assert yardstick["mean_regret"] == pytest.approx(sum(yardstick["regret"]) / 28)
    for count in ("winnable_starts", "evadable_starts"):
        assert 0 <= yardstick[count] <= evaluation["starts"]
    for rate, count in (
        ("target_only_target_rate_on_winnable", "winnable_starts"),
        ("evade_only_capture_rate_on_evadable", "evadable_starts"),
    ):
        if yardstick[count] == 0:
            assert yardstick[rate] is None
        else:
            assert 0.0 <= yardstick[rate] <= 1.0


def _as_stored_before_the_yardstick(service: Service, job_id: str) -> None:
    """Rewrite a succeeded job's stored evaluation and quality as a job evaluated before the
    yardstick has them: without its keys."""
    pk = _job_pk(service, job_id)
    ((data,),) = service.sql("SELECT data FROM evaluations WHERE job_pk = :pk", pk=pk)
    data = loads(data) if isinstance(data, str) else data
    del data["yardstick"], data["headline"]["normalised_expected_utility"]
    service.sql("UPDATE evaluations SET data = :d WHERE job_pk = :pk", d=dumps(data), pk=pk)
    service.sql("UPDATE jobs SET quality = :q WHERE pk = :pk", q=dumps(data["headline"]), pk=pk)


def test_an_evaluation_stored_before_the_yardstick_is_served_with_nulls(service, client):
    done = wait_for(client, submit(client, name="before the yardstick")["id"])
    assert done["status"] == "succeeded", done["error"]
    new = client.get(f"/v1/jobs/{done['id']}/evaluation").json()
    _as_stored_before_the_yardstick(service, done["id"])
    job = client.get(f"/v1/jobs/{done['id']}").json()
    answer = client.get(f"/v1/jobs/{done['id']}/evaluation")
    assert answer.status_code == 200, answer.text
    old = answer.json()
    assert old["yardstick"] is None
    assert old["headline"]["normalised_expected_utility"] is None
    assert job["quality"] == old["headline"]
    # nothing else changes meaning
    unchanged = {k: v for k, v in new["headline"].items() if k != "normalised_expected_utility"}
    assert {k: v for k, v in old["headline"].items() if k in unchanged} == unchanged
    assert {k: v for k, v in old.items() if k not in ("yardstick", "headline")} == {
        k: v for k, v in new.items() if k not in ("yardstick", "headline")
    }
    listed = client.get("/v1/jobs", params={"status": "succeeded", "limit": 200}).json()["items"]
    assert [j["quality"] for j in listed if j["id"] == done["id"]] == [old["headline"]]
    # the client's models read both
    assert client_models.Evaluation.model_validate(old).yardstick is None
    assert client_models.Job.model_validate(job).quality.normalised_expected_utility is None
    parsed = client_models.Evaluation.model_validate(new)
    assert parsed.yardstick is not None and len(parsed.yardstick.regret) == 28
    assert parsed.headline.normalised_expected_utility == (
        parsed.yardstick.normalised_expected_utility
    )


def test_a_job_that_has_not_succeeded_has_no_evaluation(client):
    job = submit(client, {**TINY, "episodes": 100_000})
    early = client.get(f"/v1/jobs/{job['id']}/evaluation")  # queued or running
    assert early.status_code == 409
    assert early.headers["content-type"] == "application/problem+json"
    assert "only a succeeded job has an evaluation" in early.json()["detail"]
    client.post(f"/v1/jobs/{job['id']}/cancel")
    done = wait_for(client, job["id"], timeout=20)
    assert done["status"] == "cancelled" and done["quality"] is None
    late = client.get(f"/v1/jobs/{job['id']}/evaluation")
    assert late.status_code == 409
    assert f"job {job['id']} is cancelled" in late.json()["detail"]


def test_metrics_as_csv_hold_every_episode_of_the_json_with_probes_as_columns(client):
    done = wait_for(client, submit(client, {**TINY, "probe_every": 5}, name="csv")["id"])
    answer = client.get(f"/v1/jobs/{done['id']}/metrics.csv")
    assert answer.status_code == 200
    assert answer.headers["content-type"].startswith("text/csv")
    assert f"metrics-{done['id']}.csv" in answer.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(answer.text)))
    header = answer.text.splitlines()[0].split(",")
    assert header[:7] == [
        "episode",
        "steps",
        "global_hypervolume",
        "outcome",
        "return_ep",
        "return_et",
        "return_eo",
    ]
    assert set(header[7:]) == PROBE_KEYS
    served = client.get(f"/v1/jobs/{done['id']}/metrics").json()["items"]
    assert len(rows) == len(served) == 20
    for row, m in zip(rows, served, strict=True):
        assert int(row["episode"]) == m["episode"] and int(row["steps"]) == m["steps"]
        assert float(row["global_hypervolume"]) == m["global_hypervolume"]  # exactly
        assert row["outcome"] == m["outcome"]
        returns = [float(row[k]) for k in ("return_ep", "return_et", "return_eo")]
        assert returns == m["episode_return"]
        if m["probe"] is None:
            assert all(row[k] == "" for k in PROBE_KEYS)
        else:
            assert {k: float(row[k]) for k in PROBE_KEYS} == m["probe"]
    assert sum(row["return_hypervolume"] != "" for row in rows) == 4
    missing = client.get("/v1/jobs/job_nope/metrics.csv")
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"


def test_metrics_page_through_a_cursor(client, finished_job):
    pages, cursor = [], None
    while True:
        params = {"limit": 7} | ({"cursor": cursor} if cursor else {})
        page = client.get(f"/v1/jobs/{finished_job['id']}/metrics", params=params).json()
        pages.append([m["episode"] for m in page["items"]])
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert [len(p) for p in pages] == [7, 7, 6]
    assert [e for page in pages for e in page] == list(range(20))


def test_list_pages_newest_first_and_filters_by_status(client, finished_job):
    for _ in range(3):
        submit(client, {**TINY, "episodes": 1})
    seen, cursor = [], None
    while True:
        page = client.get("/v1/jobs", params={"limit": 2, **({"cursor": cursor} if cursor else {})})
        assert page.status_code == 200
        body = page.json()
        assert len(body["items"]) <= 2
        seen += [j["id"] for j in body["items"]]
        cursor = body["next_cursor"]
        if cursor is None:
            break
    assert len(seen) == len(set(seen)) >= 5
    created = [client.get(f"/v1/jobs/{i}").json()["created_at"] for i in seen]
    assert created == sorted(created, reverse=True)
    succeeded = client.get("/v1/jobs", params={"status": "succeeded", "limit": 200}).json()
    assert finished_job["id"] in [j["id"] for j in succeeded["items"]]
    assert {j["status"] for j in succeeded["items"]} == {"succeeded"}


def test_a_running_job_cancelled_stops_within_an_episode(client):
    job = submit(client, {**TINY, "episodes": 100_000})
    wait_for(client, job["id"], until=("running",))
    while client.get(f"/v1/jobs/{job['id']}").json()["progress"]["episode"] < 3:
        time.sleep(0.05)
    answer = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert answer.status_code == 200
    assert answer.json()["cancel_requested"] is True
    done = wait_for(client, job["id"], timeout=10)
    assert done["status"] == "cancelled"
    assert done["progress"]["episode"] < 100_000
    episodes = [m["episode"] for m in client.get(f"/v1/jobs/{job['id']}/metrics").json()["items"]]
    assert episodes == list(range(done["progress"]["episode"]))
    again = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert again.status_code == 409
    assert again.headers["content-type"] == "application/problem+json"
    assert "already cancelled" in again.json()["detail"]


def test_a_queued_job_is_cancelled_at_once(client):
    # two long jobs keep both workers busy, so the third waits in the queue
    blockers = [submit(client, {**TINY, "episodes": 100_000}) for _ in range(2)]
    queued = submit(client)
    try:
        answer = client.post(f"/v1/jobs/{queued['id']}/cancel").json()
        assert answer["status"] == "cancelled"
        assert answer["finished_at"] is not None
        assert client.get(f"/v1/jobs/{queued['id']}").json()["attempts"] == 0
    finally:
        for blocker in blockers:
            client.post(f"/v1/jobs/{blocker['id']}/cancel")
        for blocker in blockers:
            wait_for(client, blocker["id"], timeout=20)


def test_the_same_idempotency_key_answers_the_same_job_as_it_is_now(client):
    body = {"config": {**TINY, "seed": 41}, "name": "once"}
    first = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": "k-41"})
    second = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": "k-41"})
    assert first.status_code == second.status_code == 201
    assert second.json()["id"] == first.json()["id"]
    assert "idempotent-replayed" not in first.headers
    assert second.headers["idempotent-replayed"] == "true"
    # once the job has succeeded, a replay shows it succeeded, not queued as first stored
    finished = wait_for(client, first.json()["id"])
    assert finished["status"] == "succeeded"
    third = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": "k-41"})
    assert third.status_code == 201
    assert third.json()["status"] == "succeeded"
    assert third.json()["progress"] == finished["progress"]
    named = [
        j
        for j in client.get("/v1/jobs", params={"limit": 200}).json()["items"]
        if j["name"] == "once"
    ]
    assert len(named) == 1
    other = client.post(
        "/v1/jobs", json={**body, "name": "twice"}, headers={"Idempotency-Key": "k-41"}
    )
    assert other.status_code == 422
    assert "Idempotency-Key" in other.json()["detail"]


def test_an_empty_idempotency_key_is_refused_naming_the_header(client):
    body = {"config": {**TINY, "seed": 42}, "name": "empty key"}
    answer = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": ""})
    assert answer.status_code == 422
    assert answer.headers["content-type"].startswith("application/problem+json")
    assert answer.json()["errors"][0]["field"].endswith("Idempotency-Key"), answer.json()
    named = client.get("/v1/jobs", params={"limit": 200}).json()["items"]
    assert not any(j["name"] == "empty key" for j in named)  # nothing was stored


def test_every_answer_tells_browsers_not_to_sniff_its_type(client):
    job = wait_for(client, submit(client, {**TINY, "seed": 43})["id"])
    for path in (
        "/healthz",
        "/v1/jobs",
        "/v1/jobs/job_nope",  # a problem
        f"/v1/policies/{job['id']}/download",
        f"/v1/policies/{job['id']}/front.png",
    ):
        answer = client.get(path)
        assert answer.headers["x-content-type-options"] == "nosniff", path
    too_large = client.post("/v1/jobs", content=b"x" * 2_000_000)
    assert too_large.status_code == 413
    assert too_large.headers["x-content-type-options"] == "nosniff"


def test_unknown_ids_are_404_problems(client):
    for method, path in [
        ("GET", "/v1/jobs/job_nope"),
        ("GET", "/v1/jobs/job_nope/metrics"),
        ("GET", "/v1/jobs/job_nope/evaluation"),
        ("POST", "/v1/jobs/job_nope/cancel"),
        ("POST", "/v1/policies/job_nope/act"),
        ("GET", "/v1/policies/job_nope/front"),
        ("GET", "/v1/policies/job_nope/download"),
        ("GET", "/v1/sweeps/sweep_nope"),
    ]:
        body = {"observation": [1, 1, 1, 0], "theta": 0, "phi": 0} if path.endswith("act") else None
        answer = client.request(method, path, json=body)
        assert answer.status_code == 404, (method, path, answer.text)
        assert answer.headers["content-type"] == "application/problem+json"
        assert "nope" in answer.json()["detail"]


def test_one_key_submitted_at_once_from_many_clients_creates_one_job(service):
    import threading

    body = {"config": {**TINY, "seed": 77}, "name": "racing"}
    answers: list = []

    def post() -> None:
        with service.client() as c:
            answers.append(c.post("/v1/jobs", json=body, headers={"Idempotency-Key": "race-77"}))

    threads = [threading.Thread(target=post) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [a.status_code for a in answers] == [201] * 8
    assert len({a.json()["id"] for a in answers}) == 1
    with service.client() as c:
        named = [
            j
            for j in c.get("/v1/jobs", params={"limit": 200}).json()["items"]
            if j["name"] == "racing"
        ]
    assert len(named) == 1


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="a machine of one core")
def test_a_worker_on_two_threads_trains_the_serial_policy(tmp_path):
    config = {**TINY, "episodes": 4, "n_rays": 12, "alpha": 0.3}
    service = Service(tmp_path, workers=1, MOFQL_WORKER_THREADS="2")
    service.start()
    try:
        with service.client() as c:
            done = wait_for(c, submit(c, config)["id"])
            assert done["status"] == "succeeded", done["error"]
            served = Policy.from_bytes(c.get(f"/v1/policies/{done['id']}/download").content)
    finally:
        service.stop()
    local = mofql.run(mofql.TrainConfig.from_dict(done["config"])).policy
    assert local.tables.counts.max() > 1
    np.testing.assert_array_equal(served.tables.counts, local.tables.counts)
    np.testing.assert_array_equal(served.tables.points, stored_tables(local.tables).points)


# --- managing work: delete, resume, the checkpoint as a policy, retention ---
# the tables holding a job's rows, by its pk
OWNED = (
    "episode_metrics",
    "q_set_points",
    "front_points",
    "policies",
    "evaluations",
    "checkpoints",
    "job_attempts",
)
ACT = {"observation": [6, 3, 2.5, 0.2, -1.0], "theta": 0.5, "phi": 0.5}


def _job_pk(service: Service, job_id: str) -> int:
    return service.sql("SELECT pk FROM jobs WHERE id = :id", id=job_id)[0][0]


def _owned_rows(service: Service, job_pk: int) -> dict[str, int]:
    return {
        table: service.sql(f"SELECT count(*) FROM {table} WHERE job_pk = :pk", pk=job_pk)[0][0]
        for table in OWNED
    }


class _StopAfter(mofql.Reporter):
    """Stops a local run after `episodes` episodes, as a cancel does."""

    def __init__(self, episodes: int) -> None:
        self.episodes, self.done = episodes, 0

    def episode(self, metrics) -> None:
        self.done += 1

    def should_stop(self) -> bool:
        return self.done >= self.episodes


def _tables_after(config: dict, episodes: int):
    """The Q-tables of a local run of `config` after its first `episodes` episodes."""
    return mofql.run(mofql.TrainConfig.from_dict(config), _StopAfter(episodes)).policy.tables


def _served_metrics(client, job_id: str) -> list[dict]:
    return client.get(f"/v1/jobs/{job_id}/metrics").json()["items"]


def _local_metrics(result) -> list[dict]:
    return [{**m.to_dict(), "episode_return": list(m.episode_return)} for m in result.metrics]


def test_a_deleted_job_leaves_no_row_behind_and_its_policy_answers_no_more(backend_service):
    service = backend_service
    body = {"config": {**TINY, "seed": 61, "probe_every": 5}, "name": "to delete"}
    key = f"delete-{uuid.uuid4().hex}"
    with service.client() as client:
        first = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": key}).json()
        done = wait_for(client, first["id"])
        assert done["status"] == "succeeded", done["error"]
        assert client.post(f"/v1/policies/{done['id']}/act", json=ACT).status_code == 200
        pk = _job_pk(service, done["id"])
        before = _owned_rows(service, pk)
        assert all(before[t] > 0 for t in OWNED if t != "checkpoints"), before

        answer = client.delete(f"/v1/jobs/{done['id']}")
        assert answer.status_code == 204 and answer.content == b""
        assert _owned_rows(service, pk) == dict.fromkeys(OWNED, 0)
        assert service.sql("SELECT count(*) FROM jobs WHERE pk = :pk", pk=pk) == [(0,)]
        assert service.sql("SELECT count(*) FROM idempotency_keys WHERE key = :k", k=key) == [(0,)]
        for method, path, json in (
            ("GET", f"/v1/jobs/{done['id']}", None),
            ("GET", f"/v1/jobs/{done['id']}/metrics", None),
            ("POST", f"/v1/policies/{done['id']}/act", ACT),  # it was in the API's memory
            ("GET", f"/v1/policies/{done['id']}/download", None),
            ("DELETE", f"/v1/jobs/{done['id']}", None),
        ):
            gone = client.request(method, path, json=json)
            assert gone.status_code == 404, (method, path, gone.text)
        again = client.post("/v1/jobs", json=body, headers={"Idempotency-Key": key})
        assert again.status_code == 201 and "idempotent-replayed" not in again.headers
        assert again.json()["id"] != done["id"]  # the key answers no deleted job
        wait_for(client, again.json()["id"])


def test_a_running_job_is_deleted_only_once_cancelled_and_then_with_its_checkpoint(service, client):
    job = submit(client, {**TINY, "episodes": 100_000, "seed": 64})
    wait_episode(client, job["id"], 12)  # past its first checkpoint
    refused = client.delete(f"/v1/jobs/{job['id']}")
    assert refused.status_code == 409
    assert refused.headers["content-type"] == "application/problem+json"
    assert refused.json()["type"] == "urn:mofql:conflict"
    assert (
        "is running: only a finished job can be deleted; cancel it first"
        in (refused.json()["detail"])
    )
    assert client.get(f"/v1/jobs/{job['id']}").json()["status"] == "running"
    client.post(f"/v1/jobs/{job['id']}/cancel")
    assert wait_for(client, job["id"], timeout=20)["status"] == "cancelled"
    pk = _job_pk(service, job["id"])
    kept = _owned_rows(service, pk)
    assert kept["checkpoints"] == 1 and kept["job_attempts"] == 1 and kept["episode_metrics"] >= 12
    assert client.delete(f"/v1/jobs/{job['id']}").status_code == 204
    assert _owned_rows(service, pk) == dict.fromkeys(OWNED, 0)
    assert client.get(f"/v1/jobs/{job['id']}").status_code == 404


def test_a_cancelled_job_resumed_ends_as_an_uninterrupted_run(backend_service):
    service = backend_service
    config = {**TINY, "episodes": 600, "seed": 62}  # a probe every 50 episodes
    with service.client() as client:
        job = submit(client, config, name="resumed")
        wait_episode(client, job["id"], 12)
        # while it runs: its last checkpoint (every 10 episodes here) as a policy file
        running = client.get(f"/v1/jobs/{job['id']}/checkpoint/policy")
        assert running.status_code == 200, running.text
        assert running.headers["content-type"] == "application/octet-stream"
        at = int(running.headers["checkpoint-episodes"])
        assert at >= 10 and at % 10 == 0
        assert f"episode-{at}.npz" in running.headers["content-disposition"]
        policy = Policy.from_bytes(running.content)
        assert isinstance(policy.act(np.array(ACT["observation"]), 0.5, 0.5), float)
        np.testing.assert_array_equal(
            policy.tables.points, stored_tables(_tables_after(config, at)).points
        )

        assert client.post(f"/v1/jobs/{job['id']}/resume").status_code == 409  # running
        client.post(f"/v1/jobs/{job['id']}/cancel")
        cancelled = wait_for(client, job["id"], timeout=20)
        assert cancelled["status"] == "cancelled"
        stopped = cancelled["progress"]["episode"]
        assert 12 <= stopped < 600
        # cancelled: its checkpoint is where it stopped, not the last periodic one
        last = client.get(f"/v1/jobs/{job['id']}/checkpoint/policy")
        assert last.status_code == 200 and int(last.headers["checkpoint-episodes"]) == stopped
        np.testing.assert_array_equal(
            Policy.from_bytes(last.content).tables.points,
            stored_tables(_tables_after(config, stopped)).points,
        )

        resumed = client.post(f"/v1/jobs/{job['id']}/resume")
        assert resumed.status_code == 200, resumed.text
        queued = resumed.json()
        assert queued["status"] == "queued"
        assert queued["finished_at"] is None and queued["cancel_requested"] is False
        done = wait_for(client, job["id"])
        assert done["status"] == "succeeded", done["error"]
        assert done["attempts"] == 2

        uninterrupted = mofql.run(mofql.TrainConfig.from_dict(done["config"]))
        assert _served_metrics(client, job["id"]) == _local_metrics(uninterrupted)
        assert done["steps"] == sum(m.steps for m in uninterrupted.metrics)  # none redone
        served = Policy.from_bytes(client.get(f"/v1/policies/{job['id']}/download").content)
        np.testing.assert_array_equal(served.tables.counts, uninterrupted.policy.tables.counts)
        np.testing.assert_array_equal(
            served.tables.points, stored_tables(uninterrupted.policy.tables).points
        )
        attempts = service.sql(
            "SELECT result, resumed_from FROM job_attempts WHERE job_pk = :pk ORDER BY attempt",
            pk=_job_pk(service, job["id"]),
        )
        assert attempts == [("cancelled", 0), ("succeeded", stopped)]

        again = client.post(f"/v1/jobs/{job['id']}/resume")
        assert again.status_code == 409 and again.json()["type"] == "urn:mofql:conflict"
        assert (
            "is succeeded: only a cancelled or failed job can be resumed"
            in (again.json()["detail"])
        )
        gone = client.get(f"/v1/jobs/{job['id']}/checkpoint/policy")
        assert gone.status_code == 409
        assert f"GET /v1/policies/{job['id']}/download" in gone.json()["detail"]
        for path in ("/v1/jobs/job_nope/resume", "/v1/jobs/job_nope/checkpoint/policy"):
            method = "POST" if path.endswith("resume") else "GET"
            assert client.request(method, path).status_code == 404


def test_a_failed_job_resumes_with_fresh_tries_from_its_checkpoint(tmp_path):
    config = {**TINY, "episodes": 400, "seed": 63}
    service = Service(tmp_path, workers=1, MOFQL_MAX_ATTEMPTS="1")
    service.start()
    try:
        with service.client() as client:
            job = submit(client, config)
            wait_episode(client, job["id"], 15)
            kill_worker_of(service, job["id"])  # its one try lost: the next claim gives up
            failed = wait_for(client, job["id"], timeout=60)
            assert failed["status"] == "failed"
            assert failed["error"].startswith("gave up after 1 attempts")
            said = f"server.jobs job {job['id']} failed, name None, error {failed['error']!r}"
            until(lambda: said in service.log.read_text(), 30, "the log's line of the failure")
            checkpoint = client.get(f"/v1/jobs/{job['id']}/checkpoint/policy")
            assert checkpoint.status_code == 200
            at = int(checkpoint.headers["checkpoint-episodes"])
            assert at >= 10
            np.testing.assert_array_equal(
                Policy.from_bytes(checkpoint.content).tables.points,
                stored_tables(_tables_after(config, at)).points,
            )

            resumed = client.post(f"/v1/jobs/{job['id']}/resume")
            assert resumed.status_code == 200 and resumed.json()["error"] is None
            done = wait_for(client, job["id"], timeout=120)
            assert done["status"] == "succeeded", done["error"]  # a try of its own again
            assert done["attempts"] == 3  # killed, gave up, resumed
            uninterrupted = mofql.run(mofql.TrainConfig.from_dict(done["config"]))
            assert _served_metrics(client, job["id"]) == _local_metrics(uninterrupted)
            served = Policy.from_bytes(client.get(f"/v1/policies/{job['id']}/download").content)
            np.testing.assert_array_equal(
                served.tables.points, stored_tables(uninterrupted.policy.tables).points
            )
    finally:
        service.stop()


RETENTION_SECONDS = 4.0


def test_finished_jobs_and_emptied_sweeps_are_deleted_once_older_than_the_retention(tmp_path):
    service = Service(tmp_path, MOFQL_RETENTION_DAYS=str(RETENTION_SECONDS / 86400))
    service.start()
    try:
        with service.client() as client:
            long = submit(client, {**TINY, "episodes": 100_000})
            sweep = client.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": [1]}}).json()
            job = wait_for(client, submit(client, {**TINY, "seed": 65})["id"])
            assert job["status"] == "succeeded", job["error"]
            assert client.post(f"/v1/policies/{job['id']}/act", json=ACT).status_code == 200
            pk = _job_pk(service, job["id"])
            while client.get(f"/v1/jobs/{job['id']}").status_code == 200:
                time.sleep(0.1)
            gone_at = datetime.now(UTC)
            finished_at = datetime.fromisoformat(job["finished_at"])
            # not before its time, and within a check (every half retention) of it
            seconds = (gone_at - finished_at).total_seconds()
            assert RETENTION_SECONDS <= seconds < RETENTION_SECONDS + 5, seconds
            assert _owned_rows(service, pk) == dict.fromkeys(OWNED, 0)
            assert client.post(f"/v1/policies/{job['id']}/act", json=ACT).status_code == 404

            cell = sweep["cells"][0]["job_id"]
            assert client.get(f"/v1/jobs/{cell}").status_code == 404  # finished long enough
            assert client.get(f"/v1/sweeps/{sweep['id']}").status_code == 404
            assert service.sql("SELECT count(*) FROM sweeps") == [(0,)]

            # the running job, older than the retention, stays; once cancelled it goes too
            assert client.get(f"/v1/jobs/{long['id']}").json()["status"] == "running"
            client.post(f"/v1/jobs/{long['id']}/cancel")
            cancelled = wait_for(client, long["id"], timeout=20)
            assert cancelled["status"] == "cancelled"
            deadline = time.monotonic() + RETENTION_SECONDS + 10
            while client.get(f"/v1/jobs/{long['id']}").status_code == 200:
                assert time.monotonic() < deadline
                time.sleep(0.1)
            assert service.sql("SELECT count(*) FROM jobs") == [(0,)]
    finally:
        service.stop()


def test_a_job_trains_against_a_mixture_of_scenarios_with_falling_step_sizes(client):
    """The learner's settings travel through the service: the stored config keeps them and
    the served policy is the local run's."""
    config = {
        **TINY,
        "episodes": 12,
        "alpha_decay": 0.5,
        "train_scenarios": ["straight", "slow_pursuer", "close_starts"],
    }
    done = wait_for(client, submit(client, config)["id"])
    assert done["status"] == "succeeded", done["error"]
    assert done["config"]["train_scenarios"] == ["straight", "slow_pursuer", "close_starts"]
    assert done["config"]["alpha_decay"] == 0.5
    served = Policy.from_bytes(client.get(f"/v1/policies/{done['id']}/download").content)
    local = mofql.run(mofql.TrainConfig.from_dict(done["config"])).policy
    np.testing.assert_array_equal(served.tables.points, stored_tables(local.tables).points)
    constant = mofql.run(mofql.TrainConfig.from_dict({**done["config"], "alpha_decay": 0.0}))
    assert not np.array_equal(constant.policy.tables.points, local.tables.points)
