"""/v1/sweeps: a grid of jobs."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from server.deps import DatabaseDep, SettingsDep, SweepID, TokenDep
from server.figures import PNG, render
from server.pagination import Cursor, SweepsLimit
from server.sweeps import service
from server.sweeps.schemas import SweepCreate, SweepList, SweepRead

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


@router.post("", status_code=201, response_model=SweepRead, summary="One job per grid cell")
def create_sweep(
    body: SweepCreate, db: DatabaseDep, settings: SettingsDep, token: TokenDep
) -> SweepRead:
    return service.create(db, settings, body, token.pk)


@router.get("", response_model=SweepList, summary="List sweeps, newest first")
def list_sweeps(
    db: DatabaseDep, token: TokenDep, limit: SweepsLimit, cursor: Cursor = None
) -> SweepList:
    """The sweeps this token may see: its own (an admin or read-only token: every sweep)."""
    return service.list_sweeps(db, cursor, limit, token)


@router.get("/{sweep_id}", response_model=SweepRead, summary="Every cell's status and result")
def get_sweep(sweep_id: SweepID, db: DatabaseDep, token: TokenDep) -> SweepRead:
    return service.get(db, sweep_id, token)


@router.post("/{sweep_id}/cancel", response_model=SweepRead, summary="Cancel every unfinished cell")
def cancel_sweep(sweep_id: SweepID, db: DatabaseDep, token: TokenDep) -> SweepRead:
    """In one transaction: each queued cell ends cancelled at once, each running one stops
    after its current episode (`cancel_requested`), as a job's cancel does."""
    return service.cancel(db, sweep_id, token)


@router.delete(
    "/{sweep_id}", status_code=204, response_class=Response, summary="Delete a sweep and its jobs"
)
def delete_sweep(sweep_id: SweepID, db: DatabaseDep, token: TokenDep, request: Request) -> Response:
    """Each job with all it owns, as `DELETE /v1/jobs/{id}`, one a transaction (a large
    sweep takes a while); a sweep with a queued or running cell is a 409 (cancel it first)."""
    service.delete(db, sweep_id, token, request.app.state.policies.forget)
    return Response(status_code=204)


@router.get(
    "/{sweep_id}/figure.png", summary="The sweep's figures", response_class=Response, responses=PNG
)
async def sweep_figure(
    sweep_id: SweepID, db: DatabaseDep, token: TokenDep, request: Request
) -> Response:
    """The normalised expected utility of the cells' policies, their final global
    hypervolume and wall time against each swept field: the other swept fields as series,
    over the seeds the mean with min to max (`mofql.plots.sweep_figure`)."""
    request.app.state.figures.check_room()  # a full queue is a 503 before anything is read
    args = await run_in_threadpool(service.figure_cells, db, sweep_id, token)
    return await render(request, "sweep_figure", *args)
