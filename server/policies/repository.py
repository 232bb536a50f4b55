"""The policy artefacts of a succeeded job: its policy file, Q-set points and front at the
default start state (written with its success by the worker, read by the policy routes)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from server.models import FrontPoint, PolicyArtifact, QSetPoint


def store_policy(
    session: Session,
    job_pk: int,
    data: bytes,
    q_sets: tuple[np.ndarray, np.ndarray],
    front: Sequence[dict[str, Any]],
    shape: tuple[int, int, int],
) -> None:
    """The policy file, its Q-set tables and its front at the default start state."""
    points, counts = q_sets
    n_rules, n_actions, n_rays = shape
    session.add(
        PolicyArtifact(
            job_pk=job_pk, data=data, n_rules=n_rules, n_actions=n_actions, n_rays=n_rays
        )
    )
    rule, action = np.nonzero(counts > 0)
    rows = [
        {
            "job_pk": job_pk,
            "rule": int(r),
            "action": int(a),
            "point": k,
            "q_ep": float(points[r, a, k, 0]),
            "q_et": float(points[r, a, k, 1]),
            "q_eo": float(points[r, a, k, 2]),
        }
        for r, a in zip(rule.tolist(), action.tolist(), strict=True)
        for k in range(int(counts[r, a]))
    ]
    for start in range(0, len(rows), 20_000):
        session.execute(insert(QSetPoint), rows[start : start + 20_000])
    session.execute(insert(FrontPoint), [{"job_pk": job_pk, **row} for row in front])


def policy_data(session: Session, job_pk: int) -> bytes | None:
    return session.scalar(select(PolicyArtifact.data).where(PolicyArtifact.job_pk == job_pk))


def q_set_points(session: Session, job_pk: int, rule: int, action: int | None) -> list[QSetPoint]:
    query = select(QSetPoint).where(QSetPoint.job_pk == job_pk, QSetPoint.rule == rule)
    if action is not None:
        query = query.where(QSetPoint.action == action)
    return list(session.scalars(query.order_by(QSetPoint.action, QSetPoint.point)))


def front_points(session: Session, job_pk: int) -> list[FrontPoint]:
    return list(
        session.scalars(
            select(FrontPoint).where(FrontPoint.job_pk == job_pk).order_by(FrontPoint.ray)
        )
    )
