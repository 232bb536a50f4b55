"""Limits by cost: a job or sweep whose estimated memory or time (mofql.cost) is over the
server's limits is refused with a 422 before anything is stored; the API's policy cache
holds at most its budget of bytes."""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from mofql.starts import evaluation_starts
from server.auth import ANONYMOUS
from server.db import Database
from server.policies.service import policy_file
from server.policy_cache import PolicyCache, policy_bytes
from server.settings import Settings
from tests.service import TINY, Service, submit, wait_for

# the job: 48,000 rules x 101 actions x H = 200, two tables of 23 GB each
HUGE_TABLES = {
    "inputs": "paper",
    "distance_sets": 20,
    "angle_sets": 6,
    "n_actions": 101,
    "n_rays": 200,
    "episodes": 1,
}


@pytest.fixture(scope="module")
def limited(tmp_path_factory) -> Iterator[Service]:
    # the sweep limit at 2 hours of one core
    service = Service(tmp_path_factory.mktemp("limits"), workers=1, MOFQL_MAX_SWEEP_SECONDS="7200")
    service.start()
    yield service
    service.stop()


@pytest.fixture
def http(limited: Service) -> Iterator[httpx.Client]:
    with limited.client() as c:
        yield c


def _refused(answer: httpx.Response, field: str) -> list[dict]:
    assert answer.status_code == 422, answer.text
    assert answer.headers["content-type"] == "application/problem+json"
    errors = answer.json()["errors"]
    assert {e["field"] for e in errors} == {field}
    assert all(e["type"] == "cost" for e in errors)
    return errors


def test_a_job_whose_tables_would_not_fit_is_refused_naming_its_size(limited, http):
    before = limited.sql("SELECT COUNT(*) FROM jobs")[0][0]
    (error,) = _refused(http.post("/v1/jobs", json={"config": HUGE_TABLES}), "config")
    assert "GiB of memory" in error["message"]
    assert "n_actions" in error["message"] and "n_rays" in error["message"]
    assert "allows 2.0 GiB per job" in error["message"]
    assert limited.sql("SELECT COUNT(*) FROM jobs")[0][0] == before  # nothing stored


def test_a_job_that_could_run_for_weeks_is_refused_naming_its_time(http):
    # each within its field's range; together 1e6 episodes x 10,000 steps at H = 200
    long = {"episodes": 1_000_000, "max_steps": 10_000, "n_rays": 200}
    errors = _refused(http.post("/v1/jobs", json={"config": long}), "config")
    assert any("days of one core" in e["message"] for e in errors)
    assert any("168.0 hours of one core per job" in e["message"] for e in errors)
    # the eval_starts: its mean global hypervolume over 100,000 starts per episode
    many_starts = {"eval_starts": 100_000, "episodes": 1_000_000}
    (error,) = _refused(http.post("/v1/jobs", json={"config": many_starts}), "config")
    assert "eval_starts" in error["message"]


def test_a_sweep_is_limited_by_its_total_and_each_cell_by_its_own(limited, http):
    before = limited.sql("SELECT COUNT(*) FROM jobs")[0][0]
    # 40 cells of an hour each (the README's default job is minutes): 40 hours > 2
    total = http.post(
        "/v1/sweeps",
        json={"base": {"episodes": 40_000}, "grid": {"seed": list(range(40))}},
    )
    (error,) = _refused(total, "grid")
    assert "the 40 cells could need" in error["message"]
    assert "allows 2.0 hours per sweep" in error["message"]
    # one cell over the job limit is named by its cell
    cell = http.post("/v1/sweeps", json={"base": HUGE_TABLES, "grid": {"n_rays": [3, 200]}})
    (error,) = _refused(cell, "grid[n_rays=200]")
    assert "GiB of memory" in error["message"]
    assert limited.sql("SELECT COUNT(*) FROM jobs")[0][0] == before
    # within the limits the same sweep is stored
    fine = http.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": list(range(40))}})
    assert fine.status_code == 201, fine.text


def test_the_limits_are_settings(tmp_path):
    service = Service(tmp_path, workers=1, MOFQL_MAX_JOB_MEMORY_BYTES=str(32 * 1024**2))
    service.start()
    try:
        with service.client() as http:
            # the defaults' 7776 rules need about 60 MiB
            (error,) = _refused(http.post("/v1/jobs", json={"config": {}}), "config")
            assert "allows 32.0 MiB per job" in error["message"]
            assert http.post("/v1/jobs", json={"config": TINY}).status_code == 201
    finally:
        service.stop()


def test_the_policy_cache_holds_at_most_its_budget_in_bytes(service: Service):
    with service.client() as http:
        ids = [wait_for(http, submit(http, {**TINY, "seed": s})["id"])["id"] for s in range(3)]
    db = Database(Settings(database_url=service.database_url))
    try:
        load = functools.partial(policy_file, db, token=ANONYMOUS)
        one = policy_bytes(PolicyCache(load, 0).get(ids[0]).policy)
        cache = PolicyCache(load, 2 * one)  # room for two
        policies = [cache.get(i).policy for i in ids]
        assert cache.held_bytes == 2 * one
        assert cache.warm(ids[0]) is None  # the least recently used went
        warm = cache.warm(ids[2])
        assert warm is not None and warm.policy is policies[2]
        # a policy larger than the whole budget is answered and kept alone (not read again
        # by every query of it), whatever else was kept going
        small = PolicyCache(load, one - 1)
        observation = policies[1].observe(evaluation_starts(policies[1].config)[0])
        served = small.get(ids[1]).policy
        assert served.act(observation, 0.5, 0.5) == policies[1].act(observation, 0.5, 0.5)
        kept = small.warm(ids[1])
        assert kept is not None and kept.policy is served and small.held_bytes == one
        assert small.get(ids[1]).policy is served  # from memory
        small.get(ids[2])
        assert small.warm(ids[1]) is None and small.held_bytes == one  # one at a time
        none = PolicyCache(load, 0)  # a budget of 0 keeps none
        none.get(ids[0])
        assert none.held_bytes == 0 and none.warm(ids[0]) is None
    finally:
        db.dispose()


def test_each_token_has_its_own_quota_of_queued_jobs(tmp_path):
    service = Service(tmp_path, workers=1, MOFQL_MAX_QUEUED_JOBS_PER_TOKEN="3")
    service.start()
    try:
        tokens = [service.command("token", "create", "--name", n).stdout.strip() for n in "ab"]
        a, b = (service.client(headers={"Authorization": f"Bearer {t}"}) for t in tokens)
        with a, b:
            running = submit(a, {**TINY, "episodes": 100_000})  # holds the one worker
            wait_for(a, running["id"], until=("running",))
            queued = [submit(a, {**TINY, "seed": s}) for s in range(3)]
            stored = service.sql("SELECT COUNT(*) FROM jobs")[0][0]

            refused = a.post("/v1/jobs", json={"config": TINY})
            assert refused.status_code == 429, refused.text
            assert refused.headers["content-type"] == "application/problem+json"
            assert int(refused.headers["retry-after"]) > 0
            problem = refused.json()
            assert problem["type"] == "urn:mofql:quota"
            assert "3 queued jobs" in problem["detail"] and "at most 3" in problem["detail"]
            sweep = a.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": [7, 8]}})
            assert sweep.status_code == 429
            assert service.sql("SELECT COUNT(*) FROM jobs")[0][0] == stored  # nothing added

            # another token's quota is its own; a sweep counts all its cells
            assert (
                b.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": [1, 2]}}).status_code
                == 201
            )
            assert (
                b.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": [3, 4]}}).status_code
                == 429
            )
            # a cancelled job frees its place
            a.post(f"/v1/jobs/{queued[0]['id']}/cancel")
            assert a.post("/v1/jobs", json={"config": TINY}).status_code == 201
            a.post(f"/v1/jobs/{running['id']}/cancel")
    finally:
        service.stop()


def _memory(pid: int, field: str) -> int:
    """`VmRSS` or `VmHWM` (the peak) of a process, in bytes."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise AssertionError(field)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_concurrent_first_queries_read_a_policy_once_and_a_larger_one_is_refused(tmp_path):
    """20 acts at once on a cold 64 MiB policy read it once (the API's peak grows by less
    than the cache's budget and one policy: measured 115 MiB, 1388 MiB when each query read
    its own copy); a job whose policy could not be kept in
    the cache at all is refused at submission, naming both sizes."""
    budget = 100 * 1024**2
    service = Service(tmp_path, workers=1, MOFQL_POLICY_CACHE_BYTES=str(budget))
    service.start()
    try:
        with service.client() as http:
            big = {**TINY, "episodes": 2, "max_steps": 20, "n_rays": 20}  # 64 MiB of tables
            job = wait_for(http, submit(http, big)["id"], timeout=300)["id"]
            larger = http.post("/v1/jobs", json={"config": {**big, "n_rays": 40}})
            (error,) = _refused(larger, "config")
            assert "policy would hold 127.1 MiB in memory" in error["message"]
            assert "(100.0 MiB, MOFQL_POLICY_CACHE_BYTES)" in error["message"]
        api = service.process.pid
        before = _memory(api, "VmRSS")
        body = {"observation": [5.0, 4.0, 2.0, -0.3, 1.2], "theta": 0.5, "phi": 0.5}
        url = f"{service.url}/v1/policies/{job}/act"
        with ThreadPoolExecutor(20) as pool:
            answers = list(pool.map(lambda _: httpx.post(url, json=body, timeout=120), range(20)))
        assert {a.status_code for a in answers} == {200}
        assert len({a.json()["steering"] for a in answers}) == 1
        grown = _memory(api, "VmHWM") - before
        one = 64.2 * 1024**2
        assert grown < budget + one, f"the API's peak grew by {grown / 1024**2:.0f} MiB"
    finally:
        service.stop()
