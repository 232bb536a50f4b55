"""Sweeps: one job per grid cell, read back as a table."""

from __future__ import annotations

import time

from tests.service import TINY


def test_a_sweep_runs_one_job_per_cell_and_tabulates_them(client):
    grid = {"n_rays": [2, 3], "tau": [1.0, 5.0]}
    answer = client.post(
        "/v1/sweeps", json={"base": {**TINY, "episodes": 5}, "grid": grid, "name": "grid"}
    )
    assert answer.status_code == 201, answer.text
    sweep = answer.json()
    assert sweep["fields"] == ["n_rays", "tau"]
    assert [c["values"] for c in sweep["cells"]] == [
        {"n_rays": 2, "tau": 1.0},
        {"n_rays": 2, "tau": 5.0},
        {"n_rays": 3, "tau": 1.0},
        {"n_rays": 3, "tau": 5.0},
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
    listed = client.get("/v1/sweeps").json()["items"]
    assert sweep["id"] in [s["id"] for s in listed]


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
