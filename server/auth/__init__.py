"""Bearer-token auth. When any token exists (or `MOFQL_TOKEN_REQUIRED` is set), every /v1
route needs `Authorization: Bearer <token>`. Tokens are random, shown once by
`mofql token create`, and stored as their SHA-256 (they carry 256 bits, so a fast hash is
enough). The API keeps the set of hashes in memory for `token_cache_seconds`, so a policy
query does no database work for auth."""

from __future__ import annotations

import hashlib
import hmac
import secrets
import threading
import time

from fastapi import Request
from fastapi.concurrency import run_in_threadpool

from server.auth import repository
from server.db import Database
from server.problems import Problem

PREFIX = "mofql_"


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def create_token(db: Database, name: str) -> str:
    """A new token (returned in clear, once) under `name`."""
    token = PREFIX + secrets.token_urlsafe(32)
    db.transaction(lambda s: repository.add(s, name, hash_token(token)))
    return token


class TokenCache:
    def __init__(self, db: Database, ttl: float, required: bool) -> None:
        self.db, self.ttl, self.required = db, ttl, required
        self._hashes: frozenset[str] = frozenset()
        self._loaded = -float("inf")
        self._lock = threading.Lock()

    def cached(self) -> frozenset[str] | None:
        """The hashes if the in-memory copy is still trusted, else None (no database read)."""
        return self._hashes if time.monotonic() - self._loaded <= self.ttl else None

    def hashes(self) -> frozenset[str]:
        if time.monotonic() - self._loaded > self.ttl:
            with self._lock:
                if time.monotonic() - self._loaded > self.ttl:
                    with self.db.read() as session:
                        self._hashes = repository.hashes(session)
                    self._loaded = time.monotonic()
        return self._hashes

    def check(self, authorization: str | None, known: frozenset[str] | None = None) -> None:
        """Raise a 401 problem unless `authorization` carries a known token (checked against
        `known`, by default the hashes, reloaded from the database when stale)."""
        if known is None:
            known = self.hashes()
        if not known and not self.required:
            return
        challenge = {"WWW-Authenticate": 'Bearer realm="mofql"'}
        if not authorization:
            raise Problem(
                401,
                "Unauthorized",
                "this route needs a bearer token",
                "urn:mofql:unauthorized",
                headers=challenge,
            )
        scheme, _, token = authorization.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise Problem(
                401,
                "Unauthorized",
                "the Authorization header must be 'Bearer <token>'",
                "urn:mofql:unauthorized",
                headers=challenge,
            )
        digest = hash_token(token.strip())
        if not any(hmac.compare_digest(digest, h) for h in known):
            raise Problem(
                401,
                "Unauthorized",
                "the bearer token is not valid",
                "urn:mofql:unauthorized",
                headers={"WWW-Authenticate": 'Bearer realm="mofql", error="invalid_token"'},
            )


async def require_token(request: Request) -> None:
    """The dependency every /v1 route carries. Async, so a check answered from memory (the
    usual case) costs no hop to a worker thread; a reload of the tokens still reads the
    database in one."""
    tokens: TokenCache = request.app.state.tokens
    authorization = request.headers.get("authorization")
    known = tokens.cached()
    if known is not None:
        tokens.check(authorization, known)
    else:
        await run_in_threadpool(tokens.check, authorization)
