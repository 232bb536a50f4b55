"""Errors as RFC 9457 problem documents (`application/problem+json`).

Every error the API answers goes through here: a `Problem` raised by a service, a request
that failed validation (422, each bad field named), a body that is not JSON (400, saying
why), an HTTP error of the framework (404 for an unknown route, 405 with every method of the
path in `Allow`), a storage fault (503, saying what is wrong) and anything unexpected (500,
without internals; both `ServerErrors`). Each has a `urn:mofql:*` type."""

from __future__ import annotations

import json
import logging
import sys
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from mofql.config import closest_field
from server import storage

MEDIA_TYPE = "application/problem+json"
STORAGE_RETRY_SECONDS = 30  # the Retry-After of a 503 for a storage fault
log = logging.getLogger("server")

_TEXT = {"type": "string"}
# The OpenAPI document's answer for every status a route does not list: a problem document
# (in place of FastAPI's own 422 schema, which is not what `install` answers).
RESPONSES: dict[int | str, dict[str, Any]] = {
    "default": {
        "description": "An error, as an RFC 9457 problem document",
        "content": {
            MEDIA_TYPE: {
                "schema": {
                    "title": "Problem",
                    "type": "object",
                    "required": ["type", "title", "status", "detail", "instance"],
                    "properties": {
                        "type": _TEXT,
                        "title": _TEXT,
                        "status": {"type": "integer"},
                        "detail": _TEXT,
                        "instance": _TEXT,
                        "errors": {
                            "description": "each invalid field (422 only)",
                            "type": "array",
                            "items": {
                                "type": "object",
                                "required": ["field", "message", "type"],
                                "properties": {"field": _TEXT, "message": _TEXT, "type": _TEXT},
                            },
                        },
                    },
                }
            }
        },
    }
}


class Problem(Exception):
    """An error to answer as a problem document."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        type: str,
        errors: list[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status, self.title, self.detail, self.type = status, title, detail, type
        self.errors = errors
        self.headers = headers

    def __reduce__(self) -> tuple[Any, ...]:
        # raised in a figure process, it reaches the API pickled
        args = (self.status, self.title, self.detail, self.type, self.errors, self.headers)
        return (Problem, args)

    def body(self, instance: str) -> dict[str, Any]:
        body: dict[str, Any] = {
            "type": self.type,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
            "instance": instance,
        }
        if self.errors is not None:
            body["errors"] = self.errors
        return body


def not_found(kind: str, identifier: str) -> Problem:
    return Problem(404, "Not Found", f"no {kind} with id {identifier!r}", "urn:mofql:not-found")


def conflict(detail: str) -> Problem:
    return Problem(409, "Conflict", detail, "urn:mofql:conflict")


def field_error(loc: tuple[Any, ...] | list[Any], message: str, kind: str) -> dict[str, Any]:
    path = [str(part) for part in loc]
    if path and path[0] in ("body", "query", "path", "header"):
        path = path[1:]
    return {"field": ".".join(path) or "body", "message": message, "type": kind}


def invalid(errors: list[dict[str, Any]]) -> Problem:
    fields = ", ".join(dict.fromkeys(e["field"] for e in errors))
    return Problem(
        422,
        "Unprocessable Content",
        f"the request has {len(errors)} invalid field(s): {fields}",
        "urn:mofql:validation",
        errors=errors,
    )


async def send_raw(send: Any, problem: Problem, path: str) -> None:
    """Answer `problem` straight on the ASGI channel (for middleware, outside the app)."""
    payload = json.dumps(problem.body(path)).encode()
    headers = [
        (b"content-type", MEDIA_TYPE.encode()),
        (b"content-length", str(len(payload)).encode()),
        *((k.lower().encode(), v.encode()) for k, v in (problem.headers or {}).items()),
    ]
    await send({"type": "http.response.start", "status": problem.status, "headers": headers})
    await send({"type": "http.response.body", "body": payload})


def respond(request: Request, problem: Problem) -> JSONResponse:
    return JSONResponse(
        problem.body(request.url.path),
        status_code=problem.status,
        media_type=MEDIA_TYPE,
        headers=problem.headers,
    )


def malformed(detail: str) -> Problem:
    return Problem(400, "Bad Request", f"the body is not valid JSON: {detail}", "urn:mofql:json")


def _unreadable_body(error: BaseException | None) -> Problem:
    """The 400 for a body the framework could not parse, saying why (`error` is what the
    JSON parser raised)."""
    if isinstance(error, UnicodeDecodeError):
        return malformed(f"it is not UTF-8 (byte {error.start}: {error.reason})")
    if isinstance(error, RecursionError):
        return malformed("its arrays or objects are nested too deeply")
    if isinstance(error, ValueError) and "integer string conversion" in str(error):
        return malformed(f"an integer has more than {sys.get_int_max_str_digits()} digits")
    return Problem(400, "Bad Request", "the body could not be read", "urn:mofql:bad-request")


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def _allowed(request: Request) -> str:
    """Every method a route at the request's path answers (Starlette's 405 names one
    route's alone, where GET /v1/jobs and POST /v1/jobs are two routes)."""
    routes = request.app.router.routes
    return ", ".join(
        method
        for method in _METHODS
        if any(
            route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes
        )
    )


def _message(error: Any) -> str:
    """A validation error's message; for a mistyped training config field (in a job's
    `config` or a sweep's `base`), the field it is close to."""
    loc = error["loc"]
    if error["type"] == "extra_forbidden" and len(loc) >= 2 and loc[-2] in ("config", "base"):
        close = closest_field(loc[-1])
        if close is not None:
            return f"{error['msg']}: did you mean {close}?"
    return error["msg"]


def install(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(request: Request, problem: Problem) -> JSONResponse:
        return respond(request, problem)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, error: RequestValidationError) -> JSONResponse:
        errors = []
        for e in error.errors():
            if e["type"] == "json_invalid":
                return respond(request, malformed(e.get("ctx", {}).get("error", "invalid JSON")))
            errors.append(field_error(e["loc"], _message(e), e["type"]))
        return respond(request, invalid(errors))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, error: StarletteHTTPException) -> JSONResponse:
        status = error.status_code
        if status == 400:  # the framework's 400: a body it could not parse
            return respond(request, _unreadable_body(error.__cause__))
        if status == 404:
            detail = f"no route {request.method} {request.url.path}"
            return respond(request, Problem(404, "Not Found", detail, "urn:mofql:not-found"))
        if status == 405:
            allowed = _allowed(request)
            detail = f"{request.url.path} answers {allowed}, not {request.method}"
            problem = Problem(
                405,
                "Method Not Allowed",
                detail,
                "urn:mofql:method-not-allowed",
                headers={"Allow": allowed},
            )
            return respond(request, problem)
        detail = error.detail if isinstance(error.detail, str) else "an HTTP error"
        headers = dict(error.headers) if error.headers else None
        problem = Problem(status, "Error", detail, "urn:mofql:http", headers=headers)
        return respond(request, problem)


def storage_unavailable(reason: str) -> Problem:
    """A 503 for a request that met a storage fault (`server.storage`): its transaction
    rolled back, so it changed nothing."""
    return Problem(
        503,
        "Service Unavailable",
        f"the database cannot be used now, so nothing was changed: {reason}",
        "urn:mofql:storage",
        headers={"Retry-After": str(STORAGE_RETRY_SECONDS)},
    )


class ServerErrors:
    """ASGI middleware: anything unexpected is logged and answered 500, and the connection
    stays open. (Starlette's own handler of unexpected errors answers, then raises the error
    again for the server to log; uvicorn then closes the connection, and a client's next
    request on it fails.) An error after the answer was complete is logged only; one in the
    middle of an answer is raised, since only closing the connection can tell the client. A
    storage fault (`server.storage`: the disk full, the database file gone) is a 503 instead,
    logged once a minute, not once a request."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = complete = False

        async def tracked_send(message: Message) -> None:
            nonlocal started, complete
            if message["type"] == "http.response.start":
                started = True
            elif message["type"] == "http.response.body" and not message.get("more_body"):
                complete = True
            await send(message)

        try:
            await self.app(scope, receive, tracked_send)
        except Exception as error:
            reason = storage.fault(error)
            if reason is not None and not started:  # the database's, not the request's
                storage.say(reason)
                await send_raw(send, storage_unavailable(reason), scope["path"])
                return
            log.exception("unexpected error on %s %s", scope["method"], scope["path"])
            if started and not complete:
                raise
            if not started:
                problem = Problem(
                    500,
                    "Internal Server Error",
                    "the server failed to answer; see its log",
                    "urn:mofql:internal",
                )
                await send_raw(send, problem, scope["path"])
