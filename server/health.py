"""Health routes (open without a token) and /v1/version."""

from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

import mofql
from mofql.policy import FORMAT_VERSION
from server import storage
from server.db import current_revision, head_revision
from server.deps import DatabaseDep, SettingsDep
from server.models import Worker, utcnow

health = APIRouter(tags=["health"])
version = APIRouter(tags=["health"])


@health.get("/healthz", summary="The process is up")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@health.get("/readyz", summary="Database reachable, schema at head, room to write, a worker ready")
def readyz(db: DatabaseDep, settings: SettingsDep) -> JSONResponse:
    checks: dict[str, str] = {
        "database": "ok",
        "schema": "unknown",
        "workers": "unknown",
        "storage": storage.problem(settings) or "ok",
    }
    n = 0
    try:
        with db.read() as session:
            session.execute(text("SELECT 1"))
            revision, head = current_revision(db.engine), head_revision()
            checks["schema"] = "ok" if revision == head else f"at {revision}, head is {head}"
            n, warming = workers_alive(session, settings.lease_seconds)
            checks["workers"] = f"{n} ready" if n else "none ready"
            if warming:  # loading (after an install: compiling) the kernels a job runs
                checks["workers"] += f", {warming} warming up"
    except Exception as error:
        checks["database"] = storage.fault(error) or f"unreachable: {type(error).__name__}"
    if all(checks[k] == "ok" for k in ("database", "schema", "storage")) and n > 0:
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


def workers_alive(session: Session, within_seconds: float) -> tuple[int, int]:
    """(ready, warming up): the workers not stopped that beat within `within_seconds`."""
    since = utcnow() - timedelta(seconds=within_seconds)
    rows = session.execute(
        select(Worker.ready_at.is_not(None), func.count())
        .where(Worker.stopped_at.is_(None), Worker.heartbeat_at >= since)
        .group_by(Worker.ready_at.is_not(None))
    ).all()
    counts = {bool(is_ready): int(n) for is_ready, n in rows}
    return counts.get(True, 0), counts.get(False, 0)
