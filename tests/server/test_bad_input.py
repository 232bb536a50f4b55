"""Bad input: a 4xx problem document naming what was wrong, and nothing created."""

from __future__ import annotations

import dataclasses
import json
import math
import socket

import pytest

from mofql.config import TrainConfig
from tests.service import TINY, submit, wait_for

PROBLEM = "application/problem+json"
FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}


def _wrong_values(name: str) -> list:
    """Values of the wrong type, or out of range, for one config field."""
    meta = FIELDS[name].metadata
    kind = meta["kind"]
    if kind in ("float", "int"):
        values: list = ["1", True, None, [1]]
        if kind == "int":
            values.append(1.5)
        if meta["low"] is not None:
            values.append(meta["low"] - 1)
        if meta["high"] is not None:
            values.append(meta["high"] + 1)
        return values
    if kind == "choice":
        return ["no-such-choice", 3, None]
    if kind in ("vec3", "vec3_or_none"):  # and a coordinate past the bound
        return [[1, 2], [1, 2, "x"], "abc", 5, [0, meta["high"] * 10, 0]]
    if kind == "rays":
        return [[], [[0.1]], [[0.1, 3.0]], "rays"]
    if kind == "scenarios":
        return [["moon"], "standard", [3], None, ["lead", "lead"]]
    raise AssertionError(kind)


CASES = [(name, value) for name in FIELDS for value in _wrong_values(name)]


def _count_jobs(client) -> int:
    return len(client.get("/v1/jobs", params={"limit": 200}).json()["items"])


@pytest.mark.parametrize("name, value", CASES, ids=[f"{n}={v!r}" for n, v in CASES])
def test_every_config_field_refuses_wrong_types_and_ranges(client, name, value):
    answer = client.post("/v1/jobs", json={"config": {name: value}})
    assert answer.status_code == 422, answer.text
    assert answer.headers["content-type"] == PROBLEM
    problem = answer.json()
    assert problem["status"] == 422 and problem["title"]
    assert any(e["field"].startswith(f"config.{name}") for e in problem["errors"]), problem


def test_every_number_of_the_config_schema_is_bounded(client):
    """The schema tells a client each number's finite range, vectors' coordinates too (a
    finite 1e308 once passed in 40 fields and broke a job later)."""
    properties = client.get("/openapi.json").json()["components"]["schemas"]["TrainConfig"]
    for name, spec in properties["properties"].items():
        options = spec.get("anyOf", [spec])
        numbers = [o for o in options if o.get("type") == "number"]
        numbers += [item for o in options for item in o.get("prefixItems", [])]
        for number in numbers:
            assert {"maximum", "exclusiveMaximum"} & set(number), name
            assert {"minimum", "exclusiveMinimum"} & set(number), name
    answer = client.post("/v1/jobs", json={"config": {"reference": [0, 0, -1e308]}})
    assert answer.status_code == 422
    assert answer.json()["errors"][0]["field"] == "config.reference.2"


def test_the_config_schema_bounds_are_what_this_server_takes(client):
    """The document says the server's own limits where they are tighter than the core's,
    and an integer's bound exactly (a float would turn a seed's 2^63 - 1 into 2^63)."""
    properties = client.get("/openapi.json").json()["components"]["schemas"]["TrainConfig"]
    properties = properties["properties"]
    assert FIELDS["episodes"].metadata["high"] == 10_000_000
    assert properties["episodes"]["maximum"] == 1_000_000  # MOFQL_MAX_EPISODES
    assert properties["n_rays"]["maximum"] == 200  # MOFQL_MAX_RAYS
    assert properties["seed"]["maximum"] == 2**63 - 1 and properties["episodes"]["minimum"] == 1
    assert isinstance(properties["seed"]["maximum"], int)
    over = client.post("/v1/jobs", json={"config": {"episodes": 1_000_001}})
    assert over.status_code == 422 and over.json()["errors"][0]["field"] == "config.episodes"


def test_nan_and_infinity_are_refused(client):
    answer = client.post(
        "/v1/jobs",
        content='{"config": {"tau": NaN, "gamma": Infinity, "bonus_target": [0, -Infinity, 0]}}',
        headers={"content-type": "application/json"},
    )
    assert answer.status_code == 422
    fields = {e["field"] for e in answer.json()["errors"]}
    assert {"config.tau", "config.gamma", "config.bonus_target.1"} <= fields


def test_several_bad_fields_are_all_named_and_nothing_is_created(client):
    before = _count_jobs(client)
    answer = client.post(
        "/v1/jobs", json={"config": {"episodes": 0, "gamma": 1.0, "oops": 1}, "colour": "red"}
    )
    assert answer.status_code == 422
    fields = {e["field"] for e in answer.json()["errors"]}
    assert fields == {"config.episodes", "config.gamma", "config.oops", "colour"}
    assert _count_jobs(client) == before


def test_a_mistyped_config_field_is_answered_with_the_field_it_is_close_to(client):
    job = client.post("/v1/jobs", json={"config": {"n_ray": 3, "episodez": 5, "colour": 1}})
    assert job.status_code == 422
    messages = {e["field"]: e["message"] for e in job.json()["errors"]}
    assert messages["config.n_ray"].endswith("did you mean n_rays?")
    assert messages["config.episodez"].endswith("did you mean episodes?")
    assert "did you mean" not in messages["config.colour"]  # nothing is close to it
    sweep = client.post("/v1/sweeps", json={"base": {"gama": 0.9}, "grid": {"sed": [1, 2]}})
    assert sweep.status_code == 422
    assert sweep.json()["errors"][0]["message"].endswith("did you mean gamma?")
    grid = client.post("/v1/sweeps", json={"base": {}, "grid": {"sed": [1, 2]}})
    assert grid.json()["errors"][0]["message"].endswith("did you mean seed?")


def test_cross_field_rules_and_server_limits_are_422(client):
    answer = client.post("/v1/jobs", json={"config": {"n_rays": 2, "rays": [[0.1, 0.2]]}})
    assert answer.status_code == 422
    assert "n_rays (2) must equal" in answer.json()["errors"][0]["message"]
    vertices = client.post("/v1/jobs", json={"config": {"n_rays": 2, "ray_layout": "vertices"}})
    assert vertices.status_code == 422
    assert "'vertices' needs n_rays >= 3" in vertices.json()["errors"][0]["message"]
    big = client.post("/v1/jobs", json={"config": {"episodes": 10_000_000}})
    assert big.status_code == 422
    assert big.json()["errors"][0]["field"] == "config.episodes"
    assert "on this server" in big.json()["errors"][0]["message"]


def test_malformed_json_and_wrong_bodies(client):
    answer = client.post(
        "/v1/jobs", content="{not json", headers={"content-type": "application/json"}
    )
    assert answer.status_code == 400
    assert "not valid JSON" in answer.json()["detail"]
    for body in ("[]", '"config"', "3"):
        wrong = client.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
        assert wrong.status_code == 422, body


def test_a_body_over_the_limit_is_413(client):
    answer = client.post("/v1/jobs", json={"config": TINY, "name": "x" * 2_000_000})
    assert answer.status_code == 413
    assert answer.headers["content-type"] == PROBLEM


def _chunks(body: bytes, size: int = 64_000):
    """`body` as a generator: httpx sends it chunked, without a Content-Length."""
    for start in range(0, len(body), size):
        yield body[start : start + size]


BODY_ROUTES = ["/v1/jobs", "/v1/sweeps", "/v1/policies/{id}/act", "/v1/policies/{id}/rollout"]


@pytest.mark.parametrize("route", BODY_ROUTES)
def test_a_chunked_body_over_the_limit_is_413(client, finished_job, route):
    before = _count_jobs(client)
    body = json.dumps({"config": TINY, "name": "x" * 2_000_000}).encode()
    answer = client.post(
        route.format(id=finished_job["id"]),
        content=_chunks(body),
        headers={"content-type": "application/json"},
    )
    assert answer.status_code == 413, answer.text
    assert "content-length" not in answer.request.headers  # it was sent chunked
    assert answer.headers["content-type"] == PROBLEM
    assert answer.json()["type"] == "urn:mofql:too-large"
    assert "larger than 1000000 bytes" in answer.json()["detail"]
    assert _count_jobs(client) == before


def test_a_chunked_body_under_the_limit_is_read_whole(client, finished_job):
    url = f"/v1/policies/{finished_job['id']}/act"
    body = {"state": STATE, "theta": 0.3, "phi": 1.2}
    padded = json.dumps(body).encode() + b" " * 500_000  # whitespace: the same JSON
    chunked = client.post(
        url, content=_chunks(padded, 1000), headers={"content-type": "application/json"}
    )
    assert chunked.status_code == 200, chunked.text
    assert chunked.json() == client.post(url, json=body).json()


NOT_JSON = [
    ("[" * 1000 + "]" * 1000, "its arrays or objects are nested too deeply"),
    ('{"config": {"episodes": ' + "9" * 5000 + "}}", "an integer has more than 4300 digits"),
    (b'{"config": {}, "name": "caf\xe9"}', "it is not UTF-8 (byte 27: invalid continuation byte)"),
    ("{not json", "Expecting property name enclosed in double quotes"),
]


@pytest.mark.parametrize("body, why", NOT_JSON, ids=["deep", "huge integer", "latin-1", "syntax"])
def test_a_body_that_is_not_json_is_400_saying_why(client, body, why):
    answer = client.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
    assert answer.status_code == 400
    assert answer.headers["content-type"] == PROBLEM
    problem = answer.json()
    assert problem["type"] == "urn:mofql:json"
    assert problem["detail"] == f"the body is not valid JSON: {why}"


def test_list_parameters_are_checked(client, finished_job):
    assert client.get("/v1/jobs", params={"limit": 0}).status_code == 422
    # every list refuses a page over its most, naming it (none cuts it silently)
    for path, most in (
        ("/v1/jobs", 200),
        ("/v1/sweeps", 200),
        (f"/v1/jobs/{finished_job['id']}/metrics", 10_000),
    ):
        assert client.get(path, params={"limit": most}).status_code == 200, path
        over = client.get(path, params={"limit": most + 1})
        assert over.status_code == 422, path
        (error,) = over.json()["errors"]
        assert (error["field"], error["message"]) == ("limit", f"at most {most}"), path
        cursor = client.get(path, params={"cursor": "%%%"})
        assert cursor.status_code == 422 and cursor.json()["errors"][0]["field"] == "cursor"
    status = client.get("/v1/jobs", params={"status": "sleeping"})
    assert status.status_code == 422 and status.json()["errors"][0]["field"] == "status"


STATE = {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 3.0, "y": 1.0}}
ACT_CASES = [
    ({"state": STATE, "theta": -0.1, "phi": 0}, "theta"),
    ({"state": STATE, "theta": 0, "phi": math.pi}, "phi"),
    ({"state": STATE, "theta": "0", "phi": 0}, "theta"),
    ({"state": STATE, "phi": 0}, "theta"),
    ({"state": STATE, "theta": 0, "phi": 0, "extra": 1}, "extra"),
    ({"theta": 0, "phi": 0}, "body"),
    # the shared job's policy has the default inputs: 5 values
    ({"state": STATE, "observation": [1, 1, 1, 0, 0], "theta": 0, "phi": 0}, "body"),
    ({"observation": [1, 1, 1, 0], "theta": 0, "phi": 0}, "observation"),
    ({"observation": [1, 1, 1, 0, 0, 0], "theta": 0, "phi": 0}, "observation"),
    ({"observation": [], "theta": 0, "phi": 0}, "observation"),
    ({"observation": [1, 1, "a", 0, 0], "theta": 0, "phi": 0}, "observation.2"),
    ({"observation": [1, -1, 1, 0, 0], "theta": 0, "phi": 0}, "observation.1"),
    (
        {"state": {"evader": {"x": 1, "y": 5}, "pursuer": {"x": 3, "y": 1}}, "theta": 0, "phi": 0},
        "state.evader.heading",
    ),
    ({"state": {**STATE, "pursuer": {"x": "a", "y": 1}}, "theta": 0, "phi": 0}, "state.pursuer.x"),
]


@pytest.mark.parametrize("body, field", ACT_CASES, ids=[f for _, f in ACT_CASES])
def test_bad_act_bodies_name_the_field(client, finished_job, body, field):
    answer = client.post(f"/v1/policies/{finished_job['id']}/act", json=body)
    assert answer.status_code == 422, answer.text
    assert field in {e["field"] for e in answer.json()["errors"]}


def test_an_observation_of_another_length_names_the_policys_inputs(client, finished_job):
    body = {"observation": [1.0, 1.0, 1.0, 0.0], "theta": 0.0, "phi": 0.0}
    answer = client.post(f"/v1/policies/{finished_job['id']}/act", json=body)
    assert answer.status_code == 422 and answer.headers["content-type"] == PROBLEM
    (error,) = answer.json()["errors"]
    assert error["field"] == "observation"
    message = "(bearings) are 5 values [d_ET, d_EP, d_EO, beta_T, beta_P], got 4"
    assert message in error["message"]


def test_bad_rollout_bodies(client, finished_job):
    url = f"/v1/policies/{finished_job['id']}/rollout"
    too_long = client.post(url, json={"state": STATE, "theta": 0, "phi": 0, "max_steps": 10**9})
    assert too_long.status_code == 422 and too_long.json()["errors"][0]["field"] == "max_steps"
    zero = client.post(url, json={"state": STATE, "theta": 0, "phi": 0, "max_steps": 0})
    assert zero.status_code == 422


def test_unknown_routes_and_methods_are_problems(client):
    missing = client.get("/v1/nothing-here")
    assert missing.status_code == 404 and missing.headers["content-type"] == PROBLEM
    assert missing.json()["type"] == "urn:mofql:not-found"
    assert missing.json()["detail"] == "no route GET /v1/nothing-here"
    wrong = client.delete("/v1/jobs")
    assert wrong.status_code == 405 and wrong.headers["content-type"] == PROBLEM
    assert wrong.json()["type"] == "urn:mofql:method-not-allowed"
    assert wrong.headers["allow"] == "GET, POST"  # GET and POST /v1/jobs are two routes
    assert client.put("/v1/policies/job_x/act").headers["allow"] == "POST"


class Connection:
    """One keep-alive HTTP/1.1 connection, spoken by hand: each request on the same socket."""

    def __init__(self, port: int) -> None:
        self.socket = socket.create_connection(("127.0.0.1", port), timeout=30)
        self.reader = self.socket.makefile("rb")

    def exchange(self, head: str, body: bytes = b"") -> tuple[int, dict[str, str], bytes]:
        self.socket.sendall(f"{head}\r\nhost: 127.0.0.1\r\n\r\n".encode() + body)
        status_line = self.reader.readline()
        assert status_line, "the server closed the connection without an answer"
        headers = {}
        while (line := self.reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.decode("latin-1").partition(":")
            headers[name.strip().lower()] = value.strip()
        return (
            int(status_line.split()[1]),
            headers,
            self.reader.read(int(headers["content-length"])),
        )

    def close(self) -> None:
        self.reader.close()
        self.socket.close()


def _chunked(body: bytes) -> bytes:
    return b"".join(b"%x\r\n%s\r\n" % (len(chunk), chunk) for chunk in _chunks(body)) + b"0\r\n\r\n"


def _job_with_a_damaged_policy(service, client) -> dict:
    """A succeeded job whose stored policy file was damaged since: loading it fails."""
    job = wait_for(client, submit(client, name="damaged-policy")["id"])
    service.sql(
        "UPDATE policies SET data = X'00' WHERE job_pk = (SELECT pk FROM jobs WHERE id = :id)",
        id=job["id"],
    )
    return job


def test_every_error_is_answered_and_the_connection_stays_open(service, client):
    """A 500 (a policy damaged in the database), a 413, a 400, 404 and 405, one after the
    other on one connection: each is a problem document, and the next request still works."""
    job = _job_with_a_damaged_policy(service, client)
    act = json.dumps({"observation": [1, 1, 1, 0, 0], "theta": 0, "phi": 0}).encode()
    big = json.dumps({"config": TINY, "name": "x" * 2_000_000}).encode()
    json_head = "content-type: application/json\r\n"
    requests = [
        (
            f"POST /v1/policies/{job['id']}/act HTTP/1.1\r\n{json_head}content-length: {len(act)}",
            act,
        ),
        (f"POST /v1/jobs HTTP/1.1\r\n{json_head}transfer-encoding: chunked", _chunked(big)),
        (f"POST /v1/jobs HTTP/1.1\r\n{json_head}content-length: 3", b"\xff{}"),
        ("GET /v1/nothing-here HTTP/1.1", b""),
        ("DELETE /v1/jobs HTTP/1.1", b""),
    ]
    connection = Connection(service.port)
    try:
        statuses = []
        for head, body in requests:
            status, headers, answer = connection.exchange(head, body)
            assert headers["content-type"] == PROBLEM, (status, answer)
            problem = json.loads(answer)
            assert problem["type"].startswith("urn:mofql:") and problem["status"] == status
            statuses.append(status)
        assert statuses == [500, 413, 400, 404, 405]
        status, _, answer = connection.exchange("GET /healthz HTTP/1.1")
        assert (status, json.loads(answer)) == (200, {"status": "ok"})
    finally:
        connection.close()


def test_a_500_says_to_see_the_log_and_nothing_else(service, client):
    job = _job_with_a_damaged_policy(service, client)
    answer = client.get(f"/v1/policies/{job['id']}/front")
    assert answer.status_code == 500 and answer.headers["content-type"] == PROBLEM
    assert answer.json() == {
        "type": "urn:mofql:internal",
        "title": "Internal Server Error",
        "status": 500,
        "detail": "the server failed to answer; see its log",
        "instance": f"/v1/policies/{job['id']}/front",
    }
