"""GET /v1/events, the stream of job events, and the dashboard's routes, against a real
`mofql serve` with real workers (and, for the shared poll, the poll itself on a real
database)."""

from __future__ import annotations

import asyncio
import json
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from mofql.config import TrainConfig
from server import db as database
from server.auth import ANONYMOUS
from server.db import Database
from server.jobs import repository
from server.jobs.events import JobEvent, JobEvents
from server.models import Job
from server.settings import Settings
from tests.service import TINY, Service, submit, wait_for


@pytest.fixture(scope="module")
def service(tmp_path_factory) -> Iterator[Service]:
    running = Service(tmp_path_factory.mktemp("events"), workers=2)
    try:
        running.start()
        yield running
    finally:  # also when it never got ready: no process is left behind
        running.stop()


class Stream:
    """A client of GET /v1/events on a thread of its own: its events in arrival order."""

    def __init__(self, url: str, headers: dict[str, str] | None = None, query: str = "") -> None:
        self.events: list[tuple[str, dict]] = []
        self.status: int | None = None
        self.body = b""
        self.ready = threading.Event()
        self.closed = threading.Event()
        self._stop = False
        self._thread = threading.Thread(
            target=self._run, args=(f"{url}/v1/events{query}", headers or {}), daemon=True
        )
        self._thread.start()

    def _run(self, url: str, headers: dict[str, str]) -> None:
        try:
            with httpx.stream("GET", url, headers=headers, timeout=30) as answer:
                self.status = answer.status_code
                self.content_type = answer.headers.get("content-type", "")
                if answer.status_code != 200:
                    self.body = answer.read()
                    return
                event, data = "message", []
                for line in answer.iter_lines():
                    if self._stop:
                        return
                    if line == "":
                        if data:
                            self.events.append((event, json.loads("\n".join(data))))
                            if event == "ready":
                                self.ready.set()
                        event, data = "message", []
                    elif line.startswith("event:"):
                        event = line[6:].strip()
                    elif line.startswith("data:"):
                        data.append(line[5:].strip())
        except httpx.HTTPError:
            pass  # the service stopped under it
        finally:
            self.ready.set()
            self.closed.set()

    def wait(self, predicate, timeout: float = 60.0) -> list[tuple[str, dict]]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate(self.events):
                return self.events
            time.sleep(0.05)
        raise AssertionError(f"no such event in {self.events[-5:]}")

    def stop(self) -> None:
        self._stop = True

    def of(self, job_id: str) -> list[dict]:
        return [
            data["job"]
            for event, data in self.events
            if event == "job" and data["type"] == "changed" and data["job"]["id"] == job_id
        ]


def test_a_job_is_followed_from_queued_to_succeeded_and_its_deletion(service):
    stream = Stream(service.url)
    try:
        assert stream.ready.wait(30) and stream.status == 200
        assert stream.content_type.startswith("text/event-stream")
        assert stream.events[0] == ("ready", {"interval": 0.5})
        with service.client() as client:
            job = submit(client, {**TINY, "episodes": 300}, name="followed")
            # training, then the stored evaluation with its planning: a loaded machine needs
            # more than a minute
            stream.wait(
                lambda _: any(j["status"] == "succeeded" for j in stream.of(job["id"])), 240
            )
            seen = stream.of(job["id"])
            assert seen[0]["status"] in ("queued", "running")  # a worker may claim it at once
            statuses = [j["status"] for j in seen]
            assert "running" in statuses and statuses[-1] == "succeeded"
            # progress moved, in order, and each event is the job as GET /v1/jobs/{id} is
            episodes = [j["progress"]["episode"] for j in seen]
            assert episodes == sorted(episodes) and len(set(episodes)) >= 3, episodes
            final = seen[-1]
            assert final == client.get(f"/v1/jobs/{job['id']}").json()
            assert final["quality"] is not None
            assert client.delete(f"/v1/jobs/{job['id']}").status_code == 204
            stream.wait(
                lambda events: ("job", {"type": "deleted", "job_id": job["id"]}) in events, 10
            )
    finally:
        stream.stop()


def test_a_cancel_and_a_resume_are_events(service):
    stream = Stream(service.url)
    try:
        assert stream.ready.wait(30)
        with service.client() as client:
            job = submit(client, {**TINY, "episodes": 100000}, name="to cancel")
            stream.wait(lambda _: any(j["status"] == "running" for j in stream.of(job["id"])))
            client.post(f"/v1/jobs/{job['id']}/cancel").raise_for_status()
            stream.wait(lambda _: any(j["cancel_requested"] for j in stream.of(job["id"])), 10)
            stream.wait(lambda _: stream.of(job["id"])[-1]["status"] == "cancelled")
            client.post(f"/v1/jobs/{job['id']}/resume").raise_for_status()
            stream.wait(lambda _: stream.of(job["id"])[-1]["status"] in ("queued", "running"))
            client.post(f"/v1/jobs/{job['id']}/cancel").raise_for_status()
            wait_for(client, job["id"])
    finally:
        stream.stop()


def test_a_stream_of_some_jobs_gets_theirs_only(service):
    with service.client() as client:
        one = submit(client, name="one")
        stream = Stream(service.url, query=f"?job={one['id']}")
        try:
            assert stream.ready.wait(30)
            other = submit(client, name="other")
            client.post(f"/v1/jobs/{one['id']}/cancel")
            wait_for(client, other["id"])
            stream.wait(lambda _: bool(stream.of(one["id"])))
            time.sleep(1.0)  # a poll or two more: nothing of the other job comes
            ids = {data["job"]["id"] for event, data in stream.events if event == "job"}
            assert ids == {one["id"]}
        finally:
            stream.stop()


def test_the_stream_needs_a_token_when_auth_is_on_and_ends_when_it_is_revoked(service):
    token = service.command("token", "create", "--name", "events").stdout.strip().splitlines()[-1]
    try:
        refused = Stream(service.url)
        assert refused.closed.wait(30)
        assert refused.status == 401
        problem = json.loads(refused.body)
        assert problem["type"] == "urn:mofql:unauthorized" and problem["instance"] == "/v1/events"
        wrong = Stream(service.url, {"Authorization": "Bearer mofql_wrong"})
        assert wrong.closed.wait(30) and wrong.status == 401
        stream = Stream(service.url, {"Authorization": f"Bearer {token}"})
        assert stream.ready.wait(30) and stream.status == 200
        service.command("token", "revoke", "events")
        assert stream.closed.wait(15), "the stream went on after its token was revoked"
        event, data = stream.events[-1]
        assert event == "unauthorized" and data["detail"] == "the bearer token was revoked"
    finally:
        service.command("token", "auth", "off")


def test_the_stream_is_not_in_the_openapi_document_and_the_docs_describe_it(service):
    document = httpx.get(f"{service.url}/openapi.json").json()
    assert "/v1/events" not in document["paths"]
    api = (Path(__file__).resolve().parent.parent / "docs" / "api.md").read_text()
    assert "GET /v1/events" in api and "text/event-stream" in api


def test_one_poll_serves_every_subscriber(tmp_path):
    """Ten subscribers for two seconds cost the polls of one: the database is read about
    every 0.5 s whoever listens, and not at all once nobody does."""
    url = f"sqlite:///{tmp_path / 'mofql.db'}"
    database.upgrade(url)
    db = Database(Settings(database_url=url))

    async def listen() -> tuple[int, int]:
        hub = JobEvents(db, interval=0.5)
        subscribers = [hub.subscribe(ANONYMOUS) for _ in range(10)]
        await asyncio.sleep(2.05)
        polls = hub.polls
        for subscriber in subscribers:
            hub.unsubscribe(subscriber)
        await asyncio.sleep(1.0)
        idle = hub.polls - polls
        await hub.close()
        return polls, idle

    try:
        polls, idle = asyncio.run(listen())
    finally:
        db.dispose()
    # 0, 0.5, 1.0, 1.5, 2.0 s (fewer on a busy machine), not ten times as many
    assert 2 <= polls <= 6, polls
    assert idle <= 1, idle


def test_the_dashboard_and_its_assets_come_from_the_service(service):
    with service.client() as client:
        page = client.get("/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        policy = page.headers["content-security-policy"]
        assert "default-src 'self'" in policy and "connect-src 'self'" in policy
        assert re.findall(r"https?://", page.text) == []  # nothing from another host
        references = re.findall(r'(?:src|href)="([^"#]+)"', page.text)
        assert "ui/static/app.js" in references
        plotly = next(r for r in references if r.startswith("ui/vendor/plotly-"))
        for reference in references:
            if reference.startswith("data:") or reference == "docs":
                continue
            asset = client.get(f"/{reference}")
            assert asset.status_code == 200 and asset.content, reference
        script = client.get(f"/{plotly}")
        assert script.headers["content-type"].startswith("text/javascript")
        assert "immutable" in script.headers["cache-control"]
        missing = client.get("/ui/vendor/plotly-0.0.0.min.js")
        assert missing.status_code == 404
        assert missing.headers["content-type"] == "application/problem+json"
        # the page's own scripts are plain modules, each one served
        for name in ("api.js", "jobs.js", "job.js", "explorer.js", "sweeps.js", "compare.js"):
            answer = client.get(f"/ui/static/{name}")
            assert answer.status_code == 200
            assert "javascript" in answer.headers["content-type"]


def test_the_poll_finds_each_change_once_on_each_database(database_url):
    """The poll itself, on SQLite and on PostgreSQL: new, changed, resumed and deleted jobs
    are each one event, nothing is repeated, and a burst larger than one IN (...) chunk of
    the query (a sweep's cells) is seen whole."""
    database.upgrade(database_url)
    db = Database(Settings(database_url=database_url))
    config = TrainConfig(**TINY).to_dict()

    def add(name: str) -> tuple[int, str]:
        return db.transaction(
            lambda s: (lambda j: (j.pk, j.id))(repository.add_job(s, config, name))
        )

    def seen(events: list[JobEvent]) -> list[tuple[str, str, str | None]]:
        return [
            (e.data["type"], e.data["job"]["id"], e.data["job"]["status"])
            if e.data["type"] == "changed"
            else (e.data["type"], e.data["job_id"], None)
            for e in events
        ]

    hub = JobEvents(db)
    try:
        first_pk, first = add("first")
        assert hub.poll() == []  # the first poll learns the jobs
        assert hub.poll() == []
        _, second = add("second")
        events = hub.poll()
        assert seen(events) == [("changed", second, "queued")]
        assert events[0].data["job"]["name"] == "second"
        assert events[0].data["job"]["config"] == config
        assert hub.poll() == []
        db.transaction(lambda s: repository.cancel_queued(s, first_pk))
        assert seen(hub.poll()) == [("changed", first, "cancelled")]
        db.transaction(lambda s: repository.resume(s, first_pk))
        assert seen(hub.poll()) == [("changed", first, "queued")]
        db.transaction(lambda s: repository.cancel_queued(s, first_pk))
        db.transaction(lambda s: repository.delete_finished(s, Job.pk == first_pk))
        assert seen(hub.poll()) == [("deleted", first, None)]
        assert hub.poll() == []
        burst = [add(f"cell {i}") for i in range(1200)]
        events = hub.poll()
        assert [e.data["job"]["id"] for e in events] == [job_id for _, job_id in burst]
        for pk, _ in burst:  # each finishes: found among the unfinished of the last poll
            db.transaction(lambda s, pk=pk: repository.cancel_queued(s, pk))
        events = hub.poll()
        assert len(events) == 1200 and {e.data["job"]["status"] for e in events} == {"cancelled"}
        assert hub.poll() == []
    finally:
        db.dispose()
