"""Errors the study server raises on bad input, and their one mapping to HTTP (and WebSocket close codes).

::

    ServerError                      500  (base; never raised for bad input)
    ├── BadRequestError              400  malformed request (e.g. JSON that does not parse)
    ├── AuthenticationError          401  missing, unknown or replaced token
    ├── NotFoundError                404  no such study, page or episode (for this participant)
    ├── RequestTimeoutError          408  the request's body did not arrive in time
    ├── ConflictError                409  out of order, already answered differently, already completed
    ├── PayloadTooLargeError         413  body above the configured limit
    ├── InvalidInputError            422  well-formed but invalid values (survey answers out of range, ...)
    └── RateLimitedError             429  too many entries, events or failed authentications (Retry-After)

Every error response has the body ``{"error": code, "detail": message}`` (plus ``problems`` for 422) so
a client can both branch on ``error`` and show ``detail``. A WebSocket closes with ``4000 + status``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from backend.server.ws.messages import CloseCode


class ServerError(Exception):
    """Base of the server's errors; ``code`` is a stable machine-readable name of the problem."""

    status_code: ClassVar[int] = 500
    default_code: ClassVar[str] = "server_error"

    def __init__(
        self,
        detail: str,
        *,
        code: str | None = None,
        problems: list[dict[str, Any]] | None = None,
        headers: Mapping[str, str] | None = None,
    ):
        super().__init__(detail)
        self.detail = detail
        self.code = code or self.default_code
        self.problems = problems
        self.headers = dict(headers or {})

    @property
    def close_code(self) -> CloseCode:
        """The WebSocket close code for this error (private-use range 4000-4999; ValueError for a status
        without one, which a test rules out)."""
        return CloseCode(4000 + self.status_code)


class BadRequestError(ServerError):
    status_code = 400
    default_code = "bad_request"


class AuthenticationError(ServerError):
    status_code = 401
    default_code = "not_authenticated"


class NotFoundError(ServerError):
    status_code = 404
    default_code = "not_found"


class RequestTimeoutError(ServerError):
    status_code = 408
    default_code = "request_timeout"


class ConflictError(ServerError):
    status_code = 409
    default_code = "conflict"


class PayloadTooLargeError(ServerError):
    status_code = 413
    default_code = "payload_too_large"


class InvalidInputError(ServerError):
    status_code = 422
    default_code = "invalid_input"


class RateLimitedError(ServerError):
    """Too many requests of one kind; ``retry_after_s`` (when a window, not a quota, is full) goes in Retry-After."""

    status_code = 429
    default_code = "rate_limited"

    def __init__(self, detail: str, *, code: str | None = None, retry_after_s: int | None = None):
        headers = {"Retry-After": str(retry_after_s)} if retry_after_s is not None else None
        super().__init__(detail, code=code, headers=headers)
        self.retry_after_s = retry_after_s


class ErrorPublic(BaseModel):
    """Body of every error response."""

    error: str = Field(description="Stable name of the problem, e.g. 'page_not_current'.")
    detail: str = Field(description="Human-readable explanation.")
    problems: list[dict[str, Any]] | None = Field(None, description="Per-field problems of invalid input.")


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    status: {"model": ErrorPublic, "description": description}
    for status, description in [
        (400, "Malformed request"),
        (401, "Missing or unknown token"),
        (404, "Not found"),
        (408, "The request did not arrive in time"),
        (409, "Conflict with the stored state"),
        (413, "Request body too large"),
        (422, "Invalid input"),
        (429, "Too many requests (see Retry-After)"),
    ]
}
"""OpenAPI description of the error responses, attached to every router."""


def error_body(
    status: int,
    code: str,
    detail: str,
    problems: list[dict[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    """The one shape of error responses."""
    content: dict[str, Any] = {"error": code, "detail": detail}
    if problems is not None:
        content["problems"] = problems
    all_headers = dict(headers or {})
    if status == 401:
        all_headers["WWW-Authenticate"] = "Bearer"
    return JSONResponse(status_code=status, content=content, headers=all_headers or None)


def _problem(error: dict[str, Any]) -> dict[str, Any]:
    location = ".".join(str(part) for part in error.get("loc", ()))
    return {"location": location, "message": error.get("msg", "invalid"), "type": error.get("type", "invalid")}


async def _server_error(_: Request, exc: ServerError) -> JSONResponse:
    return error_body(exc.status_code, exc.code, exc.detail, exc.problems, exc.headers)


async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    errors = list(exc.errors())
    if any(error.get("type") == "json_invalid" for error in errors):
        return error_body(400, "malformed_json", "the request body is not valid JSON")
    problems = [_problem(error) for error in errors]
    summary = "; ".join(f"{p['location']}: {p['message']}" for p in problems[:5])
    return error_body(422, "invalid_input", f"invalid request: {summary}", problems)


_METHODS = ("DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT")


def _allowed_methods(request: Request) -> str:
    """Every method some route serves at this path.

    Each method is tried against the routes' own matching (``BaseRoute.matches``), so routes inside
    included routers count too: they expose no ``methods`` of their own.
    """
    routes = request.app.router.routes
    allowed = [
        method
        for method in _METHODS
        if any(route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes)
    ]
    return ", ".join(allowed)


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    code = {400: "malformed_body", 404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        headers["Allow"] = _allowed_methods(request)
    return error_body(exc.status_code, code, str(exc.detail), headers=headers)


def install_error_handlers(app: FastAPI) -> None:
    """Map every error to its response in one place."""
    # the decorator form: add_exception_handler types its handler for any Exception, not for the class it handles
    app.exception_handler(ServerError)(_server_error)
    app.exception_handler(RequestValidationError)(_validation_error)
    app.exception_handler(StarletteHTTPException)(_http_error)
