"""Retries through a flaky proxy in front of the real service: the first tries fail, the
client retries with backoff, and a retried submission still creates one job."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import httpx
import pytest

from client import Client, NotFound, ServerError, Timeout
from tests.service import TINY

SLOW_SECONDS = 1.5


class FlakyProxy:
    """Forwards to the service; the first `failures` requests matching `method path`
    fail in the way `mode` says: `refuse` (503 without forwarding), `lose` (forwarded,
    the answer replaced by a 503), `drop` (forwarded, the connection closed unanswered) or
    `slow` (forwarded, answered `SLOW_SECONDS` later)."""

    def __init__(self, target: str, method: str, path: str, failures: int, mode: str) -> None:
        self.target, self.method, self.path = target, method, path
        self.failures, self.mode = failures, mode
        self.seen = 0
        self.lock = threading.Lock()
        proxy = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args) -> None:
                pass

            def _handle(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length", 0) or 0))
                matches = self.command == proxy.method and self.path.startswith(proxy.path)
                with proxy.lock:
                    if matches:
                        proxy.seen += 1
                    failing = matches and proxy.seen <= proxy.failures
                if failing and proxy.mode == "refuse":
                    self._answer(
                        503,
                        b'{"status": 503, "title": "Service Unavailable"}',
                        {"Retry-After": "0"},
                    )
                    return
                headers = {k: v for k, v in self.headers.items() if k.lower() != "host"}
                answer = httpx.request(
                    self.command, proxy.target + self.path, content=body, headers=headers
                )
                if failing and proxy.mode == "slow":
                    time.sleep(SLOW_SECONDS)
                    failing = False
                if failing and proxy.mode == "drop":
                    self.close_connection = True
                    self.connection.close()
                    return
                if failing:
                    self._answer(503, b"upstream lost", {})
                    return
                self._answer(
                    answer.status_code,
                    answer.content,
                    {"content-type": answer.headers.get("content-type", "")},
                )

            def _answer(self, status: int, body: bytes, headers: dict[str, str]) -> None:
                self.send_response(status)
                for k, v in headers.items():
                    self.send_header(k, v)
                self.send_header("content-length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            do_GET = do_POST = do_DELETE = _handle  # noqa: N815 (http.server's names)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def proxy(service) -> Iterator:
    made: list[FlakyProxy] = []

    def make(method: str, path: str, failures: int, mode: str) -> FlakyProxy:
        made.append(FlakyProxy(service.url, method, path, failures, mode))
        return made[-1]

    yield make
    for p in made:
        p.close()


def _named(service, name: str) -> list[dict]:
    with service.client() as c:
        return [
            j for j in c.get("/v1/jobs", params={"limit": 200}).json()["items"] if j["name"] == name
        ]


@pytest.mark.parametrize("mode", ["refuse", "lose", "drop"])
def test_a_retried_submission_creates_exactly_one_job(service, proxy, mode):
    flaky = proxy("POST", "/v1/jobs", failures=2, mode=mode)
    name = f"retried-{mode}"
    with Client(flaky.url, max_retries=3, backoff_base=0.01) as mofql:
        job = mofql.jobs.submit({**TINY, "episodes": 1}, name=name)
    assert flaky.seen == 3  # two failures, then the answer
    assert [j["id"] for j in _named(service, name)] == [job.id]


def test_reads_are_retried_until_the_retries_run_out(service, proxy, trained):
    flaky = proxy("GET", "/v1/jobs/", failures=2, mode="refuse")
    with Client(flaky.url, max_retries=2, backoff_base=0.01) as mofql:
        assert mofql.jobs.get(trained.id).id == trained.id
    assert flaky.seen == 3
    stubborn = proxy("GET", "/v1/jobs/", failures=10, mode="refuse")
    with (
        Client(stubborn.url, max_retries=2, backoff_base=0.01) as mofql,
        pytest.raises(ServerError),
    ):
        mofql.jobs.get(trained.id)
    assert stubborn.seen == 3


def test_a_call_that_is_not_idempotent_is_not_retried(service, proxy):
    flaky = proxy("POST", "/v1/sweeps", failures=1, mode="lose")
    with (
        Client(flaky.url, max_retries=3, backoff_base=0.01) as mofql,
        pytest.raises(ServerError, match="503"),
    ):
        mofql.sweeps.create({**TINY, "episodes": 1}, {"seed": [1]})
    assert flaky.seen == 1


def test_a_sweep_delete_waits_past_the_client_timeout_and_no_delete_is_retried(service, proxy):
    with Client(service.url) as direct:
        sweep = direct.sweeps.create({**TINY, "episodes": 1}, {"seed": [1]})
        direct.sweeps.wait(sweep.id, timeout=60, progress=False, poll=0.1)
        job = direct.jobs.wait(direct.jobs.submit({**TINY, "episodes": 1}).id, progress=False)
    slow_sweep = proxy("DELETE", "/v1/sweeps/", failures=1, mode="slow")
    with Client(slow_sweep.url, timeout=0.5, max_retries=3, backoff_base=0.01) as mofql:
        mofql.sweeps.delete(sweep.id)  # answered after 1.5 s: a sweep takes what it takes
        with pytest.raises(NotFound):
            mofql.sweeps.get(sweep.id)
    assert slow_sweep.seen == 1
    slow_job = proxy("DELETE", "/v1/jobs/", failures=1, mode="slow")
    with (
        Client(slow_job.url, timeout=0.5, max_retries=3, backoff_base=0.01) as mofql,
        pytest.raises(Timeout),
    ):
        mofql.jobs.delete(job.id)
    assert slow_job.seen == 1  # not sent again: the service did delete it
    with Client(service.url) as direct, pytest.raises(NotFound):
        direct.jobs.get(job.id)
