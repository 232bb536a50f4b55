"""Queries on sweeps."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.jobs.repository import new_id
from server.models import Job, Sweep


def add(
    session: Session,
    name: str | None,
    base: dict[str, Any],
    grid: dict[str, Any],
    token_pk: int | None,
) -> Sweep:
    sweep = Sweep(id=new_id("sweep"), name=name, base=base, grid=grid, token_pk=token_pk)
    session.add(sweep)
    session.flush()
    return sweep


def get(session: Session, sweep_id: str, *conditions: Any) -> Sweep | None:
    """The sweep of that id, if it meets `conditions` (whose it is:
    `server.auth.repository.owned`)."""
    return session.scalar(select(Sweep).where(Sweep.id == sweep_id, *conditions))


def page(session: Session, before_pk: int | None, limit: int, *conditions: Any) -> list[Sweep]:
    """Newest first; `before_pk` is the cursor; only those that meet `conditions`."""
    query = select(Sweep).where(*conditions).order_by(Sweep.pk.desc()).limit(limit)
    if before_pk is not None:
        query = query.where(Sweep.pk < before_pk)
    return list(session.scalars(query))


def cells(session: Session, sweep_pk: int) -> list[Job]:
    return list(session.scalars(select(Job).where(Job.sweep_pk == sweep_pk).order_by(Job.pk)))
