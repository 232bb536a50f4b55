"""Ownership between tokens: a job, a sweep and an idempotency key belong to the token that
made them; another full-scope token gets the 404 of a job that does not exist, on every
route, in its lists and in its event stream; an admin token sees and manages all, a
read-only token reads all; without tokens everything is everyone's, as before."""

from __future__ import annotations

import json
from collections.abc import Iterator

import httpx
import pytest

from tests.service import TINY, Service, submit, wait_for

STATE = {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 3.0, "y": 1.0}}
QUERY = {"state": STATE, "theta": 0.5, "phi": 1.0}
# a job that runs for minutes: cancelled by the test that submits it
LONG = {**TINY, "episodes": 100_000}
NO_JOB = "job_" + "0" * 32

# (method, path, body) of every /v1 route that names a job
JOB_ROUTES = [
    ("GET", "/v1/jobs/{id}", None),
    ("GET", "/v1/jobs/{id}/metrics", None),
    ("GET", "/v1/jobs/{id}/metrics.csv", None),
    ("GET", "/v1/jobs/{id}/attempts", None),
    ("GET", "/v1/jobs/{id}/evaluation", None),
    ("GET", "/v1/jobs/{id}/curve.png", None),
    ("GET", "/v1/jobs/{id}/checkpoint/policy", None),
    ("POST", "/v1/jobs/{id}/cancel", None),
    ("POST", "/v1/jobs/{id}/resume", None),
    ("DELETE", "/v1/jobs/{id}", None),
    ("POST", "/v1/policies/{id}/act", QUERY),
    ("POST", "/v1/policies/{id}/act-batch", {"states": [[1.0, 5.0, 0.0, 3.0, 1.0]]}),
    ("POST", "/v1/policies/{id}/rollout", QUERY),
    ("GET", "/v1/policies/{id}/front", None),
    ("GET", "/v1/policies/{id}/q-sets?rule=0", None),
    ("GET", "/v1/policies/{id}/download", None),
    ("GET", "/v1/policies/{id}/trajectories.png", None),
    ("GET", "/v1/policies/{id}/front.png", None),
]
SWEEP_ROUTES = [
    ("GET", "/v1/sweeps/{id}", None),
    ("GET", "/v1/sweeps/{id}/figure.png", None),
    ("POST", "/v1/sweeps/{id}/cancel", None),
    ("DELETE", "/v1/sweeps/{id}", None),
]


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def request(client: httpx.Client, route: tuple, identifier: str) -> httpx.Response:
    method, path, body = route
    return client.request(method, path.format(id=identifier), json=body)


def assert_as_if_missing(client: httpx.Client, routes: list[tuple], identifier: str, absent: str):
    """Each route answers for `identifier` exactly what it answers for an id that names
    nothing (`absent`): a 404 problem document, the same but for the id."""
    for route in routes:
        answer = request(client, route, identifier)
        missing = request(client, route, absent)
        assert missing.status_code == 404, route
        assert answer.status_code == 404, (route, answer.text)
        assert answer.headers["content-type"] == "application/problem+json", route
        assert answer.text.replace(identifier, "ID") == missing.text.replace(absent, "ID"), route


@pytest.fixture(scope="module")
def shared(tmp_path_factory) -> Iterator[tuple[Service, dict[str, str]]]:
    """A service with the tokens alice and bob (full scope), root (admin) and auditor
    (read-only)."""
    service = Service(tmp_path_factory.mktemp("ownership"), workers=1)
    service.start()
    try:
        tokens = {
            name: service.command("token", "create", "--name", name, *scope).stdout.strip()
            for name, scope in [
                ("alice", ()),
                ("bob", ()),
                ("root", ("--admin",)),
                ("auditor", ("--read-only",)),
            ]
        }
        yield service, tokens
    finally:
        service.stop()


@pytest.fixture(scope="module")
def clients(shared) -> Iterator[dict[str, httpx.Client]]:
    service, tokens = shared
    made = {name: service.client(headers=bearer(token)) for name, token in tokens.items()}
    yield made
    for client in made.values():
        client.close()


def test_another_tokens_job_is_a_404_on_every_route_and_stays_as_it_was(clients):
    alice, bob = clients["alice"], clients["bob"]
    done = wait_for(alice, submit(alice, name="alice's")["id"])
    assert done["status"] == "succeeded"
    running = submit(alice, LONG, name="alice's long")
    try:
        # a cold policy (never queried) and a job that has none, which would be a 409
        assert_as_if_missing(bob, JOB_ROUTES, done["id"], NO_JOB)
        assert_as_if_missing(bob, JOB_ROUTES, running["id"], NO_JOB)
        assert alice.post(f"/v1/policies/{done['id']}/act", json=QUERY).status_code == 200
        # a warm policy, answered from memory
        assert_as_if_missing(bob, JOB_ROUTES[10:], done["id"], NO_JOB)

        again = alice.get(f"/v1/jobs/{done['id']}").json()
        assert again["status"] == "succeeded" and again["updated_at"] == done["updated_at"]
        assert alice.get(f"/v1/jobs/{running['id']}").json()["cancel_requested"] is False
        assert alice.get(f"/v1/policies/{done['id']}/download").status_code == 200
    finally:
        assert alice.post(f"/v1/jobs/{running['id']}/cancel").status_code == 200


def test_lists_show_a_token_its_own_and_an_admin_or_reader_everything(clients):
    alice, bob = clients["alice"], clients["bob"]
    alices = submit(alice, {**TINY, "episodes": 2}, name="listed alice")["id"]
    bobs = submit(bob, {**TINY, "episodes": 2}, name="listed bob")["id"]
    sweep = alice.post("/v1/sweeps", json={"base": {**TINY, "episodes": 2}, "grid": {"seed": [1]}})
    assert sweep.status_code == 201
    sweep_id = sweep.json()["id"]

    def listed(client: httpx.Client, what: str) -> set[str]:
        return {item["id"] for item in client.get(f"/v1/{what}").json()["items"]}

    assert alices in listed(alice, "jobs") and bobs not in listed(alice, "jobs")
    assert bobs in listed(bob, "jobs") and alices not in listed(bob, "jobs")
    assert sweep_id in listed(alice, "sweeps") and sweep_id not in listed(bob, "sweeps")
    assert not listed(bob, "jobs") & listed(alice, "jobs")  # the sweep's cell is alice's too
    for everything in (clients["root"], clients["auditor"]):
        assert {alices, bobs} <= listed(everything, "jobs")
        assert sweep_id in listed(everything, "sweeps")
        assert everything.get(f"/v1/jobs/{alices}").status_code == 200
        assert everything.get(f"/v1/sweeps/{sweep_id}").status_code == 200

    assert_as_if_missing(bob, SWEEP_ROUTES, sweep_id, "sweep_" + "0" * 32)
    assert alice.get(f"/v1/sweeps/{sweep_id}").status_code == 200  # not cancelled, not deleted


def events_until(stream: Iterator[str], last: dict) -> list[dict]:
    """The job events of an open stream up to the first that holds every item of `last`
    (`{"type": "deleted", "job_id": ...}`; of a job: `{"id": ..., "status": ...}`)."""
    events, kind = [], None
    for line in stream:
        if line.startswith("event: "):
            kind = line.removeprefix("event: ")
        elif line.startswith("data: ") and kind == "job":
            event = json.loads(line.removeprefix("data: "))
            events.append(event)
            if last.items() <= event.get("job", event).items():
                return events
    raise AssertionError(f"the stream ended before an event with {last}")


def ready(stream: Iterator[str]) -> None:
    for line in stream:
        if line == "event: ready":
            return
    raise AssertionError("the stream ended before it was ready")


def test_an_event_stream_carries_only_the_jobs_its_token_may_see(clients):
    alice, bob, root = clients["alice"], clients["bob"], clients["root"]
    with (
        bob.stream("GET", "/v1/events") as bobs_stream,
        root.stream("GET", "/v1/events") as roots_stream,
    ):
        bob_lines, root_lines = bobs_stream.iter_lines(), roots_stream.iter_lines()
        ready(bob_lines)
        ready(root_lines)
        alices = submit(alice, {**TINY, "episodes": 2}, name="streamed alice")["id"]
        assert wait_for(alice, alices)["status"] == "succeeded"
        # and alice's job deleted: its deletion is hers too
        assert alice.delete(f"/v1/jobs/{alices}").status_code == 204
        seen_by_root = events_until(root_lines, {"type": "deleted", "job_id": alices})
        bobs = submit(bob, {**TINY, "episodes": 2}, name="streamed bob")["id"]
        assert wait_for(bob, bobs)["status"] == "succeeded"

        bob_done = {"id": bobs, "status": "succeeded"}
        seen_by_bob = events_until(bob_lines, bob_done)
        seen_by_root += events_until(root_lines, bob_done)

    def ids(events: list[dict]) -> set[str]:
        return {e["job"]["id"] if e["type"] == "changed" else e["job_id"] for e in events}

    assert alices not in ids(seen_by_bob) and bobs in ids(seen_by_bob)
    assert {alices, bobs} <= ids(seen_by_root)
    assert {"type": "deleted", "job_id": alices} in seen_by_root


def test_an_idempotency_key_is_the_tokens_own(clients):
    alice, bob = clients["alice"], clients["bob"]
    body = {"config": {**TINY, "episodes": 2}, "name": "keyed"}
    key = {"Idempotency-Key": "shared-key"}
    first = alice.post("/v1/jobs", json=body, headers=key)
    assert first.status_code == 201 and "idempotent-replayed" not in first.headers
    # the same key and body from another token: a job of its own, not alice's
    other = bob.post("/v1/jobs", json=body, headers=key)
    assert other.status_code == 201 and "idempotent-replayed" not in other.headers
    assert other.json()["id"] != first.json()["id"]
    assert bob.get(f"/v1/jobs/{other.json()['id']}").status_code == 200
    # each replays its own
    for client, answer in ((alice, first), (bob, other)):
        replayed = client.post("/v1/jobs", json=body, headers=key)
        assert replayed.headers["idempotent-replayed"] == "true"
        assert replayed.json()["id"] == answer.json()["id"]
    # another body under bob's key is refused as ever, whatever alice used it for
    changed = bob.post("/v1/jobs", json={**body, "name": "other"}, headers=key)
    assert changed.status_code == 422
    assert changed.json()["type"] == "urn:mofql:idempotency-key-reused"


def test_an_admin_token_sees_and_manages_every_tokens_jobs(shared, clients):
    service, _ = shared
    alice, bob, root = clients["alice"], clients["bob"], clients["root"]
    listed = {
        row.split("\t")[1]: row.split("\t")[3]
        for row in service.command("token", "list").stdout.splitlines()[1:]
    }
    assert listed["root"] == "admin" and listed["alice"] == "full"
    both = service.command("token", "create", "--admin", "--read-only", check=False)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr

    alices, bobs = submit(alice, LONG)["id"], submit(bob, LONG)["id"]
    for job_id in (alices, bobs):
        assert root.get(f"/v1/jobs/{job_id}").status_code == 200
        cancelled = root.post(f"/v1/jobs/{job_id}/cancel")
        assert cancelled.status_code == 200, cancelled.text
        assert cancelled.json()["cancel_requested"] is True
    for client, job_id in ((alice, alices), (bob, bobs)):
        assert wait_for(client, job_id)["status"] == "cancelled"
    assert root.delete(f"/v1/jobs/{bobs}").status_code == 204
    assert bob.get(f"/v1/jobs/{bobs}").status_code == 404

    sweep = bob.post("/v1/sweeps", json={"base": LONG, "grid": {"seed": [1, 2]}}).json()
    assert root.post(f"/v1/sweeps/{sweep['id']}/cancel").status_code == 200
    assert alice.get(f"/v1/sweeps/{sweep['id']}").status_code == 404


def test_jobs_made_while_auth_was_off_are_the_admins_once_tokens_exist(tmp_path):
    service = Service(tmp_path, workers=1)
    service.start()
    try:
        with service.client() as anonymous:
            # auth off: everything is everyone's, a key shared by every request, as before
            body = {"config": {**TINY, "episodes": 2}}
            key = {"Idempotency-Key": "k"}
            made = anonymous.post("/v1/jobs", json=body, headers=key).json()
            replayed = anonymous.post("/v1/jobs", json=body, headers=key)
            assert replayed.headers["idempotent-replayed"] == "true"
            assert replayed.json()["id"] == made["id"]
            assert wait_for(anonymous, made["id"])["status"] == "succeeded"
            assert made["id"] in {j["id"] for j in anonymous.get("/v1/jobs").json()["items"]}

        tokens = {
            name: service.command("token", "create", "--name", name, *scope).stdout.strip()
            for name, scope in [
                ("alice", ()),
                ("root", ("--admin",)),
                ("auditor", ("--read-only",)),
            ]
        }
        with service.client(headers=bearer(tokens["alice"])) as alice:
            assert_as_if_missing(alice, JOB_ROUTES[:1] + JOB_ROUTES[10:11], made["id"], NO_JOB)
            assert alice.get("/v1/jobs").json()["items"] == []
            # alice's "k" is hers: a job of her own, not the tokenless one
            own = alice.post("/v1/jobs", json=body, headers=key)
            assert own.status_code == 201 and own.json()["id"] != made["id"]
        for name in ("root", "auditor"):
            with service.client(headers=bearer(tokens[name])) as client:
                assert client.get(f"/v1/jobs/{made['id']}").status_code == 200
                ids = {j["id"] for j in client.get("/v1/jobs").json()["items"]}
                assert {made["id"], own.json()["id"]} <= ids
    finally:
        service.stop()
