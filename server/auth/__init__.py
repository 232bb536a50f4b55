"""Bearer-token auth on every /v1 route (`/healthz`, `/readyz` and the OpenAPI document stay
open). `service` makes, revokes and checks tokens and holds the auth switch; `repository`
has their SQL; this module is the ASGI middleware and `current_token`, which tells a route
who is asking."""

from __future__ import annotations

import time

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

from server.auth.service import (
    ANONYMOUS,
    TokenCache,
    TokenIdentity,
    TokenNotFound,
    auth_required,
    create_token,
    forbidden,
    hash_token,
    is_write,
    revoke_token,
    set_auth,
)
from server.problems import Problem, send_raw

__all__ = [
    "ANONYMOUS",
    "TokenAuth",
    "TokenCache",
    "TokenIdentity",
    "TokenNotFound",
    "auth_required",
    "create_token",
    "current_token",
    "hash_token",
    "is_write",
    "revoke_token",
    "set_auth",
]


def current_token(request: Request) -> TokenIdentity:
    """The token that authenticated this request (`pk` None while auth is off, and outside
    /v1); usable as a dependency, `Depends(current_token)`."""
    return request.scope.get("state", {}).get("token", ANONYMOUS)


class TokenAuth:
    """ASGI middleware: every /v1 request needs a valid bearer token while auth is on, and a
    read-only token only reads (`is_write`: 403 otherwise). The token's identity goes on the
    scope (`state["token"]`, read by `current_token`). A check answered from the in-memory
    copy of the tokens (the usual case) costs a few microseconds and no thread hop; a reload
    of the copy reads the database in a worker thread. Being middleware rather than a route
    dependency saves FastAPI's dependency solving (about 40 us a request, measured)."""

    def __init__(self, app: ASGIApp, prefix: str = "/v1") -> None:
        self.app, self.prefix = app, prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or not (
            path == self.prefix or path.startswith(self.prefix + "/")
        ):
            await self.app(scope, receive, send)
            return
        cache: TokenCache = scope["app"].state.tokens
        tokens = cache.cached()
        if tokens is None:
            tokens = await run_in_threadpool(cache.current)
        authorization = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                authorization = value.decode("latin-1")
        try:
            identity = tokens.identify(authorization, time.time())
            if identity.read_only and is_write(scope["method"], path, self.prefix):
                raise forbidden(identity, scope["method"], path)
        except Problem as problem:
            await send_raw(send, problem, path)
            return
        scope.setdefault("state", {})["token"] = identity
        await self.app(scope, receive, send)
