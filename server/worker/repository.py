"""Queries on the workers table (who is alive, for /readyz)."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from server.models import Worker, utcnow


def register(session: Session, worker_id: str, host: str, pid: int) -> None:
    session.add(Worker(id=worker_id, host=host, pid=pid))


def heartbeat(session: Session, worker_id: str, job_pk: int | None) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(heartbeat_at=utcnow(), job_pk=job_pk)
    )


def stopped(session: Session, worker_id: str) -> None:
    session.execute(
        update(Worker).where(Worker.id == worker_id).values(stopped_at=utcnow(), job_pk=None)
    )


def alive(session: Session, within_seconds: float) -> int:
    since = utcnow() - timedelta(seconds=within_seconds)
    return int(
        session.scalar(
            select(func.count())
            .select_from(Worker)
            .where(Worker.stopped_at.is_(None), Worker.heartbeat_at >= since)
        )
        or 0
    )


def get(session: Session, worker_id: str) -> Worker | None:
    return session.get(Worker, worker_id)
