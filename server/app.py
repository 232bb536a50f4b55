"""`create_app(settings)`: the FastAPI application. No engine exists before it is called."""

from __future__ import annotations

import base64
import functools
import gc
import hashlib
import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from starlette.types import ASGIApp, Message, Receive, Scope, Send

import mofql
from server import dashboard, problems
from server.auth import ANONYMOUS, TokenAuth, TokenCache
from server.db import Database
from server.figures import Figures
from server.health import health, version
from server.jobs.endpoints import router as jobs_router
from server.jobs.events import JobEvents
from server.jobs.events import router as events_router
from server.jobs.retention import Retention
from server.jobs.schemas import TrainConfigBody
from server.policies.endpoints import router as policies_router
from server.policies.service import policy_file
from server.policy_cache import PolicyCache
from server.scheduling import QueryGate
from server.settings import Settings
from server.sweeps.endpoints import router as sweeps_router

COLD_LOAD_THREADS = 4


class BodyLimit:
    """Answer 413 to a request body larger than `limit` bytes. A declared Content-Length
    over it is answered at once. A chunked body (no length declared) is read here, up to the
    limit, before the app sees it: a route reads it whole from here, and an overlong one is
    answered 413 here, not left to fail inside the framework's parsing as a 400."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        declared = headers.get(b"content-length")
        if declared is not None or b"transfer-encoding" not in headers:
            if declared is not None and declared.isdigit() and int(declared) > self.limit:
                await self._too_large(scope, send)
                return
            await self.app(scope, receive, send)  # the server reads no more than declared
            return
        body = bytearray()
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client left
            body += message.get("body", b"")
            if len(body) > self.limit:
                await self._too_large(scope, send)
                return
            more = message.get("more_body", False)
        read = False

        async def read_body() -> Message:
            nonlocal read
            if read:
                return await receive()
            read = True
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        await self.app(scope, read_body, send)

    async def _too_large(self, scope: Scope, send: Send) -> None:
        problem = problems.Problem(
            413,
            "Content Too Large",
            f"the request body is larger than {self.limit} bytes",
            "urn:mofql:too-large",
        )
        await problems.send_raw(send, problem, scope["path"])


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


class DocsPolicy:
    """A Content-Security-Policy on the API's own documentation pages (/docs, /redoc and
    Swagger UI's OAuth2 redirect), as strict as the dashboard's: their assets from this
    origin only, no frame around them, and of inline script only the page's own, by its
    SHA-256 (each page is one HTML body, read whole here before its headers go out)."""

    PAGES = frozenset({"/docs", "/redoc", "/docs/oauth2-redirect"})
    _INLINE = re.compile(rb"<script>(.*?)</script>", re.S)

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] not in self.PAGES:
            await self.app(scope, receive, send)
            return
        start: Message | None = None
        body = bytearray()

        async def with_policy(message: Message) -> None:
            nonlocal start
            if message["type"] == "http.response.start":
                start = message
                return
            if message["type"] != "http.response.body" or start is None:
                await send(message)
                return
            body.extend(message.get("body", b""))
            if message.get("more_body", False):
                return
            start["headers"] = [
                *start.get("headers", []),
                (b"content-security-policy", self.policy(bytes(body))),
            ]
            await send(start)
            await send({"type": "http.response.body", "body": bytes(body)})

        await self.app(scope, receive, with_policy)

    @staticmethod
    @functools.lru_cache(maxsize=8)  # the pages are the same bytes every time: hash once
    def policy(html: bytes) -> bytes:
        scripts = ["'self'"] + [
            "'sha256-" + base64.b64encode(hashlib.sha256(script).digest()).decode() + "'"
            for script in DocsPolicy._INLINE.findall(html)
        ]
        return (
            f"default-src 'self'; script-src {' '.join(scripts)}; style-src 'self' "
            "'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; font-src 'self'; "
            "worker-src 'self' blob:; object-src 'none'; base-uri 'none'; frame-ancestors "
            "'none'; form-action 'self'"
        ).encode()


def with_server_limits(app: FastAPI, settings: Settings) -> None:
    """The OpenAPI document of `app` with `TrainConfig`'s bounds as the service takes them:
    this server's where its limits are tighter than the core's (`MOFQL_MAX_EPISODES`,
    `MOFQL_MAX_RAYS`), and an integer's as the integer it is (FastAPI's model of the
    document holds a bound as a float: a seed's, 2^63 - 1, would read 9.223372036854776e+18).
    What a client reads there (the dashboard's form) is what the service takes."""
    document = app.openapi
    exact = TrainConfigBody.model_json_schema()["properties"]
    bounds = ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            config = document()["components"]["schemas"]["TrainConfig"]["properties"]
            for name, spec in config.items():
                if spec.get("type") == "integer":
                    spec.update({k: v for k, v in exact[name].items() if k in bounds})
            for name, most in (("episodes", settings.max_episodes), ("n_rays", settings.max_rays)):
                config[name]["maximum"] = min(config[name]["maximum"], most)
        return app.openapi_schema or document()

    app.openapi = openapi  # type: ignore[method-assign]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        db = Database(settings)
        db.check_schema()  # refuse to serve a schema this code was not written for
        app.state.db = db
        app.state.policies = PolicyCache(
            # every token's: `server.deps.get_policy` checks the request's token
            functools.partial(policy_file, db, token=ANONYMOUS),
            settings.policy_cache_bytes,
        )
        # threads for the first queries of policies not in memory (server.deps.get_policy)
        app.state.cold_loads = anyio.CapacityLimiter(COLD_LOAD_THREADS)
        app.state.tokens = TokenCache(db, settings.token_cache_seconds, settings.token_required)
        retention = Retention(db, settings, app.state.policies.forget)
        retention.start()
        app.state.figures = Figures(settings, functools.partial(policy_file, token=ANONYMOUS))
        # GET /v1/events: one poll for every listener
        app.state.events = JobEvents(
            db,
            max_streams=settings.max_event_streams,
            max_per_token=settings.max_event_streams_per_token,
        )
        # what exists now lives as long as the service: out of the collector's sight, a full
        # collection (every object the framework, the ORM and numba made at start: 112 ms,
        # measured) no longer stops every request now and then (docs/performance.md)
        gc.collect()
        gc.freeze()
        yield
        await app.state.events.close()
        retention.stop()
        app.state.figures.close()
        db.dispose()

    # /docs (Swagger UI) and /redoc from the assets fastapi-offline ships, served here under
    # /static-offline-docs: FastAPI's own pages load them from a CDN, blank offline. No
    # validator: Swagger UI would send the document's URL to validator.swagger.io.
    app = FastAPIOffline(
        title="mofql",
        version=mofql.__version__,
        summary="Multi-objective fuzzy Q-learning for pursuit-evasion games, as a service",
        lifespan=lifespan,
        responses=problems.RESPONSES,
        swagger_ui_parameters={"validatorUrl": None},
    )
    app.state.settings = settings
    with_server_limits(app, settings)

    problems.install(app)
    dashboard.install(app)  # GET /: the web dashboard (server/dashboard), its assets under /ui
    app.include_router(health)
    # each /v1 router straight on the app rather than through one /v1 router: a request is
    # then matched through one level of included routers, not two (measured: about 20 us
    # less per /v1 request); the routes, their order and the OpenAPI document are the same
    for router in (jobs_router, policies_router, sweeps_router, version, events_router):
        app.include_router(router, prefix="/v1")
    app.add_middleware(TokenAuth, prefix="/v1")
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(QueryGate)  # the policy queries yield to the other requests
    app.add_middleware(problems.ServerErrors)  # a 500 from any layer inside it
    app.add_middleware(DocsPolicy)
    app.add_middleware(NoSniff)  # outermost: on every answer, a 413, 401 or 500 included
    return app
