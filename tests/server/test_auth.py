"""Bearer tokens: off until a token exists, then required on every /v1 route."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.service import TINY, Service


@pytest.fixture(scope="module")
def secured(tmp_path_factory) -> Iterator[Service]:
    service = Service(tmp_path_factory.mktemp("auth"), workers=1)
    service.start()
    yield service
    service.stop()


def test_a_token_once_created_is_required_on_v1_only(secured):
    with secured.client() as anonymous:
        assert anonymous.get("/v1/jobs").status_code == 200  # no token exists yet
        created = secured.command("token", "create", "--name", "ci")
        token = created.stdout.strip()
        assert token.startswith("mofql_") and "shown once" in created.stderr
        stored = secured.sql("SELECT token_hash FROM api_tokens")
        assert len(stored) == 1 and token not in stored[0][0]  # only its hash is kept

        for path in ("/v1/jobs", "/v1/version", "/v1/sweeps"):
            refused = anonymous.get(path)
            assert refused.status_code == 401, path
            assert refused.headers["www-authenticate"].startswith("Bearer")
            assert refused.headers["content-type"] == "application/problem+json"
        wrong = anonymous.get("/v1/jobs", headers={"Authorization": "Bearer mofql_wrong"})
        assert wrong.status_code == 401 and "not valid" in wrong.json()["detail"]
        basic = anonymous.get("/v1/jobs", headers={"Authorization": "Basic abc"})
        assert basic.status_code == 401
        assert anonymous.get("/healthz").status_code == 200
        assert anonymous.get("/readyz").status_code == 200

    with secured.client(headers={"Authorization": f"Bearer {token}"}) as client:
        job = client.post("/v1/jobs", json={"config": {**TINY, "episodes": 2}})
        assert job.status_code == 201
        assert client.get(f"/v1/jobs/{job.json()['id']}").status_code == 200
        assert client.get("/v1/version").json()["api"] == "v1"
    listed = secured.command("token", "list").stdout
    assert "\tci\t" in listed and token not in listed


def test_token_required_refuses_even_before_any_token(tmp_path):
    service = Service(tmp_path, workers=1, MOFQL_TOKEN_REQUIRED="true")
    service.start()
    try:
        with service.client() as client:
            assert client.get("/v1/jobs").status_code == 401
            assert client.get("/healthz").status_code == 200
    finally:
        service.stop()
