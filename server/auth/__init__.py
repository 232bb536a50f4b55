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

from fastapi.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

from server.auth import repository
from server.db import Database
from server.problems import Problem, send_raw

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


class TokenAuth:
    """ASGI middleware: every /v1 request needs a known bearer token (when tokens are on).
    A check answered from the in-memory hashes (the usual case) costs a few microseconds and
    no thread hop; a reload of the hashes reads the database in a worker thread. Being
    middleware rather than a route dependency saves FastAPI's dependency solving (about
    40 us a request, measured)."""

    def __init__(self, app: ASGIApp, prefix: str = "/v1") -> None:
        self.app, self.prefix = app, prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or not (
            path == self.prefix or path.startswith(self.prefix + "/")
        ):
            await self.app(scope, receive, send)
            return
        tokens: TokenCache = scope["app"].state.tokens
        authorization = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                authorization = value.decode("latin-1")
        try:
            known = tokens.cached()
            if known is not None:
                tokens.check(authorization, known)
            else:
                await run_in_threadpool(tokens.check, authorization)
        except Problem as problem:
            await send_raw(send, problem, path)
            return
        await self.app(scope, receive, send)
