"""Queries on API tokens and the auth switch. Only the SHA-256 of a token is stored."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Any

from sqlalchemy import ColumnElement, select, true
from sqlalchemy.orm import Session

from server.models import ApiToken, AuthSetting

if TYPE_CHECKING:
    from server.auth.service import TokenIdentity


def owned(identity: TokenIdentity, owner: Any) -> ColumnElement[bool]:
    """`TokenIdentity.owns` as a SQL condition on the column `owner` (a `token_pk`): the
    rows the identity may see, for every query of jobs, sweeps and their results that a
    request makes."""
    return true() if identity.sees_all else owner == identity.pk


def add(
    session: Session,
    name: str,
    token_hash: str,
    read_only: bool,
    admin: bool,
    expires_at: datetime | None,
) -> ApiToken:
    token = ApiToken(
        name=name, token_hash=token_hash, read_only=read_only, admin=admin, expires_at=expires_at
    )
    session.add(token)
    session.flush()
    return token


def all_tokens(session: Session) -> list[ApiToken]:
    return list(session.scalars(select(ApiToken).order_by(ApiToken.pk)))


def get(session: Session, pk: int) -> ApiToken | None:
    return session.get(ApiToken, pk)


def named(session: Session, name: str) -> list[ApiToken]:
    return list(
        session.scalars(select(ApiToken).where(ApiToken.name == name).order_by(ApiToken.pk))
    )


def auth_required(session: Session) -> bool:
    return bool(session.scalar(select(AuthSetting.required).where(AuthSetting.pk == 1)))


def set_auth_required(session: Session, required: bool) -> None:
    session.merge(AuthSetting(pk=1, required=required))
