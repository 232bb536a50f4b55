"""The policy queries yield to other requests (server/scheduling.py): which request the
gate lets through, and when, around an application that answers when the test says so.
The latencies this buys under load are measured in benchmarks/big_policy.py."""

from __future__ import annotations

import asyncio

import pytest

from server.scheduling import QueryGate, aside, is_query


class Held:
    """An ASGI app whose every request is answered when the test releases it: it records
    which paths are being handled, and reads the body first when asked to."""

    def __init__(self) -> None:
        self.handling: list[str] = []
        self.release: dict[str, asyncio.Event] = {}

    async def __call__(self, scope, receive, send) -> None:
        path = scope["path"]
        self.handling.append(path)
        if scope.get("read_body"):
            await receive()
        await self.release.setdefault(path, asyncio.Event()).wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        self.handling.remove(path)
        await send({"type": "http.response.body", "body": b""})

    def answer(self, path: str) -> None:
        self.release.setdefault(path, asyncio.Event()).set()


def _scope(method: str, path: str, **extra) -> dict:
    return {"type": "http", "method": method, "path": path, **extra}


async def _request(gate: QueryGate, scope: dict, body: asyncio.Event | None = None) -> None:
    async def receive() -> dict:
        if body is not None:
            await body.wait()
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: dict) -> None:
        pass

    await gate(scope, receive, send)


async def _settle() -> None:
    for _ in range(5):
        await asyncio.sleep(0)


ACT = "/v1/policies/job/act"


def test_the_queries_are_the_computed_answers_of_a_policy():
    assert is_query(_scope("POST", "/v1/policies/abc/act"))
    assert is_query(_scope("POST", "/v1/policies/abc/act-batch"))
    assert is_query(_scope("POST", "/v1/policies/abc/rollout"))
    assert not is_query(_scope("GET", "/v1/policies/abc"))  # the file
    assert not is_query(_scope("GET", "/v1/policies/abc/front"))
    assert not is_query(_scope("POST", "/v1/jobs"))
    assert not is_query(_scope("GET", "/healthz"))


def test_a_query_waits_while_another_request_is_handled_and_goes_when_it_is_answered():
    async def run() -> None:
        app = Held()
        gate = QueryGate(app, patience=60)
        listing = asyncio.create_task(_request(gate, _scope("GET", "/v1/jobs")))
        await _settle()
        query = asyncio.create_task(_request(gate, _scope("POST", ACT)))
        await _settle()
        assert app.handling == ["/v1/jobs"]  # the query is not let in
        app.answer("/v1/jobs")
        await _settle()
        assert app.handling == [ACT]  # let in as soon as the other is answered
        app.answer(ACT)
        await asyncio.wait_for(asyncio.gather(listing, query), 5)
        assert (gate.others, gate.running) == (0, 0)

    asyncio.run(run())


def test_a_query_waits_no_longer_than_the_patience():
    async def run() -> None:
        app = Held()
        gate = QueryGate(app, patience=0.05)
        figure = asyncio.create_task(_request(gate, _scope("GET", "/v1/jobs/x/curve.png")))
        await _settle()
        query = asyncio.create_task(_request(gate, _scope("POST", ACT)))
        await _settle()
        assert ACT not in app.handling
        await asyncio.sleep(0.2)
        assert ACT in app.handling  # let in after its patience, the other still handled
        app.answer(ACT)
        await asyncio.wait_for(query, 5)
        app.answer("/v1/jobs/x/curve.png")
        await asyncio.wait_for(figure, 5)

    asyncio.run(run())


def test_at_most_concurrency_queries_are_handled_at_once_oldest_first():
    async def run() -> None:
        app = Held()
        gate = QueryGate(app, concurrency=2, patience=60)
        paths = [f"/v1/policies/{i}/act" for i in range(5)]
        tasks = []
        for path in paths:
            tasks.append(asyncio.create_task(_request(gate, _scope("POST", path))))
            await _settle()
        assert app.handling == paths[:2]
        app.answer(paths[1])
        await _settle()
        assert app.handling == [paths[0], paths[2]]  # the next in order of arrival
        for path in paths:
            app.answer(path)
        await asyncio.wait_for(asyncio.gather(*tasks), 5)
        assert (gate.others, gate.running) == (0, 0)

    asyncio.run(run())


def test_a_request_waiting_for_its_clients_body_holds_no_query_back():
    async def run() -> None:
        app = Held()
        gate = QueryGate(app, patience=60)
        body = asyncio.Event()  # a slow upload: its body has not arrived
        upload = asyncio.create_task(
            _request(gate, _scope("POST", "/v1/jobs", read_body=True), body)
        )
        await _settle()
        query = asyncio.create_task(_request(gate, _scope("POST", ACT)))
        await _settle()
        assert ACT in app.handling
        body.set()  # the body arrives: the upload is being handled again
        await _settle()
        later = asyncio.create_task(_request(gate, _scope("POST", "/v1/policies/j/rollout")))
        await _settle()
        assert "/v1/policies/j/rollout" not in app.handling
        for path in ("/v1/jobs", ACT, "/v1/policies/j/rollout"):
            app.answer(path)
        await asyncio.wait_for(asyncio.gather(upload, query, later), 5)
        assert (gate.others, gate.running) == (0, 0)

    asyncio.run(run())


def test_an_answered_stream_holds_no_query_back():
    async def run() -> None:
        sent = asyncio.Event()
        forever = asyncio.Event()

        async def stream(scope, receive, send) -> None:
            if scope["path"] == ACT:
                await send({"type": "http.response.start", "status": 200, "headers": []})
                await send({"type": "http.response.body", "body": b""})
                return
            await send({"type": "http.response.start", "status": 200, "headers": []})
            sent.set()
            await forever.wait()  # the events go on

        gate = QueryGate(stream, patience=60)
        events = asyncio.create_task(_request(gate, _scope("GET", "/v1/events")))
        await sent.wait()
        await asyncio.wait_for(_request(gate, _scope("POST", ACT)), 5)  # not held back
        forever.set()
        await events

    asyncio.run(run())


@pytest.mark.parametrize("admitted", [False, True])
def test_a_query_whose_client_left_gives_its_place_back(admitted: bool):
    async def run() -> None:
        app = Held()
        gate = QueryGate(app, concurrency=1, patience=60)
        first = asyncio.create_task(_request(gate, _scope("POST", "/v1/policies/a/act")))
        await _settle()
        second = asyncio.create_task(_request(gate, _scope("POST", "/v1/policies/b/act")))
        await _settle()
        assert app.handling == ["/v1/policies/a/act"]
        if admitted:  # the place is given to it the moment it is cancelled
            app.answer("/v1/policies/a/act")
            while gate._waiting:
                await asyncio.sleep(0)
        second.cancel()
        await asyncio.gather(second, return_exceptions=True)
        app.answer("/v1/policies/a/act")
        await asyncio.wait_for(first, 5)
        assert "/v1/policies/b/act" not in app.handling
        third = asyncio.create_task(_request(gate, _scope("POST", "/v1/policies/c/act")))
        await _settle()
        assert app.handling == ["/v1/policies/c/act"]  # the place is free
        app.answer("/v1/policies/c/act")
        await asyncio.wait_for(third, 5)
        assert (gate.others, gate.running) == (0, 0)

    asyncio.run(run())


def test_a_query_waiting_for_its_policy_to_be_read_holds_no_query_back():
    async def run() -> None:
        loaded = asyncio.Event()
        answered: list[str] = []

        async def app(scope, receive, send) -> None:
            if scope["path"] == "/v1/policies/cold/act":
                async with aside(scope):  # as the policy dependency reads a cold policy
                    await loaded.wait()
            answered.append(scope["path"])
            await send({"type": "http.response.start", "status": 200, "headers": []})
            await send({"type": "http.response.body", "body": b""})

        gate = QueryGate(app, concurrency=1, patience=60)
        cold = asyncio.create_task(_request(gate, _scope("POST", "/v1/policies/cold/act")))
        await _settle()
        warm = _request(gate, _scope("POST", "/v1/policies/warm/act"))
        await asyncio.wait_for(warm, 5)  # answered while the other's policy is read
        assert answered == ["/v1/policies/warm/act"]
        loaded.set()
        await asyncio.wait_for(cold, 5)
        assert answered == ["/v1/policies/warm/act", "/v1/policies/cold/act"]
        assert (gate.others, gate.running) == (0, 0)

    asyncio.run(run())
