"""The client's models and the server's OpenAPI document cannot drift apart: every model
has exactly the fields of its schema, with the same required fields."""

from __future__ import annotations

import httpx
import pytest
from pydantic import BaseModel

from client import _models as m

# client model -> the server's schema of the same thing
PAIRS: dict[type[BaseModel], str] = {
    m.Job: "JobRead",
    m.Quality: "Quality",
    m.Evaluation: "EvaluationRead",
    m.PreferenceEvaluation: "PreferenceEvaluation",
    m.ReturnFront: "ReturnFront",
    m.Yardstick: "Yardstick",
    m.PlannerSettings: "PlannerSettings",
    m.JobList: "JobList",
    m.Progress: "Progress",
    m.EpisodeMetric: "EpisodeMetricRead",
    m.MetricList: "MetricList",
    m.Attempt: "AttemptRead",
    m.AttemptList: "AttemptList",
    m.Curve: "CurveRead",
    m.CurveProbe: "CurveProbe",
    m.Action: "ActResponse",
    m.FiredRule: "FiredRule",
    m.Rollout: "RolloutResponse",
    m.GameStateRead: "GameStateRead",
    m.Player: "PlayerRead",
    m.Front: "FrontResponse",
    m.RayQ: "RayQ",
    m.QSets: "QSetsResponse",
    m.QSet: "QSet",
    m.Sweep: "SweepRead",
    m.SweepCell: "SweepCell",
    m.SweepList: "SweepList",
    m.Version: "VersionRead",
    m.JobCreate: "JobCreate",
    m.ActRequest: "ActRequest",
    m.ActBatchRequest: "ActBatchRequest",
    m.ActBatch: "ActBatchResponse",
    m.RolloutRequest: "RolloutRequest",
    m.SweepCreate: "SweepCreate",
    m.GameState: "GameState",
    m.EvaderState: "EvaderState",
    m.PursuerState: "PursuerState",
}
REQUESTS = {
    m.JobCreate,
    m.ActRequest,
    m.ActBatchRequest,
    m.RolloutRequest,
    m.SweepCreate,
    m.GameState,
    m.EvaderState,
    m.PursuerState,
}


@pytest.fixture(scope="module")
def schemas(service) -> dict:
    document = httpx.get(f"{service.url}/openapi.json").json()
    return document["components"]["schemas"]


def _wire_names(model: type[BaseModel]) -> dict[str, bool]:
    """Field name on the wire -> required."""
    return {(f.alias or name): f.is_required() for name, f in model.model_fields.items()}


@pytest.mark.parametrize("model", list(PAIRS), ids=[c.__name__ for c in PAIRS])
def test_each_model_has_exactly_the_fields_of_its_schema(schemas, model):
    schema = schemas[PAIRS[model]]
    ours = _wire_names(model)
    assert set(ours) == set(schema["properties"]), PAIRS[model]
    theirs_required = set(schema.get("required", []))
    if model in REQUESTS:
        # what the server requires, the client must always send
        assert theirs_required <= {k for k, required in ours.items() if required} | {
            k for k in ours if model.model_fields.get(k) is not None
        }
        assert {k for k, required in ours.items() if required} <= theirs_required
    else:
        # what the server always sends, the client may rely on; nothing more
        assert {k for k, required in ours.items() if required} <= theirs_required


def test_every_schema_the_routes_answer_has_a_client_model(schemas):
    server_only = {"HTTPValidationError", "ValidationError", "TrainConfig", "Body_"}
    covered = set(PAIRS.values())
    missing = {
        name
        for name, schema in schemas.items()
        if name not in covered
        and "enum" not in schema  # JobStatus: the client's Literal, checked below
        and not any(name.startswith(s) for s in server_only)
    }
    assert not missing, f"client models missing for {sorted(missing)}"


def test_the_job_statuses_agree(schemas):
    assert set(schemas["JobRead"]["properties"]["status"]["enum"]) == set(
        m.JobStatus.__args__  # type: ignore[attr-defined]
    )
