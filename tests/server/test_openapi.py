"""Schemathesis against the real service, driven by the OpenAPI document it serves.

Every operation of GET /openapi.json is called on a `mofql serve` process with generated
input: schemathesis's coverage cases (boundary and wrong values of every parameter, missing
fields, unexpected methods), then Hypothesis-generated valid and invalid requests. Every
answer must be no 5xx, have a documented status and media type, match the documented
schema, refuse invalid input with a 4xx, and, when it is an error, be an RFC 9457 problem
document. The policy routes run against a real succeeded job.

This service has small limits, so a generated job the server accepts is small, and every
accepted job is cancelled at once: the workers stay free for the one real job.

(The operations run through `operation.as_strategy()` rather than
`schemathesis.pytest.from_fixture`, whose test wrapper needs pytest's `Node._nodeid`,
gone in pytest 9.2.)"""

from __future__ import annotations

import base64
from collections.abc import Iterator

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)

from server.app import create_app
from tests.service import Service, submit, wait_for

PROBLEM = "application/problem+json"
LIMITS = {
    "MOFQL_MAX_EPISODES": "5",
    "MOFQL_MAX_RAYS": "4",
    "MOFQL_MAX_SWEEP_CELLS": "4",
    "MOFQL_MAX_ROLLOUT_STEPS": "50",
}
SMALL = {"episodes": 5, "n_rays": 3, "eval_starts": 2, "max_steps": 150}
FUZZ = settings(
    max_examples=25,  # per operation, once valid and once invalid
    deadline=None,
    derandomize=True,  # the same requests on every run
    database=None,
    suppress_health_check=list(HealthCheck),
)
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    negative_data_rejection,
]
JOB_ID_MAX_LENGTH = 64  # server.deps.JobID

# Only the test ids come from the application; what runs is the document the service serves.
OPERATIONS = sorted(
    f"{method.upper()} {path}"
    for path, methods in create_app().openapi()["paths"].items()
    for method in methods
)

# Valid requests that once answered 500 or a body off its schema; each is refused now.
HUGE = 1.7976931348623157e308  # finite, but distances between such points overflow
FAR = {"evader": {"x": HUGE, "y": 0.0, "heading": 0.0}, "pursuer": {"x": 0.0, "y": HUGE}}
FAR_QUERY = {"evader_x": HUGE, "evader_y": 0.0, "evader_heading": 0.0, "pursuer_x": 0.0}
TOO_LARGE_CURSOR = base64.urlsafe_b64encode(b"9" * 30).decode().rstrip("=")  # > SQLite INTEGER
KNOWN = [
    ("POST /v1/policies/{job_id}/act", {"body": {"state": FAR, "theta": 0.5, "phi": 0.5}}),
    ("POST /v1/policies/{job_id}/rollout", {"body": {"state": FAR, "theta": 0.0, "phi": 0.0}}),
    ("GET /v1/policies/{job_id}/front", {"query": {**FAR_QUERY, "pursuer_y": HUGE}}),
    # the figures once drew it and answered 500 (and the connection was dropped)
    ("GET /v1/policies/{job_id}/trajectories.png", {"query": {**FAR_QUERY, "pursuer_y": HUGE}}),
    ("GET /v1/policies/{job_id}/front.png", {"query": {**FAR_QUERY, "pursuer_y": HUGE}}),
    ("GET /v1/jobs", {"query": {"cursor": TOO_LARGE_CURSOR}}),
    ("GET /v1/sweeps", {"query": {"cursor": TOO_LARGE_CURSOR}}),
    ("GET /v1/jobs/{job_id}/metrics", {"query": {"cursor": TOO_LARGE_CURSOR}}),
]


@pytest.fixture(scope="module")
def limited(tmp_path_factory) -> Iterator[Service]:
    running = Service(tmp_path_factory.mktemp("openapi"), **LIMITS)
    running.start()
    yield running
    running.stop()


@pytest.fixture(scope="module")
def http(limited: Service) -> Iterator[httpx.Client]:
    with limited.client() as c:
        yield c


@pytest.fixture(scope="module")
def policy_job(http: httpx.Client) -> dict:
    job = wait_for(http, submit(http, SMALL, name="openapi")["id"])
    assert job["status"] == "succeeded", job
    return job


@pytest.fixture(scope="module")
def api_schema(limited: Service):
    config = schemathesis.Config.from_dict({"base-url": limited.url})
    return schemathesis.openapi.from_url(f"{limited.url}/openapi.json", config=config)


def _operation(api_schema, label: str):
    operation = api_schema.find_operation_by_label(label)
    assert operation is not None, f"{label} is not in the served document"
    return operation


def _assert_problem(response) -> None:
    """An error is `application/problem+json` with the RFC 9457 members and its status."""
    if response.status_code < 400:
        return
    media_type = (response.headers.get("content-type") or [""])[0].split(";")[0].strip()
    assert media_type == PROBLEM, f"{response.status_code} answered as {media_type!r}"
    body = response.json()
    for member in ("type", "title", "detail", "instance"):
        assert isinstance(body.get(member), str), f"no {member!r}: {body}"
    assert body.get("status") == response.status_code, body


def _call(case, policy_job: dict, http: httpx.Client):
    """Send `case` and check its answer; cancel whatever job it created."""
    job_id = (case.path_parameters or {}).get("job_id")
    valid_id = job_id is not None and len(job_id) <= JOB_ID_MAX_LENGTH
    if case.path.startswith("/v1/policies/") and valid_id:
        case.path_parameters["job_id"] = policy_job["id"]  # a valid id: the real policy
    elif case.path.startswith("/v1/jobs/") and valid_id and case.method.upper() != "DELETE":
        case.path_parameters["job_id"] = policy_job["id"]  # and its metrics, not a 404
    response = case.call_and_validate(checks=CHECKS)
    _assert_problem(response)
    if response.status_code == 201 and case.method.upper() == "POST":
        created = response.json()
        if case.path == "/v1/jobs":
            http.post(f"/v1/jobs/{created['id']}/cancel")
        elif case.path == "/v1/sweeps":
            for cell in created["cells"]:
                http.post(f"/v1/jobs/{cell['job_id']}/cancel")
    return response


@pytest.mark.parametrize("label", OPERATIONS)
def test_operation_answers_as_documented(label, api_schema, policy_job, http):
    operation = _operation(api_schema, label)
    for case in api_schema.iter_coverage_cases(
        operation,
        generation_modes=list(GenerationMode),
        generation_config=api_schema.config.generation_for(operation=operation),
    ):
        _call(case, policy_job, http)

    has_input = bool(operation.body) or any(True for _ in operation.iter_parameters())
    for mode in list(GenerationMode) if has_input else [GenerationMode.POSITIVE]:

        @FUZZ
        @given(case=operation.as_strategy(generation_mode=mode))
        def fuzz(case) -> None:
            _call(case, policy_job, http)

        fuzz()


@pytest.mark.parametrize("label, request_parts", KNOWN, ids=[label for label, _ in KNOWN])
def test_inputs_that_once_broke_the_server_are_refused(
    label, request_parts, api_schema, policy_job, http
):
    case = _operation(api_schema, label).Case(path_parameters={"job_id": "x"}, **request_parts)
    assert _call(case, policy_job, http).status_code == 422
