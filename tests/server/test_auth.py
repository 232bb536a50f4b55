"""Bearer tokens: off until a token exists, then required on every /v1 route until an
operator turns auth off; revocation, expiry and the read-only scope."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict
from datetime import UTC, datetime, timedelta
from typing import Annotated

import httpx
import pytest
from fastapi import Depends

from server.app import create_app
from server.auth import TokenIdentity, create_token, current_token, set_auth
from server.db import Database, upgrade
from server.settings import Settings
from tests.service import TINY, Service, submit, wait_for

STATE = {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 3.0, "y": 1.0}}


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


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def create(service: Service, *args: str) -> str:
    return service.command("token", "create", *args).stdout.strip()


def poll(request: Callable[[], httpx.Response], status: int, timeout: float) -> httpx.Response:
    """Repeat `request` until it answers `status` or `timeout` seconds have passed."""
    deadline = time.monotonic() + timeout
    while (answer := request()).status_code != status and time.monotonic() < deadline:
        time.sleep(0.05)
    return answer


def listed(service: Service) -> dict[str, list[str]]:
    """`mofql token list` as {name: its row's fields}."""
    rows = [line.split("\t") for line in service.command("token", "list").stdout.splitlines()]
    return {row[1]: row for row in rows[1:]}


def test_a_revoked_token_is_refused_within_the_cache_time_and_listed_as_revoked(tmp_path):
    service = Service(tmp_path, workers=1, MOFQL_TOKEN_CACHE_SECONDS="2")  # the default
    service.start()
    try:
        kept, dropped = create(service, "--name", "kept"), create(service, "--name", "dropped")
        with service.client() as client:

            def jobs(token: str) -> httpx.Response:
                return client.get("/v1/jobs", headers=bearer(token))

            assert poll(lambda: jobs(dropped), 200, timeout=5).status_code == 200
            assert "revoked token" in service.command("token", "revoke", "dropped").stdout
            revoked = time.monotonic()
            refused = poll(lambda: jobs(dropped), 401, timeout=5)
            assert refused.status_code == 401
            assert time.monotonic() - revoked < 2 + 1  # the cache's 2 s, and slack for a slow CI
            assert refused.json()["detail"] == "the bearer token was revoked"
            assert jobs(kept).status_code == 200

            tokens = listed(service)
            assert tokens["dropped"][-1].startswith("revoked ")
            assert tokens["kept"][-1] == "valid"
            unknown = service.command("token", "revoke", "nobody", check=False)
            assert unknown.returncode == 2
            assert unknown.stderr.strip().splitlines() == [
                "mofql: error: no token with the id or name 'nobody' (see `mofql token list`)"
            ]

            service.command("token", "revoke", tokens["kept"][0])  # by its id
            assert poll(lambda: jobs(kept), 401, timeout=5).status_code == 401
            # every token revoked: auth stays on, nobody gets in
            assert poll(lambda: client.get("/v1/jobs"), 401, timeout=5).status_code == 401
    finally:
        service.stop()


def test_deleting_every_token_leaves_auth_on_until_an_operator_turns_it_off(tmp_path):
    service = Service(tmp_path, workers=1)
    service.start()
    try:
        token = create(service, "--name", "only")
        with service.client() as anonymous:
            assert anonymous.get("/v1/jobs", headers=bearer(token)).status_code == 200
            service.sql("DELETE FROM api_tokens")
            for path in ("/v1/jobs", "/v1/version", "/v1/sweeps"):
                assert anonymous.get(path).status_code == 401, path
            assert anonymous.get("/v1/jobs", headers=bearer(token)).status_code == 401
            assert "auth is on" in service.command("token", "auth").stdout

            assert "auth is off" in service.command("token", "auth", "off").stdout
            assert anonymous.get("/v1/jobs").status_code == 200
            assert "auth is on" in service.command("token", "auth", "on").stdout
            refused = anonymous.get("/v1/jobs")  # no token exists, and nobody gets in
            assert refused.status_code == 401
            assert refused.json()["detail"] == "this route needs a bearer token"
    finally:
        service.stop()


def test_a_token_expires_after_its_time_saying_so(secured):
    created = secured.command("token", "create", "--name", "month", "--expires-in", "30d")
    expires = datetime.strptime(listed(secured)["month"][4], "%Y-%m-%d %H:%M:%S")
    in_30_days = datetime.now(UTC).replace(tzinfo=None) + timedelta(days=30)
    assert abs(expires - in_30_days) < timedelta(minutes=5)
    assert f"expires {expires:%Y-%m-%d %H:%M:%S} UTC" in created.stderr

    brief = create(secured, "--name", "brief", "--expires-in", "5s")
    with secured.client(headers=bearer(brief)) as client:
        assert client.get("/v1/jobs").status_code == 200
        refused = poll(lambda: client.get("/v1/jobs"), 401, timeout=10)
    assert refused.status_code == 401
    assert refused.json()["detail"].startswith("the bearer token expired at ")
    assert listed(secured)["brief"][-1] == "expired"


def test_a_read_only_token_reads_and_queries_policies_but_does_not_write(secured):
    writer = create(secured, "--name", "writer")
    reader = create(secured, "--name", "reader", "--read-only")
    with secured.client(headers=bearer(writer)) as full:
        job = wait_for(full, submit(full)["id"])
        assert job["status"] == "succeeded"
        assert full.delete("/v1/jobs/job_nope").status_code == 404  # a write it may make
    assert listed(secured)["reader"][3] == "read-only"

    policy = f"/v1/policies/{job['id']}"
    query = {"state": STATE, "theta": 0.5, "phi": 1.0}
    with secured.client(headers=bearer(reader)) as client:
        jobs_before = client.get("/v1/jobs").json()["items"]  # every token's: it reads all
        assert job in jobs_before
        for path in ("/v1/jobs", f"/v1/jobs/{job['id']}", f"/v1/jobs/{job['id']}/metrics"):
            assert client.get(path).status_code == 200, path
        assert client.get("/v1/version").status_code == 200
        assert client.get(f"{policy}/front").status_code == 200
        assert client.post(f"{policy}/act", json=query).status_code == 200
        assert client.post(f"{policy}/rollout", json=query).status_code == 200

        writes = [
            client.post("/v1/jobs", json={"config": TINY}),
            client.post("/v1/sweeps", json={"base": TINY, "grid": {"seed": [1, 2]}}),
            client.post(f"/v1/jobs/{job['id']}/cancel"),
            client.delete(f"/v1/jobs/{job['id']}"),
        ]
        for answer in writes:
            assert answer.status_code == 403, answer.request.url
            assert answer.headers["content-type"] == "application/problem+json"
            problem = answer.json()
            assert problem["type"] == "urn:mofql:forbidden"
            assert "'reader' has the read-only scope" in problem["detail"]
        assert client.get("/v1/jobs").json()["items"] == jobs_before  # nothing was written


def test_a_route_sees_the_token_that_authenticated_the_request(tmp_path):
    """`current_token` in a route of the app (in this process, over ASGI, on a real database)."""
    database_url = f"sqlite:///{tmp_path / 'mofql.db'}"
    upgrade(database_url)
    settings = Settings(database_url=database_url, token_cache_seconds=0)
    app = create_app(settings)

    @app.get("/v1/whoami")
    def whoami(token: Annotated[TokenIdentity, Depends(current_token)]) -> dict:
        return asdict(token)

    async def who(headers: dict[str, str] | None = None) -> dict:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://mofql") as client:
            return (await client.get("/v1/whoami", headers=headers)).json()

    async def scenario() -> None:
        nobody = {"pk": None, "name": None, "read_only": False, "admin": False}
        async with app.router.lifespan_context(app):
            assert await who() == nobody  # auth is off
            token, row = create_token(db, "alice", read_only=True)
            alice = {"pk": row.pk, "name": "alice", "read_only": True, "admin": False}
            assert await who(bearer(token)) == alice
            set_auth(db, False)
            assert await who(bearer(token)) == nobody

    db = Database(settings)
    try:
        asyncio.run(scenario())
    finally:
        db.dispose()
