"""`create_app(settings)`: the FastAPI application. No engine exists before it is called."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.types import ASGIApp, Message, Receive, Scope, Send

import mofql
from server import problems
from server.auth import TokenAuth, TokenCache
from server.db import Database
from server.health import health, version
from server.jobs.endpoints import router as jobs_router
from server.policies.endpoints import router as policies_router
from server.policies.service import PolicyCache
from server.settings import Settings
from server.sweeps.endpoints import router as sweeps_router


class BodyLimit:
    """Answer 413 to a request body larger than `limit` bytes, declared or streamed."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._too_large(scope, send)
            return
        seen = 0
        started = False

        async def counted_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise _TooLarge
            return message

        async def tracked_send(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted_receive, tracked_send)
        except _TooLarge:
            if not started:
                await self._too_large(scope, send)

    async def _too_large(self, scope: Scope, send: Send) -> None:
        problem = problems.Problem(
            413, "Content Too Large", f"the request body is larger than {self.limit} bytes"
        )
        await problems.send_raw(send, problem, scope["path"])


class _TooLarge(Exception):
    pass


class NoSniff:
    """`X-Content-Type-Options: nosniff` on every answer: a browser takes a download (a
    policy file, a figure, JSON) for what its Content-Type says, never for HTML or script."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_header(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), _NOSNIFF]
            await send(message)

        await self.app(scope, receive, send_with_header)


_NOSNIFF = (b"x-content-type-options", b"nosniff")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db = Database(settings)
        db.check_schema()  # refuse to serve a schema this code was not written for
        app.state.db = db
        app.state.policies = PolicyCache(db, settings.policy_cache_bytes)
        app.state.tokens = TokenCache(db, settings.token_cache_seconds, settings.token_required)
        yield
        db.dispose()

    app = FastAPI(
        title="mofql",
        version=mofql.__version__,
        summary="Multi-objective fuzzy Q-learning for pursuit-evasion games, as a service",
        lifespan=lifespan,
        responses=problems.RESPONSES,
    )
    app.state.settings = settings
    problems.install(app)
    app.include_router(health)
    # each /v1 router straight on the app rather than through one /v1 router: a request is
    # then matched through one level of included routers, not two (measured: about 20 us
    # less per /v1 request); the routes, their order and the OpenAPI document are the same
    for router in (jobs_router, policies_router, sweeps_router, version):
        app.include_router(router, prefix="/v1")
    app.add_middleware(TokenAuth, prefix="/v1")
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(NoSniff)  # outermost: on every answer, a 413 or 401 included
    return app
