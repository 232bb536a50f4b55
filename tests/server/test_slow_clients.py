"""Slow clients and connection floods against a real `mofql serve`: a request's headers and
body have deadlines, connections past MOFQL_MAX_CONNECTIONS are answered 503, a flood past
the open-file limit neither starves the service nor floods its log, and the event streams
are limited per token and in all; identical log records are held back."""

from __future__ import annotations

import json
import logging
import socket
import time
from collections.abc import Iterator

import httpx
import pytest

from server.connections import QuietRepeats
from tests.service import Service

PARTIAL_HEADERS = b"GET /v1/jobs HTTP/1.1\r\nHost: mofql\r\nAccept: application/json\r\n"


def _slow_sockets(service: Service, count: int, timeout: float = 5.0) -> list[socket.socket]:
    """`count` connections that each sent part of a request's headers; those the service
    did not accept within `timeout` are left out."""
    sockets = []
    for _ in range(count):
        try:
            connection = socket.create_connection(("127.0.0.1", service.port), timeout=timeout)
            connection.sendall(PARTIAL_HEADERS)
        except OSError:
            continue
        sockets.append(connection)
    return sockets


def _read_until_closed(connection: socket.socket, deadline: float) -> bytes | None:
    """What the service sent before it closed the connection; None if still open at
    `deadline` (a reset counts as closed)."""
    received = b""
    while True:
        connection.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = connection.recv(65536)
        except TimeoutError:
            return None
        except ConnectionResetError:
            return received
        if not data:
            return received
        received += data


def _problem(answer: bytes) -> tuple[str, dict]:
    head, _, body = answer.partition(b"\r\n\r\n")
    assert b"content-type: application/problem+json" in head.lower(), head
    return head.decode().split("\r\n")[0], json.loads(body)


@pytest.fixture(scope="module")
def slow(tmp_path_factory) -> Iterator[Service]:
    service = Service(
        tmp_path_factory.mktemp("slow"),
        workers=1,
        MOFQL_HEADER_TIMEOUT_SECONDS="3",
        MOFQL_BODY_TIMEOUT_SECONDS="3",
        MOFQL_MAX_EVENT_STREAMS="3",
        MOFQL_MAX_EVENT_STREAMS_PER_TOKEN="2",
    )
    service.start()
    yield service
    service.stop()


def test_300_slow_clients_are_closed_and_the_service_keeps_answering(slow):
    log_before = slow.log.stat().st_size
    sockets = _slow_sockets(slow, 300)
    try:
        assert len(sockets) == 300
        opened = time.monotonic()
        # all 300 hold part of a request's headers: the service still answers at once (5 s
        # is a generous bound; docs/api.md has the figures)
        health = httpx.get(f"{slow.url}/healthz", timeout=5)
        assert health.status_code == 200
        with httpx.Client(base_url=slow.url, timeout=5) as http:
            assert http.get("/v1/jobs").status_code == 200
        # each is closed by the header deadline (3 s) with a 408 problem document
        answers = [_read_until_closed(s, opened + 15) for s in sockets]
    finally:
        for s in sockets:
            s.close()
    assert all(answer is not None for answer in answers), "a slow client was left open"
    status, problem = _problem(answers[0])
    assert status == "HTTP/1.1 408 Request Timeout"
    assert problem["type"] == "urn:mofql:timeout"
    assert "MOFQL_HEADER_TIMEOUT_SECONDS" in problem["detail"]
    assert all(answer == answers[0] for answer in answers)
    # the log has the two answered requests' lines, nothing per slow client
    assert slow.log.stat().st_size - log_before < 2000, slow.said()


def test_a_body_slower_than_its_deadline_is_answered_408(slow):
    connection = socket.create_connection(("127.0.0.1", slow.port))
    try:
        connection.sendall(
            b"POST /v1/jobs HTTP/1.1\r\nHost: mofql\r\nContent-Type: application/json\r\n"
            b"Content-Length: 100\r\n\r\n" + b'{"config": '
        )
        answer = _read_until_closed(connection, time.monotonic() + 15)
    finally:
        connection.close()
    assert answer is not None
    status, problem = _problem(answer)
    assert status == "HTTP/1.1 408 Request Timeout"
    assert "MOFQL_BODY_TIMEOUT_SECONDS" in problem["detail"]
    assert problem["instance"] == "/v1/jobs"
    # nothing was stored, and the service answers
    with httpx.Client(base_url=slow.url, timeout=5) as http:
        assert http.get("/v1/jobs").json()["items"] == []


def test_connections_past_the_cap_are_answered_503_until_one_closes(tmp_path):
    service = Service(
        tmp_path, workers=1, MOFQL_MAX_CONNECTIONS="20", MOFQL_HEADER_TIMEOUT_SECONDS="60"
    )
    service.start()
    try:
        idle = [socket.create_connection(("127.0.0.1", service.port)) for _ in range(20)]
        time.sleep(0.5)  # the service has seen them all
        refused = httpx.get(f"{service.url}/healthz", timeout=5)
        assert refused.status_code == 503
        assert refused.headers["content-type"] == "application/problem+json"
        assert refused.headers["retry-after"] == "1"
        problem = refused.json()
        assert problem["type"] == "urn:mofql:busy"
        assert "20 connections" in problem["detail"]
        assert "MOFQL_MAX_CONNECTIONS" in problem["detail"]
        idle.pop().close()
        deadline = time.monotonic() + 5
        while httpx.get(f"{service.url}/healthz", timeout=5).status_code != 200:
            assert time.monotonic() < deadline, "a closed connection did not free its place"
            time.sleep(0.1)
        for s in idle:
            s.close()
    finally:
        service.stop()


def test_a_flood_past_the_open_file_limit_neither_starves_the_service_nor_floods_its_log(
    tmp_path,
):
    """The issue's probe: 320 slow sockets against 300 open files made /healthz time out
    and asyncio log 'Too many open files' a thousand times a second."""
    service = Service(
        tmp_path / "flood",
        workers=1,
        open_files=300,
        MOFQL_HEADER_TIMEOUT_SECONDS="3",
    )
    (tmp_path / "flood").mkdir()
    service.start()
    try:
        log_before = service.log.stat().st_size
        sockets = _slow_sockets(service, 600, timeout=2)
        try:
            time.sleep(1.5)  # those past the cap hear their 503 after 1 s
            # beyond the connections still held to their deadline, it answers
            deadline = time.monotonic() + 15
            while True:
                try:
                    if httpx.get(f"{service.url}/healthz", timeout=5).status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                assert time.monotonic() < deadline, service.said()
                time.sleep(0.2)
            with httpx.Client(base_url=service.url, timeout=5) as http:
                assert http.get("/v1/jobs").status_code == 200
        finally:
            for s in sockets:
                s.close()
        time.sleep(1)
        log = service.log.read_bytes()[log_before:]
        assert b"Too many open files" not in log, service.said()
        assert len(log) < 20_000, service.said()
    finally:
        service.stop()
    # a cap that cannot fit in the open-file limit is refused at start, in one line
    refused = Service(tmp_path / "refused", workers=1, open_files=300, MOFQL_MAX_CONNECTIONS="1000")
    (tmp_path / "refused").mkdir()
    with pytest.raises(RuntimeError, match="invalid setting MOFQL_MAX_CONNECTIONS: 1000 "):
        refused.start()
    refused.stop()


class _Stream:
    """An open GET /v1/events, read up to its `ready` event."""

    def __init__(self, service: Service, token: str) -> None:
        self.client = httpx.Client(base_url=service.url, timeout=10)
        request = self.client.build_request(
            "GET", "/v1/events", headers={"Authorization": f"Bearer {token}"}
        )
        self.answer = self.client.send(request, stream=True)
        # kept: a line iterator dropped midway closes the connection
        self.lines = self.answer.iter_lines()
        if self.answer.status_code == 200:
            for line in self.lines:
                if line == "event: ready":
                    break

    def close(self) -> None:
        self.answer.close()
        self.client.close()


def test_event_streams_are_limited_per_token_and_in_all(slow):
    a, b = (slow.command("token", "create", "--name", n).stdout.strip() for n in ("ea", "eb"))
    streams = [_Stream(slow, a), _Stream(slow, a)]
    try:
        assert [s.answer.status_code for s in streams] == [200, 200]
        third = _Stream(slow, a)
        streams.append(third)
        assert third.answer.status_code == 429
        third.answer.read()
        problem = third.answer.json()
        assert problem["type"] == "urn:mofql:quota"
        assert "token 'ea' has 2 event streams open, at most 2" in problem["detail"]
        assert "MOFQL_MAX_EVENT_STREAMS_PER_TOKEN" in problem["detail"]

        streams.append(_Stream(slow, b))  # another token's: the third in all
        assert streams[-1].answer.status_code == 200
        fourth = _Stream(slow, b)
        streams.append(fourth)
        assert fourth.answer.status_code == 503
        fourth.answer.read()
        problem = fourth.answer.json()
        assert problem["type"] == "urn:mofql:busy"
        assert "3 event streams are open" in problem["detail"]
        assert "MOFQL_MAX_EVENT_STREAMS)" in problem["detail"]

        # a closed stream frees its place
        streams.pop(0).close()
        deadline = time.monotonic() + 10
        while True:
            again = _Stream(slow, a)
            streams.append(again)
            if again.answer.status_code == 200:
                break
            assert time.monotonic() < deadline, "a closed stream kept its place"
            time.sleep(0.2)
    finally:
        for s in streams:
            s.close()
        slow.command("token", "auth", "off")


def test_identical_log_records_are_held_back_and_counted(caplog):
    """What keeps any loop from flooding the log (the issue's: asyncio's 'Too many open
    files' traceback, 172,000 times in 15 s)."""
    quiet = QuietRepeats(interval=0.5)
    logger = logging.getLogger("tests.storm")
    logger.addFilter(quiet)
    try:
        with caplog.at_level(logging.ERROR, logger="tests.storm"):
            for _ in range(10_000):
                logger.error("socket.accept() out of system resource")
            logger.error("another message")
            time.sleep(0.6)
            logger.error("socket.accept() out of system resource")
    finally:
        logger.removeFilter(quiet)
    assert [r.getMessage() for r in caplog.records] == [
        "socket.accept() out of system resource",
        "another message",
        "socket.accept() out of system resource (and 9999 more like it before, not logged)",
    ]
