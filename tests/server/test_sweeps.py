"""Sweeps: one job per grid cell, read back as a table."""

from __future__ import annotations

import time

from server.sweeps.service import NAME_LENGTH, cell_name
from tests.service import TINY, until


def test_a_sweep_runs_one_job_per_cell_and_tabulates_them(client):
    grid = {"n_rays": [3, 4], "tau": [1.0, 5.0]}
    answer = client.post(
        "/v1/sweeps", json={"base": {**TINY, "episodes": 5}, "grid": grid, "name": "grid"}
    )
    assert answer.status_code == 201, answer.text
    sweep = answer.json()
    assert sweep["fields"] == ["n_rays", "tau"]
    assert [c["values"] for c in sweep["cells"]] == [
        {"n_rays": 3, "tau": 1.0},
        {"n_rays": 3, "tau": 5.0},
        {"n_rays": 4, "tau": 1.0},
        {"n_rays": 4, "tau": 5.0},
    ]
    deadline = time.monotonic() + 60
    while not sweep["done"] and time.monotonic() < deadline:
        time.sleep(0.2)
        sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
    assert sweep["done"]
    assert sweep["counts"]["succeeded"] == 4
    for cell in sweep["cells"]:
        job = client.get(f"/v1/jobs/{cell['job_id']}").json()
        assert job["sweep_id"] == sweep["id"]
        assert job["config"]["n_rays"] == cell["values"]["n_rays"]
        assert job["config"]["tau"] == cell["values"]["tau"]
        assert job["config"]["episodes"] == 5
        assert cell["final_global_hypervolume"] == job["progress"]["global_hypervolume"]
        assert cell["wall_time"] > 0
        assert cell["quality"] == job["quality"] and cell["quality"] is not None
        # each cell's job named by the sweep and its values, told apart in a list of jobs
        values = cell["values"]
        assert job["name"] == f"grid · n_rays={values['n_rays']}, tau={values['tau']:g}"
    listed = client.get("/v1/sweeps").json()["items"]
    assert sweep["id"] in [s["id"] for s in listed]


def test_a_cells_name_is_the_sweeps_and_its_values_as_long_as_a_name_may_be():
    values = {"exploration": "minmax", "rays": [[0.1, 0.2]], "gamma": 0.9}
    assert cell_name(None, values) == "exploration=minmax, rays=((0.1, 0.2)), gamma=0.9"
    assert cell_name("study", {"seed": 3}) == "study · seed=3"
    long = cell_name("s" * NAME_LENGTH, {"seed": 3})
    assert len(long) == NAME_LENGTH and long.endswith("s…")


def test_a_bad_cell_is_refused_naming_the_cell_and_creates_nothing(client):
    before = len(client.get("/v1/jobs", params={"limit": 200}).json()["items"])
    answer = client.post("/v1/sweeps", json={"base": TINY, "grid": {"tau": [1.0, -2.0]}})
    assert answer.status_code == 422
    error = answer.json()["errors"][0]
    assert error["field"] == "grid.tau" and "tau=-2.0" in error["message"]
    unknown = client.post("/v1/sweeps", json={"grid": {"learning_rate": [0.1]}})
    assert unknown.status_code == 422
    assert unknown.json()["errors"][0]["field"] == "grid.learning_rate"
    cross = client.post(
        "/v1/sweeps",
        json={"grid": {"start_evader_y_min": [8.0, 9.5]}, "base": {"start_evader_y_max": 9.0}},
    )
    assert cross.status_code == 422
    assert "start_evader_y_min=9.5" in cross.json()["errors"][0]["field"]
    assert len(client.get("/v1/jobs", params={"limit": 200}).json()["items"]) == before
    empty = client.post("/v1/sweeps", json={"grid": {"tau": []}})
    assert empty.status_code == 422


def _episodes(client, job_id: str) -> int:
    return client.get(f"/v1/jobs/{job_id}").json()["progress"]["episode"]


def test_a_sweep_is_cancelled_in_one_request_and_then_deleted_with_its_jobs(backend_service):
    service = backend_service
    long = {**TINY, "episodes": 100_000}
    with service.client() as client:
        sweep = client.post("/v1/sweeps", json={"base": long, "grid": {"seed": [1, 2, 3, 4]}})
        assert sweep.status_code == 201, sweep.text
        sweep_id = sweep.json()["id"]
        jobs = [c["job_id"] for c in sweep.json()["cells"]]
        # two workers: the first two cells run, the last two wait
        until(lambda: all(_episodes(client, j) > 0 for j in jobs[:2]), what="two cells running")
        waiting = jobs[3]
        assert client.get(f"/v1/jobs/{waiting}").json()["status"] == "queued"
        for method, path, detail in (
            ("DELETE", f"/v1/sweeps/{sweep_id}", "queued or running: cancel it first"),
            ("DELETE", f"/v1/jobs/{waiting}", "is queued: only a finished job can be deleted"),
            ("POST", f"/v1/jobs/{waiting}/resume", "is queued: only a cancelled or failed job"),
            ("GET", f"/v1/jobs/{waiting}/checkpoint/policy", "has no checkpoint yet"),
        ):
            refused = client.request(method, path)
            assert refused.status_code == 409, (method, path, refused.text)
            assert refused.json()["type"] == "urn:mofql:conflict"
            assert detail in refused.json()["detail"], refused.json()["detail"]

        answer = client.post(f"/v1/sweeps/{sweep_id}/cancel")
        assert answer.status_code == 200, answer.text
        cancelled = answer.json()
        assert cancelled["id"] == sweep_id
        # in the one transaction: the queued cells ended, the running ones were asked to stop
        assert [c["status"] for c in cancelled["cells"]] == [
            "running",
            "running",
            "cancelled",
            "cancelled",
        ]
        flags = service.sql(
            "SELECT cancel_requested FROM jobs WHERE sweep_pk = "
            "(SELECT pk FROM sweeps WHERE id = :id) ORDER BY pk",
            id=sweep_id,
        )
        assert [bool(f) for (f,) in flags] == [True] * 4
        until(lambda: client.get(f"/v1/sweeps/{sweep_id}").json()["done"], 20, "the sweep done")
        done = client.get(f"/v1/sweeps/{sweep_id}").json()
        assert done["counts"]["cancelled"] == 4
        again = client.post(f"/v1/sweeps/{sweep_id}/cancel")
        assert again.status_code == 409 and "nothing to cancel" in again.json()["detail"]

        pks = [
            pk
            for (pk,) in service.sql(
                "SELECT pk FROM jobs WHERE sweep_pk = (SELECT pk FROM sweeps WHERE id = :id)",
                id=sweep_id,
            )
        ]
        owned = ("episode_metrics", "checkpoints", "job_attempts")

        def rows(table: str, column: str = "job_pk") -> int:
            where = f"{column} IN ({', '.join(map(str, pks))})"
            return service.sql(f"SELECT count(*) FROM {table} WHERE {where}")[0][0]

        assert len(pks) == 4 and all(rows(t) > 0 for t in owned)  # the two that ran
        deleted = client.delete(f"/v1/sweeps/{sweep_id}")
        assert deleted.status_code == 204 and deleted.content == b""
        assert service.sql("SELECT count(*) FROM sweeps WHERE id = :id", id=sweep_id) == [(0,)]
        assert rows("jobs", "pk") == 0 and all(rows(t) == 0 for t in owned)
        assert client.get(f"/v1/sweeps/{sweep_id}").status_code == 404
        assert all(client.get(f"/v1/jobs/{j}").status_code == 404 for j in jobs)
        listed = client.get("/v1/sweeps", params={"limit": 200}).json()["items"]
        assert sweep_id not in [s["id"] for s in listed]
        for method in ("DELETE", "POST"):
            path = f"/v1/sweeps/{sweep_id}" + ("/cancel" if method == "POST" else "")
            assert client.request(method, path).status_code == 404
