"""Health routes (open without a token) and /v1/version."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy import text

import mofql
from mofql.policy import FORMAT_VERSION
from server.db import current_revision, head_revision
from server.deps import DatabaseDep, SettingsDep
from server.worker import repository as workers

health = APIRouter(tags=["health"])
version = APIRouter(tags=["health"])


@health.get("/healthz", summary="The process is up")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@health.get("/readyz", summary="Database reachable, schema at head, a worker ready")
def readyz(db: DatabaseDep, settings: SettingsDep) -> JSONResponse:
    checks: dict[str, str] = {"database": "ok", "schema": "unknown", "workers": "unknown"}
    n = 0
    try:
        with db.read() as session:
            session.execute(text("SELECT 1"))
            revision, head = current_revision(db.engine), head_revision()
            checks["schema"] = "ok" if revision == head else f"at {revision}, head is {head}"
            n, warming = workers.alive(session, settings.lease_seconds)
            checks["workers"] = f"{n} ready" if n else "none ready"
            if warming:  # loading (after an install: compiling) the kernels a job runs
                checks["workers"] += f", {warming} warming up"
    except Exception as error:
        checks["database"] = f"unreachable: {type(error).__name__}"
    if checks["database"] == "ok" and checks["schema"] == "ok" and n > 0:
        return JSONResponse({"status": "ready", "checks": checks})
    failing = ", ".join(f"{k}: {v}" for k, v in checks.items())
    return JSONResponse(
        {
            "type": "urn:mofql:not-ready",
            "title": "Service Unavailable",
            "status": 503,
            "detail": f"not ready ({failing})",
            "instance": "/readyz",
            "checks": checks,
        },
        status_code=503,
        media_type="application/problem+json",
    )


class VersionRead(BaseModel):
    version: str = Field(description="of mofql")
    api: str = Field(description="the route prefix's version")
    schema_revision: str | None = Field(description="the migrations' head")
    policy_format_version: int = Field(description="newest policy file format written and read")


@version.get("/version", response_model=VersionRead, summary="Versions of the service")
def get_version() -> VersionRead:
    return VersionRead(
        version=mofql.__version__,
        api="v1",
        schema_revision=head_revision(),
        policy_format_version=FORMAT_VERSION,
    )
