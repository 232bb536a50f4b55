"""/v1/policies/{job_id}: the learned policy of a succeeded job."""

from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import AfterValidator

from mofql.preference import ANGLE_RULE
from server.deps import DatabaseDep, JobID, PolicyDep, SettingsDep, TokenDep
from server.figures import PNG, render
from server.jobs.schemas import ANGLE_BOUNDS, preference_angle
from server.policies import service
from server.policies.schemas import (
    ActBatchRequest,
    ActBatchResponse,
    ActRequest,
    ActResponse,
    EvaderState,
    FrontResponse,
    GameState,
    PursuerState,
    QSetsResponse,
    RolloutRequest,
    RolloutResponse,
)
from server.problems import field_error, invalid

router = APIRouter(prefix="/policies", tags=["policies"])


@router.post("/{job_id}/act", response_model=ActResponse, summary="Steering for a state")
async def act(job_id: JobID, body: ActRequest, policy: PolicyDep) -> Response:
    # the body is the ActResponse's JSON already (response_model documents it)
    content = service.act(policy, body)
    return Response(content, media_type="application/json")


@router.post(
    "/{job_id}/act-batch",
    response_model=ActBatchResponse,
    summary="Steering for many states",
)
async def act_batch(
    job_id: JobID, body: ActBatchRequest, policy: PolicyDep, settings: SettingsDep
) -> Response:
    """Each state's steering, as `act` answers it, in one compiled pass (for controllers:
    at most `MOFQL_MAX_BATCH_STATES` states a request)."""
    content = await run_in_threadpool(service.act_batch, policy, body, settings.max_batch_states)
    return Response(content, media_type="application/json")


@router.post("/{job_id}/rollout", response_model=RolloutResponse, summary="A greedy episode")
async def rollout(
    job_id: JobID, body: RolloutRequest, policy: PolicyDep, settings: SettingsDep
) -> RolloutResponse:
    return await run_in_threadpool(service.rollout, policy, body, settings.max_rollout_steps)


Coordinate = Annotated[float | None, Query(allow_inf_nan=False)]


def state_query(
    evader_x: Coordinate = None,
    evader_y: Coordinate = None,
    evader_heading: Coordinate = None,
    pursuer_x: Coordinate = None,
    pursuer_y: Coordinate = None,
    pursuer_heading: Coordinate = None,
) -> GameState | None:
    """A game state from the query (all of evader_x, evader_y, evader_heading, pursuer_x,
    pursuer_y; pursuer_heading optional), or None when none is given."""
    required = {
        "evader_x": evader_x,
        "evader_y": evader_y,
        "evader_heading": evader_heading,
        "pursuer_x": pursuer_x,
        "pursuer_y": pursuer_y,
    }
    given = {k for k, v in required.items() if v is not None}
    if not given and pursuer_heading is None:
        return None
    missing = sorted(set(required) - given)
    if missing:
        raise invalid(
            [
                field_error(["query", m], "needed with the other state coordinates", "missing")
                for m in missing
            ]
        )
    return GameState(
        evader=EvaderState(x=evader_x, y=evader_y, heading=evader_heading),
        pursuer=PursuerState(x=pursuer_x, y=pursuer_y, heading=pursuer_heading),
    )


StateQuery = Annotated[GameState | None, Depends(state_query)]


@router.get("/{job_id}/front", response_model=FrontResponse, summary="Global Q per ray")
async def front(
    job_id: JobID, policy: PolicyDep, db: DatabaseDep, token: TokenDep, state: StateQuery
) -> FrontResponse:
    """At the given state, or else at the policy's default start state (the first of its
    fixed evaluation starts)."""
    return await run_in_threadpool(service.front, db, policy, job_id, token, state)


@router.get(
    "/{job_id}/trajectories.png",
    summary="Rollouts for the paper's preference grid",
    response_class=Response,
    responses=PNG,
)
async def trajectories_png(
    job_id: JobID, request: Request, policy: PolicyDep, state: StateQuery
) -> Response:
    """Greedy rollouts from the state (default: the policy's default start) for theta in
    {pi/2, pi/4, 3pi/16, pi/8, pi/16, 0} (rows) and phi in {pi/2, 3pi/8, pi/4, pi/8, 0}
    (columns): the paper's grid and the axis preferences (theta = pi/2: phi = 0 evade
    only, phi = pi/2 target only; theta = 0 obstacle only)."""
    start = service.start_of(policy, state)
    return await render(request, "trajectories_figure", start, policy_of=job_id)


PreferenceAngle = Annotated[
    float,
    Query(allow_inf_nan=False, description=ANGLE_RULE, json_schema_extra=ANGLE_BOUNDS),
    AfterValidator(preference_angle),
]


@router.get(
    "/{job_id}/front.png",
    summary="The learned trade-offs at a state",
    response_class=Response,
    responses=PNG,
)
async def front_png(
    job_id: JobID,
    request: Request,
    policy: PolicyDep,
    state: StateQuery,
    theta: PreferenceAngle = math.pi / 4,
    phi: PreferenceAngle = math.pi / 4,
) -> Response:
    """The fired rules' front points at the state (default: the default start) as three
    2-D projections of the objectives, coloured by steering, each ray's global Q, and the
    points the preference (theta, phi) picks."""
    start = service.start_of(policy, state)
    return await render(request, "front_figure", start, theta, phi, policy_of=job_id)


@router.get("/{job_id}/q-sets", response_model=QSetsResponse, summary="A rule's Q-sets")
def q_sets(
    job_id: JobID,
    policy: PolicyDep,
    db: DatabaseDep,
    token: TokenDep,
    rule: Annotated[int, Query(description="rule index")],
    action: Annotated[int | None, Query(description="only this action")] = None,
) -> QSetsResponse:
    return service.q_sets(db, policy, job_id, token, rule, action)


@router.get(
    "/{job_id}/download",
    summary="The policy file",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download(job_id: JobID, db: DatabaseDep, token: TokenDep) -> Response:
    return Response(
        service.policy_file(db, job_id, token).data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="policy-{job_id}.npz"'},
    )
