"""Errors as RFC 9457 problem documents (`application/problem+json`).

Every error the API answers goes through here: a `Problem` raised by a service, a request
that failed validation (422, each bad field named), an HTTP error of the framework (404 for
an unknown route, 405), and anything unexpected (500, without internals)."""

from __future__ import annotations

import json
import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

MEDIA_TYPE = "application/problem+json"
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
        type: str = "about:blank",
        errors: list[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status, self.title, self.detail, self.type = status, title, detail, type
        self.errors = errors
        self.headers = headers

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


def install(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(request: Request, problem: Problem) -> JSONResponse:
        return respond(request, problem)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, error: RequestValidationError) -> JSONResponse:
        errors = []
        for e in error.errors():
            if e["type"] == "json_invalid":
                detail = e.get("ctx", {}).get("error", "invalid JSON")
                malformed = Problem(
                    400, "Bad Request", f"the body is not valid JSON: {detail}", "urn:mofql:json"
                )
                return respond(request, malformed)
            errors.append(field_error(e["loc"], e["msg"], e["type"]))
        return respond(request, invalid(errors))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, error: StarletteHTTPException) -> JSONResponse:
        titles = {404: "Not Found", 405: "Method Not Allowed", 413: "Content Too Large"}
        title = titles.get(error.status_code, "Error")
        detail = error.detail if isinstance(error.detail, str) else title
        if error.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.method} {request.url.path}"
        return respond(request, Problem(error.status_code, title, detail, headers=error.headers))

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, error: Exception) -> JSONResponse:
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        problem = Problem(500, "Internal Server Error", "the server failed to answer; see its log")
        return respond(request, problem)
