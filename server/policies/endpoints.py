"""/v1/policies/{job_id}: the learned policy of a succeeded job."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from server.deps import DatabaseDep, JobID, SettingsDep
from server.policies import service
from server.policies.schemas import (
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


async def _policy(request: Request, job_id: str):
    cache: service.PolicyCache = request.app.state.policies
    policy = cache.warm(job_id)  # warm: no thread hop, no database
    return policy if policy is not None else await run_in_threadpool(cache.get, job_id)


@router.post("/{job_id}/act", response_model=ActResponse, summary="Steering for a state")
async def act(job_id: JobID, body: ActRequest, request: Request) -> Response:
    # the body is the ActResponse's JSON already (response_model documents it)
    content = service.act(await _policy(request, job_id), body)
    return Response(content, media_type="application/json")


@router.post("/{job_id}/rollout", response_model=RolloutResponse, summary="A greedy episode")
async def rollout(
    job_id: JobID, body: RolloutRequest, request: Request, settings: SettingsDep
) -> RolloutResponse:
    policy = await _policy(request, job_id)
    return await run_in_threadpool(service.rollout, policy, body, settings.max_rollout_steps)


Coordinate = Annotated[float | None, Query(allow_inf_nan=False)]


@router.get("/{job_id}/front", response_model=FrontResponse, summary="Global Q per ray")
async def front(
    job_id: JobID,
    request: Request,
    db: DatabaseDep,
    evader_x: Coordinate = None,
    evader_y: Coordinate = None,
    evader_heading: Coordinate = None,
    pursuer_x: Coordinate = None,
    pursuer_y: Coordinate = None,
    pursuer_heading: Coordinate = None,
) -> FrontResponse:
    """At the given state (all of evader_x, evader_y, evader_heading, pursuer_x, pursuer_y;
    pursuer_heading optional), or else at the policy's default start state (the first of
    its fixed evaluation starts)."""
    policy = await _policy(request, job_id)
    required = {
        "evader_x": evader_x,
        "evader_y": evader_y,
        "evader_heading": evader_heading,
        "pursuer_x": pursuer_x,
        "pursuer_y": pursuer_y,
    }
    given = {k for k, v in required.items() if v is not None}
    if not given and pursuer_heading is None:
        return await run_in_threadpool(service.stored_front, db, policy, job_id)
    missing = sorted(set(required) - given)
    if missing:
        raise invalid(
            [
                field_error(["query", m], "needed with the other state coordinates", "missing")
                for m in missing
            ]
        )
    state = GameState(
        evader=EvaderState(x=evader_x, y=evader_y, heading=evader_heading),
        pursuer=PursuerState(x=pursuer_x, y=pursuer_y, heading=pursuer_heading),
    )
    return service.front_at(policy, state)


@router.get("/{job_id}/q-sets", response_model=QSetsResponse, summary="A rule's Q-sets")
def q_sets(
    job_id: JobID,
    request: Request,
    db: DatabaseDep,
    rule: Annotated[int, Query(description="rule index")],
    action: Annotated[int | None, Query(description="only this action")] = None,
) -> QSetsResponse:
    policy = request.app.state.policies.get(job_id)
    return service.q_sets(db, policy, job_id, rule, action)


@router.get(
    "/{job_id}/download",
    summary="The policy file",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download(job_id: JobID, request: Request) -> Response:
    data = request.app.state.policies.data(job_id)
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="policy-{job_id}.npz"'},
    )
