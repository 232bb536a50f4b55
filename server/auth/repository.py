"""Queries on API tokens. Only the SHA-256 of a token is stored."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.models import ApiToken


def add(session: Session, name: str, token_hash: str) -> ApiToken:
    token = ApiToken(name=name, token_hash=token_hash)
    session.add(token)
    session.flush()
    return token


def hashes(session: Session) -> frozenset[str]:
    return frozenset(session.scalars(select(ApiToken.token_hash)))


def all_tokens(session: Session) -> list[ApiToken]:
    return list(session.scalars(select(ApiToken).order_by(ApiToken.pk)))
