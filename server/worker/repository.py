"""Queries on the workers table (who is alive and ready, for /readyz)."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from server.models import Worker, utcnow


def register(session: Session, worker_id: str, host: str, pid: int, ready: bool = True) -> None:
    """A new worker; `ready=False` for one that warms up first (then `ready` when it has)."""
    session.add(Worker(id=worker_id, host=host, pid=pid, ready_at=utcnow() if ready else None))


def ready(session: Session, worker_id: str) -> None:
    session.execute(
        update(Worker)
        .where(Worker.id == worker_id)
        .values(ready_at=utcnow(), heartbeat_at=utcnow())
    )


def heartbeat(session: Session, worker_id: str, job_pk: int | None) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(heartbeat_at=utcnow(), job_pk=job_pk)
    )


def stopped(session: Session, worker_id: str) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(stopped_at=utcnow(), job_pk=None)
    )


def alive(session: Session, within_seconds: float) -> tuple[int, int]:
    """(ready, warming up): the workers not stopped that beat within `within_seconds`."""
    since = utcnow() - timedelta(seconds=within_seconds)
    rows = session.execute(
        select(Worker.ready_at.is_not(None), func.count())
        .where(Worker.stopped_at.is_(None), Worker.heartbeat_at >= since)
        .group_by(Worker.ready_at.is_not(None))
    ).all()
    counts = {bool(is_ready): int(n) for is_ready, n in rows}
    return counts.get(True, 0), counts.get(False, 0)


def get(session: Session, worker_id: str) -> Worker | None:
    return session.get(Worker, worker_id)
