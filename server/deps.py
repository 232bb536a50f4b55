"""Dependencies of the routes, as `Annotated` aliases."""

from __future__ import annotations

from typing import Annotated

import anyio
from fastapi import Depends, Path, Request

from mofql.policy import Policy
from server.auth import TokenIdentity, current_token
from server.db import Database
from server.policies.service import load_cold, owned_policy
from server.policy_cache import PolicyCache
from server.scheduling import aside
from server.settings import Settings


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


DatabaseDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
TokenDep = Annotated[TokenIdentity, Depends(current_token)]  # the request's token
JobID = Annotated[str, Path(description="a job's id", max_length=64)]
SweepID = Annotated[str, Path(description="a sweep's id", max_length=64)]


def get_policies(request: Request) -> PolicyCache:
    return request.app.state.policies


PoliciesDep = Annotated[PolicyCache, Depends(get_policies)]


async def get_policy(job_id: JobID, request: Request) -> Policy:
    """The policy of the route's job: from memory when warm (no thread hop, no database),
    else loaded in a worker thread; the 404 of no job when it is not the request's token's
    to see (`TokenIdentity.owns`), a 409 problem when the job has no policy."""
    policies: PolicyCache = request.app.state.policies
    token = current_token(request)
    held = policies.warm(job_id)
    if held is None:
        db = request.app.state.db
        # a query's place is not held while it waits, nor more than a few threads by first
        # queries (each waits in one for the policy's single read): the other routes' are left
        async with aside(request.scope):
            held = await anyio.to_thread.run_sync(
                load_cold, db, policies, job_id, token, limiter=request.app.state.cold_loads
            )
    return owned_policy(held, job_id, token)


PolicyDep = Annotated[Policy, Depends(get_policy)]
